"""Dask worker set-up: a numba cache of its own, and the kernels compiled before the first task.

Several processes writing one numba cache at once can corrupt it (numba bug #4807,
https://github.com/numba/numba/issues/4807), so every worker gets its own cache directory,
``<cache root>/worker-<worker name>``: the root is
``$MICROHANDS_NUMBA_CACHE`` or ``~/.cache/microhands/numba``, and a LocalCluster's workers are
named 0, 1, …, so each finds its own cache again on the next sweep. The plug-in then runs the
sweep's first scenario for a few frames, which compiles (or loads from that cache) every kernel
the tasks need, once per worker, before the worker takes a task; a worker that is restarted
(after a crash or a kill) does the same again.
"""

from __future__ import annotations

import copy
import os
import re
import sys
from pathlib import Path
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

WARMUP_FRAMES = 3
"""Frames the warm-up simulates."""


def cache_root() -> Path:
    """Root of the per-worker numba caches."""
    env = os.environ.get("MICROHANDS_NUMBA_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "microhands" / "numba"


def _redirect_numba_cache(directory: Path) -> int:
    """Point numba, and every cached kernel of microhands already defined, at ``directory``.

    Returns the number of kernels redirected. Kernels are defined when their module is imported,
    which happens before a plug-in runs; none has been compiled or loaded yet, so re-enabling
    caching makes each look up, and write, its cache in the new place.
    """
    import numba.core.config
    from numba.core.caching import NullCache
    from numba.core.dispatcher import Dispatcher

    directory.mkdir(parents=True, exist_ok=True)
    os.environ["NUMBA_CACHE_DIR"] = str(directory)
    numba.core.config.reload_config()
    redirected = 0
    for name, module in list(sys.modules.items()):
        if not name.startswith("microhands.") or module is None:
            continue
        for value in vars(module).values():
            if isinstance(value, Dispatcher) and not isinstance(value._cache, NullCache):
                value.enable_caching()
                redirected += 1
    return redirected


def warm_up(scenario: dict[str, Any]) -> None:
    """Simulate ``scenario`` for :data:`WARMUP_FRAMES` frames (compiles the kernels it uses)."""
    from microhands.scenario.loading import validate_scenario
    from microhands.simulator import simulate

    data = copy.deepcopy(scenario)
    timing = data.setdefault("timing", {})
    rate = float(timing.get("control_rate_Hz") or 210.0)
    timing["duration_s"] = WARMUP_FRAMES / rate
    data["timeline"] = []
    parsed = validate_scenario(data, source="warm-up")
    setup = parsed.to_setup()
    simulate(setup, parsed.make_controller(setup), progress=False)


class NumbaWorkerSetup(WorkerPlugin):
    """Per-worker numba cache and warm-up (see the module docstring).

    Parameters
    ----------
    scenario
        The scenario data to warm up with (the sweep's first run).
    root
        Root of the per-worker caches (default :func:`cache_root`).
    """

    name = "microhands-numba"

    def __init__(self, scenario: dict[str, Any], root: str | None = None) -> None:
        self.scenario = scenario
        self.root = root or str(cache_root())

    def setup(self, worker: Any) -> None:
        """Redirect the cache to this worker's directory, then warm up."""
        safe = re.sub(r"[^\w.-]", "_", str(worker.name))
        _redirect_numba_cache(Path(self.root) / f"worker-{safe}")
        warm_up(self.scenario)
