"""Compare two folders of result files variable by variable, bit for bit.

Used to show that a change which must not alter the numbers (a refactoring, a move of modules)
did not: run ``microhands reproduce all --out A`` on the commit before and ``--out B`` on the
commit after, then

    python scripts/compare_results.py A B

Every ``*.nc`` file in A must exist in B with the same variables, coordinates, dimensions and
attributes (``microhands_version`` excepted), and every array must be identical: same dtype,
same shape, the same bits (NaN equal to NaN in the same place). Prints one line per file and
exits 1 if any differs, 2 on bad input.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import xarray as xr

IGNORED_ATTRIBUTES = frozenset({"microhands_version"})


def _same_array(a: np.ndarray, b: np.ndarray) -> bool:
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.dtype.kind in "fc":
        return a.tobytes() == b.tobytes()
    return bool(np.array_equal(a, b))


def differences(first: Path, second: Path) -> list[str]:
    """What differs between two result files (empty: identical)."""
    found: list[str] = []
    with xr.open_dataset(first) as a, xr.open_dataset(second) as b:
        a.load()
        b.load()
        names_a = set(a.variables)
        names_b = set(b.variables)
        found += [f"only in {first.name}: {n}" for n in sorted(names_a - names_b)]
        found += [f"only in {second.name}: {n}" for n in sorted(names_b - names_a)]
        for name in sorted(names_a & names_b):
            va, vb = a.variables[name], b.variables[name]
            if va.dims != vb.dims:
                found.append(f"{name}: dims {va.dims} != {vb.dims}")
            elif not _same_array(va.values, vb.values):
                found.append(f"{name}: values differ")
            if va.attrs != vb.attrs:
                found.append(f"{name}: attributes differ")
        attrs_a = {k: v for k, v in a.attrs.items() if k not in IGNORED_ATTRIBUTES}
        attrs_b = {k: v for k, v in b.attrs.items() if k not in IGNORED_ATTRIBUTES}
        for key in sorted(set(attrs_a) | set(attrs_b)):
            if str(attrs_a.get(key)) != str(attrs_b.get(key)):
                found.append(f"attribute {key} differs")
    return found


def main(argv: list[str]) -> int:
    """Compare the folders named in ``argv``; return the exit code."""
    if len(argv) != 2:
        print("usage: python scripts/compare_results.py FOLDER_A FOLDER_B", file=sys.stderr)
        return 2
    first, second = (Path(p) for p in argv)
    for folder in (first, second):
        if not folder.is_dir():
            print(f"error: {folder}: not a folder", file=sys.stderr)
            return 2
    files = sorted(first.glob("*.nc"))
    if not files:
        print(f"error: {first}: no result files (*.nc)", file=sys.stderr)
        return 2
    failed = 0
    for path in files:
        other = second / path.name
        if not other.is_file():
            print(f"{path.name}: missing in {second}")
            failed += 1
            continue
        found = differences(path, other)
        with xr.open_dataset(path) as ds:
            n_values = sum(int(v.size) for v in ds.variables.values())
        if found:
            failed += 1
            print(f"{path.name}: DIFFERENT ({'; '.join(found[:5])})")
        else:
            print(f"{path.name}: identical ({len(ds.variables)} variables, {n_values} values)")
    print(f"{len(files) - failed} of {len(files)} files identical")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
