"""The device seams of a rig: camera, stage and trap device, with nothing simulator-specific.

Units: µm, s; trap positions in the FOV frame (origin at the camera's corner), stage positions
of the FOV origin in the sample (stage) frame, as everywhere in microhands.
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
T = TypeVar("T")


READ_RETRIES = 2
"""Extra reads :func:`dated_read` may take when a read took much longer than its device's
fastest."""
SLOW_READ_S = 1e-4
"""A read is dated anew when it took more than twice its device's fastest read plus this."""

_FASTEST_READ_S: weakref.WeakKeyDictionary[object, float] = weakref.WeakKeyDictionary()


def dated_read(read: Callable[[], T]) -> tuple[float, T]:
    """A device reading and its instant (``time.monotonic``): the middle of the clock readings
    around it, so a host that switches threads between the read and the clock does not date it
    late.

    The instant is known only within the read's duration. A read that took more than twice the
    fastest read of its device (the object ``read`` is a method of) plus :data:`SLOW_READ_S` —
    the host stalled the thread in the middle of it — is taken again, up to
    :data:`READ_RETRIES` times, and the shortest is kept: a stall of 1 ms inside a read would
    date it up to 0.5 ms off (2.5 nm of a stage moving at 5 µm/s). A device whose every read is
    slow (a serial controller) sets its own fastest read and is not read twice. ``read`` must
    be free of side effects (a position, not a differentiated velocity)."""
    owner = getattr(read, "__self__", read)
    try:
        fastest = _FASTEST_READ_S.get(owner, math.inf)
    except TypeError:  # not weakly referable: no memory of its reads
        owner, fastest = None, math.inf
    took, instant, value = _timed(read)
    fastest = min(fastest, took)
    for _ in range(READ_RETRIES):
        if took <= 2.0 * fastest + SLOW_READ_S:
            break
        again, at, reading = _timed(read)
        fastest = min(fastest, again)
        if again < took:
            took, instant, value = again, at, reading
    if owner is not None:
        _FASTEST_READ_S[owner] = fastest
    return instant, value


def _timed(read: Callable[[], T]) -> tuple[float, float, T]:
    """How long ``read()`` took, the middle of it, and its value."""
    before = time.monotonic()
    value = read()
    after = time.monotonic()
    return after - before, 0.5 * (before + after), value


class DeviceError(RuntimeError):
    """A device failed (the message names the device and what it reported)."""


class DeviceTimeoutError(DeviceError):
    """A device did not answer within its timeout."""


@dataclass(frozen=True, kw_only=True, slots=True)
class Frame:
    """One camera image and when it was taken.

    Two instants on the rig's monotonic clock (``time.monotonic``): when the image *shows* the
    sample (the middle of its exposure) and when it *arrived* (was in the buffer for the loop).
    They differ by half the exposure plus readout and transfer, a few ms at 210 frames/s: the
    state a frame shows is placed at ``exposure_s`` (the encoder is back-projected there, the
    controller's clock runs on it); latency and deadline run from ``timestamp_s``.

    Parameters
    ----------
    image
        (ny, nx) grey image.
    timestamp_s
        Arrival time.
    index
        Frame number since the sequence started (gaps: frames the camera dropped).
    exposure_s
        Mid-exposure time (``None``: the arrival time, a camera with no delay).
    """

    image: NDArray
    timestamp_s: float
    index: int
    exposure_s: float | None = None

    @property
    def shows_s(self) -> float:
        """The instant the image shows: ``exposure_s``, or the arrival time if not known."""
        return self.timestamp_s if self.exposure_s is None else self.exposure_s


@runtime_checkable
class Camera(Protocol):
    """A camera that streams frames."""

    def start(self) -> None:
        """Start a continuous sequence acquisition."""
        ...

    def stop(self) -> None:
        """Stop the sequence."""
        ...

    def next_frame(self, timeout_s: float) -> Frame:
        """The next frame; :class:`DeviceTimeoutError` if none comes within ``timeout_s``."""
        ...


@runtime_checkable
class Stage(Protocol):
    """A motorised XY stage with encoders."""

    def position_um(self) -> FloatArray:
        """Encoder position (2,)."""
        ...

    def velocity_um_s(self) -> FloatArray:
        """Encoder velocity (2,) (differentiated positions where the stage has no velocity)."""
        ...

    def set_velocity_um_s(self, velocity: FloatArray) -> None:
        """Move at ``velocity`` until told otherwise (docs/rig.md, the stage drive)."""
        ...

    def stop(self) -> None:
        """Stop moving (safe state)."""
        ...


@runtime_checkable
class TrapDevice(Protocol):
    """A multiple-trap device (AOD pair, SLM, galvo mirrors)."""

    latency_s: float
    """Time from a command to the traps being there."""
    max_update_rate_Hz: float
    """Fastest rate of new trap patterns."""

    def set_positions(self, positions_fov_um: FloatArray) -> None:
        """Move the N traps to ``positions_fov_um`` (N, 2)."""
        ...

    def hold(self) -> None:
        """Keep the traps where they are, ignoring later commands (safe state)."""
        ...
