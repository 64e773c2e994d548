"""The paper's three experiments (Section 4): registry, claims, runs and the report.

:data:`EXPERIMENTS` describes each experiment (packaged scenario, the paper's snapshot times,
the numbers its claims need) and how its claims are measured from a result file;
:func:`run_experiment` runs one and draws its figures; :func:`write_report` writes
``report.md`` and ``summary.json``. Measures and thresholds: :mod:`.measures`.
"""

from microhands.experiments.measures import Claim as Claim
from microhands.experiments.registry import EXPERIMENTS as EXPERIMENTS
from microhands.experiments.registry import Experiment as Experiment
from microhands.experiments.registry import get_experiment as get_experiment
from microhands.experiments.runner import ExperimentOutcome as ExperimentOutcome
from microhands.experiments.runner import load_experiment as load_experiment
from microhands.experiments.runner import measure as measure
from microhands.experiments.runner import run_experiment as run_experiment
from microhands.experiments.runner import write_report as write_report

__all__ = [
    "EXPERIMENTS",
    "Claim",
    "Experiment",
    "ExperimentOutcome",
    "get_experiment",
    "load_experiment",
    "measure",
    "run_experiment",
    "write_report",
]
