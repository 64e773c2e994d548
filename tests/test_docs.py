"""The documents stand on their own: every link, path and dotted name they cite resolves.

Checked in README.md, docs/*.md and the package's docstrings and comments:

* markdown links ``[text](target)`` to files of the repository exist, and their ``#anchors`` are
  headings of the target (GitHub's slugs);
* code paths (``physics/stage.py``, ``tests/test_docs.py``, ``examples/push.yaml``; relative to
  the repository or to ``src/microhands/``) exist, and ``path.py: Name.attr`` names exist in them;
* dotted names ``microhands.x.y`` import (a module, or an attribute of one);
* nothing points at documents outside the repository (docs, code, examples, tests, scripts).
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "microhands"
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SOURCES = sorted(PACKAGE.rglob("*.py"))
OTHER_FILES = sorted(
    [*(ROOT / "examples").rglob("*.yaml"), *(ROOT / "benchmarks").glob("*.py"),
     *(ROOT / "scripts").glob("*"), *(ROOT / "tests").glob("*.py"), ROOT / "pyproject.toml",
     ROOT / ".ci" / "run"]
)  # fmt: skip

LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
CODE = re.compile(r"`([^`\n]+)`")
PATH = re.compile(r"^((?:[\w.-]+/)*[\w.-]+\.(?:py|yaml|md|toml))(?::\s*([\w.]+))?$")
DOTTED = re.compile(r"\bmicrohands(?:\.\w+)+")
OUTSIDE = (re.compile(r"\bSPEC\b|\.\./shared|shared/paper"), re.compile(r"\bissues? #?\d", re.I))


def _slug(heading: str) -> str:
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    lines = path.read_text().splitlines()
    return {_slug(line.lstrip("#")) for line in lines if line.startswith("#")}


def _resolves(name: str) -> bool:
    parts = name.rstrip(".").split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def _attribute_exists(path: Path, dotted: str) -> bool:
    module = ".".join(path.relative_to(ROOT / "src").with_suffix("").parts)
    return _resolves(f"{module}.{dotted}")


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda p: p.name)
def test_links_resolve(document: Path) -> None:
    broken = []
    for target in LINK.findall(document.read_text()):
        if target.startswith(("http://", "https://", "mailto:")):
            continue
        file_part, _, anchor = target.partition("#")
        path = (document.parent / file_part).resolve() if file_part else document
        if not path.exists():
            broken.append(f"{target}: no such file")
        elif anchor and anchor not in _anchors(path):
            broken.append(f"{target}: no heading #{anchor}")
    assert broken == []


def _code_paths(text: str) -> list[tuple[str, str | None]]:
    found = []
    for token in CODE.findall(text):
        match = PATH.match(token.strip())
        relative = match.group(1) if match else ""
        if relative.endswith(".md") and not relative.startswith("docs/"):
            continue  # a file the program writes (report.md), not one of the repository's
        if match and ("/" in relative or relative.endswith(".py")):
            found.append((match.group(1), match.group(2)))
    return found


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda p: p.name)
def test_code_paths_and_names_resolve(document: Path) -> None:
    text = document.read_text()
    broken = []
    for relative, attribute in _code_paths(text):
        candidates = [ROOT / relative, PACKAGE / relative]
        path = next((c for c in candidates if c.exists()), None)
        if path is None:
            broken.append(f"{relative}: no such file")
        elif attribute and path.suffix == ".py" and path.is_relative_to(PACKAGE):
            if not _attribute_exists(path, attribute):
                broken.append(f"{relative}: {attribute} not found")
    broken += [name for name in DOTTED.findall(text) if not _resolves(name)]
    assert broken == []


def test_docstrings_cite_names_that_exist() -> None:
    broken = []
    for source in SOURCES:
        text = source.read_text()
        for name in set(DOTTED.findall(text)):
            if not _resolves(name):
                broken.append(f"{source.relative_to(ROOT)}: {name}")
        for relative, _ in _code_paths(text):
            if not any((base / relative).exists() for base in (ROOT, PACKAGE, source.parent)):
                broken.append(f"{source.relative_to(ROOT)}: {relative}")
    assert broken == []


def test_nothing_points_outside_the_repository() -> None:
    offending = []
    for path in [*DOCUMENTS, *SOURCES, *OTHER_FILES]:
        if path == Path(__file__).resolve():
            continue  # the patterns themselves
        for number, line in enumerate(path.read_text().splitlines(), start=1):
            if any(pattern.search(line) for pattern in OUTSIDE):
                offending.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert offending == []
