"""microhands: cooperative optical micro-manipulation with micro-hands and a robotic stage.

Units throughout: µm, s, pN (see :mod:`microhands.units`).
"""

from microhands.config import MeasurementSpec as MeasurementSpec
from microhands.config import SimulationSetup as SimulationSetup
from microhands.config import TimingSpec as TimingSpec
from microhands.controllers import HoldController as HoldController
from microhands.controllers import OpenLoopController as OpenLoopController
from microhands.events import Event as Event
from microhands.interface import Command as Command
from microhands.interface import Controller as Controller
from microhands.interface import Measurement as Measurement
from microhands.interface import RigDescription as RigDescription
from microhands.layout import FingertipSpec as FingertipSpec
from microhands.layout import HandSpec as HandSpec
from microhands.layout import Layout as Layout
from microhands.parameters import BeadSpec as BeadSpec
from microhands.parameters import Medium as Medium
from microhands.parameters import ObjectSpec as ObjectSpec
from microhands.parameters import RigSpec as RigSpec
from microhands.parameters import StageSpec as StageSpec
from microhands.parameters import TrapSpec as TrapSpec
from microhands.result import SimulationResult as SimulationResult
from microhands.result import load_result as load_result
from microhands.simulator import simulate as simulate

__all__ = [
    "BeadSpec",
    "Command",
    "Controller",
    "Event",
    "FingertipSpec",
    "HandSpec",
    "HoldController",
    "Layout",
    "Measurement",
    "MeasurementSpec",
    "Medium",
    "ObjectSpec",
    "OpenLoopController",
    "RigDescription",
    "RigSpec",
    "SimulationResult",
    "SimulationSetup",
    "StageSpec",
    "TimingSpec",
    "TrapSpec",
    "load_result",
    "simulate",
]
