"""Dating a device reading (``rig/devices.py: dated_read``): a host stall inside a read must not
date it off by half the stall (the encoder is back-projected to a frame's exposure with it)."""

from __future__ import annotations

import time

import numpy as np

from microhands.rig.devices import READ_RETRIES, dated_read

STALL_S = 3e-3
"""A host stall inside a read (two busy cores here showed gaps of 1–7 ms in 20 s)."""


class Encoder:
    """An encoder whose reading is the instant it samples: every ``stall_every``-th read (or
    every read) stalls ``STALL_S`` after sampling, as a thread preempted inside a read does."""

    def __init__(self, stall_every: int | None = None, always_s: float = 0.0) -> None:
        self.stall_every, self.always_s, self.reads, self.stalls = stall_every, always_s, 0, 0

    def position_um(self) -> np.ndarray:
        self.reads += 1
        sampled = time.monotonic()
        if self.stall_every is not None and self.reads % self.stall_every == 0:
            self.stalls += 1
            time.sleep(STALL_S)
        if self.always_s:
            time.sleep(self.always_s)
        return np.array([sampled, 0.0])


def test_a_read_stalled_in_its_middle_is_taken_again() -> None:
    encoder = Encoder(stall_every=3)
    errors = []
    for _ in range(12):
        instant, value = dated_read(encoder.position_um)
        errors.append(abs(instant - value[0]))
    # dated by the middle of a stalled read, each stalled one would be 1.5 ms off
    assert max(errors) < 0.1 * STALL_S
    assert encoder.stalls >= 4
    assert encoder.reads == 12 + encoder.stalls  # each stalled read once more, no other


def test_a_device_whose_every_read_is_slow_is_read_once() -> None:
    encoder = Encoder(always_s=STALL_S)
    for _ in range(5):
        dated_read(encoder.position_um)
    assert encoder.reads == 5


def test_retries_are_bounded_when_every_read_after_the_first_stalls() -> None:
    encoder = Encoder()
    dated_read(encoder.position_um)  # a fast first read sets the device's fastest
    encoder.stall_every = 1
    instant, value = dated_read(encoder.position_um)
    assert encoder.reads == 1 + 1 + READ_RETRIES
    assert abs(instant - value[0]) < STALL_S  # the best of the slow ones: within its read
