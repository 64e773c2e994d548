"""Shared builders for tests: small layouts on the default rig."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from microhands.config import SimulationSetup, TimingSpec
from microhands.physics.layout import FingertipSpec, HandSpec, Layout
from microhands.physics.parameters import ObjectSpec, RigSpec

FOV_CENTRE = (24.0, 18.0)


def grasp_layout(
    *,
    object_spec: ObjectSpec,
    n_fingers: int = 4,
    clearance_um: float = 0.05,
    bead_radius_um: float = 2.5,
) -> Layout:
    """One object caged by ``n_fingers`` beads evenly spaced around it, just apart from it."""
    cx, cy = object_spec.position_um
    reach = max(object_spec.semi_axes_um) + bead_radius_um + clearance_um
    angles = 2 * np.pi * np.arange(n_fingers) / n_fingers + object_spec.angle_rad
    tips = tuple(
        FingertipSpec(position_um=(cx + reach * np.cos(a), cy + reach * np.sin(a)), hand=0)
        for a in angles
    )
    return Layout(fingertips=tips, objects=(object_spec,), hands=(HandSpec(object=0),))


def make_setup(
    layout: Layout, *, duration_s: float, rig: RigSpec | None = None, **kw
) -> SimulationSetup:
    """A set-up on the default rig (or ``rig``), timing overrides passed as keywords."""
    timing_fields = {f.name for f in dataclasses.fields(TimingSpec)}
    timing = TimingSpec(
        duration_s=duration_s, **{k: v for k, v in kw.items() if k in timing_fields}
    )
    rest = {k: v for k, v in kw.items() if k not in timing_fields}
    return SimulationSetup(rig=rig or RigSpec(), layout=layout, timing=timing, **rest)


@pytest.fixture
def circle_object() -> ObjectSpec:
    """A cornflour-sized circular object (8 µm across) in the middle of the FOV."""
    return ObjectSpec(shape="circle", semi_axes_um=(4.0, 4.0), position_um=FOV_CENTRE)
