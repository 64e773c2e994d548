"""The result of a run: named time series, events and provenance; NetCDF in and out.

Row n of every time series belongs to frame n: the true state at ``time[n]``, the command the
controller issued from that frame's measurement, and the contact forces averaged over the frame
that followed. Result files open with ``xarray.open_dataset`` alone (dims ``time``,
``fingertip``, ``object``, ``hand``, ``axis``, ``event``; units in each variable's ``units``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from microhands.storage.atomic import write_atomically
from microhands.storage.events import EVENT_VALUE_UNITS, Event

FloatArray = NDArray[np.float64]

_SERIES: dict[str, tuple[tuple[str, ...], str, str]] = {
    # name: (dims after time, units, description)
    "z": (("axis",), "um", "stage position (FOV origin in the stage frame)"),
    "z_velocity": (("axis",), "um/s", "stage velocity"),
    "z_desired": (("axis",), "um", "stage position the controller aims at"),
    "u": (("axis",), "pN", "stage drive input"),
    "y": (("fingertip", "axis"), "um", "fingertip (bead) centres, stage frame"),
    "q": (("fingertip", "axis"), "um", "commanded trap centres, FOV frame"),
    "q_actual": (("fingertip", "axis"), "um", "actual trap centres, FOV frame"),
    "x": (("object", "axis"), "um", "object centres, stage frame"),
    "theta": (("object",), "rad", "object orientations"),
    "fingertip_contact_force": (("fingertip", "axis"), "pN", "mean contact force on fingertips"),
    "object_contact_force": (("object", "axis"), "pN", "mean contact force on objects"),
    "object_contact_torque": (("object",), "pN um", "mean contact torque on objects"),
    "max_overlap": ((), "um", "largest interpenetration left by the contact solver"),
    "y_measured": (("fingertip", "axis"), "um", "fingertip centres as the controller saw them"),
    "x_measured": (("object", "axis"), "um", "object centres as the controller saw them"),
    "theta_measured": (("object",), "rad", "object orientations as the controller saw them"),
    "z_measured": (("axis",), "um", "stage position as the controller saw it"),
}


TELEMETRY_DIMS: dict[str, tuple[tuple[str, ...], str, str]] = {
    # controller signals with known meaning: (dims after time, units, description)
    "region_error": (("hand",), "um^(2beta-1)", "region error norm |Δξ_k| (15)"),
    "region_error_vector": (("hand", "axis"), "um^(2beta-1)", "region error Δξ_k (15)"),
    "region_potential": (("hand",), "um^(2beta)", "region potential Q_k (14)"),
    "region_reference": (("hand", "axis"), "um", "reference point x_o of each hand's region"),
    "region_scaling": (("hand", "axis"), "", "scaling S(t) of each hand's region (diagonal)"),
    "phi_hat": (("hand", "axis"), "s", "adaptive estimate φ̂_k (37)"),
    "theta_hat_z": (("stage_parameter",), "", "stage estimate θ̂z = (m1, m2, b1, b2) (43)"),
    "stage_sliding": (("axis",), "um/s", "stage sliding vector s (40)"),
    "hand_angle": (("hand",), "rad", "rotation of each hand's formation since the start"),
    "lyapunov": ((), "", "Lyapunov function V (48)-(50)"),
    "lyapunov_region": ((), "", "V: sum of Q_k"),
    "lyapunov_hand_adaptation": ((), "", "V: hand adaptation terms"),
    "lyapunov_stage_sliding": ((), "", "V: 1/2 s^T M s"),
    "lyapunov_stage_adaptation": ((), "", "V: stage adaptation term"),
    "collision_pairs": ((), "1", "pairs of fingertips of different hands closer than r"),
    "collision_guarded": ((), "1", "collision pairs pushed straight apart by the guard"),
    "saturated": ((), "1", "fingertips whose trap command was saturated"),
    "speed_limited_hands": ((), "1", "hands whose region feedback was scaled to the speed cap"),
    "phase_started": (("phase",), "1", "1 once the task phase has started"),
    "phase_finished": (("phase",), "1", "1 once the task phase has finished"),
}
"""Dims, units and meaning of the telemetry of the paper's controller; other signals get
generic dims ``<name>_dim<i>``."""


@dataclass(kw_only=True)
class SimulationResult:
    """Recorded run.

    Attributes
    ----------
    time
        Frame times in s, (T,).
    series
        Name → array (T, ...) for every entry of the table above (see :func:`describe`).
    telemetry
        Controller signals, name → (T, ...).
    fingertip_hand, hand_object
        Which hand each fingertip belongs to (−1: none) and which object each hand grasps.
    fingertip_radius_um, object_semi_axes_um
        Body sizes, (F,) and (O, 2) (body-frame semi-axes; equal for circles).
    events
        Discrete events in time order.
    attrs
        Provenance: scenario text, seed, package version, plant, time steps.
    """

    time: FloatArray
    series: dict[str, FloatArray]
    telemetry: dict[str, FloatArray] = field(default_factory=dict)
    fingertip_hand: NDArray[np.int64]
    hand_object: NDArray[np.int64]
    fingertip_radius_um: FloatArray
    object_semi_axes_um: FloatArray
    events: list[Event] = field(default_factory=list)
    attrs: dict[str, str | int | float] = field(default_factory=dict)

    def __getitem__(self, name: str) -> FloatArray:
        """A recorded series or telemetry signal by name."""
        if name in self.series:
            return self.series[name]
        return self.telemetry[name]

    def events_of(self, kind: str) -> list[Event]:
        """Events of one kind."""
        return [e for e in self.events if e.kind == kind]

    # -- xarray / NetCDF ---------------------------------------------------------------------
    def to_dataset(self) -> xr.Dataset:
        """The result as a self-describing :class:`xarray.Dataset`."""
        data_vars: dict[str, xr.Variable] = {}
        for name, values in self.series.items():
            dims, units, description = _SERIES[name]
            data_vars[name] = xr.Variable(
                ("time", *dims), values, {"units": units, "long_name": description}
            )
        for name, values in self.telemetry.items():
            if name in TELEMETRY_DIMS and len(TELEMETRY_DIMS[name][0]) == values.ndim - 1:
                dims, units, description = TELEMETRY_DIMS[name]
                attrs = {"units": units, "long_name": description}
            else:
                dims = tuple(f"{name}_dim{i}" for i in range(values.ndim - 1))
                attrs = {}
            data_vars[name] = xr.Variable(("time", *dims), values, {**attrs, "role": "telemetry"})
        data_vars["fingertip_hand"] = xr.Variable(
            ("fingertip",), self.fingertip_hand,
            {"units": "1", "long_name": "hand of each fingertip, -1: none"},
        )  # fmt: skip
        data_vars["hand_object"] = xr.Variable(
            ("hand",), self.hand_object, {"units": "1", "long_name": "object grasped by each hand"}
        )
        data_vars["fingertip_radius"] = xr.Variable(
            ("fingertip",), self.fingertip_radius_um, {"units": "um", "long_name": "bead radius"}
        )
        data_vars["object_semi_axes"] = xr.Variable(
            ("object", "axis"),
            self.object_semi_axes_um.reshape(-1, 2),
            {"units": "um", "long_name": "object semi-axes along its body axes"},
        )
        data_vars["event_time"] = xr.Variable(
            ("event",), np.array([e.time_s for e in self.events], dtype=float), {"units": "s"}
        )
        for attr in ("kind", "body", "other"):
            data_vars[f"event_{attr}"] = xr.Variable(
                ("event",), np.array([getattr(e, attr) for e in self.events], dtype=str)
            )
        data_vars["event_value"] = xr.Variable(
            ("event",), np.array([e.value for e in self.events], dtype=float),
            {"units": "see event_value_units", "long_name": "number qualifying the event"},
        )  # fmt: skip
        data_vars["event_value_units"] = xr.Variable(
            ("event",), np.array([EVENT_VALUE_UNITS.get(e.kind, ("", ""))[0] for e in self.events],
                                 dtype=str),
            {"long_name": "unit of event_value, by event kind"},
        )  # fmt: skip
        n_tips, n_objects = (
            len(self.fingertip_hand),
            self.object_semi_axes_um.reshape(-1, 2).shape[0],
        )
        n_hands = len(self.hand_object)
        coords = {
            "time": ("time", self.time, {"units": "s"}),
            "axis": ["x", "y"],
            "fingertip": ("fingertip", np.arange(n_tips), {"units": "1"}),
            "fingertip_name": ("fingertip", [f"fingertips[{i}]" for i in range(n_tips)]),
            "object": ("object", np.arange(n_objects), {"units": "1"}),
            "object_name": ("object", [f"objects[{k}]" for k in range(n_objects)]),
            "hand": ("hand", np.arange(n_hands), {"units": "1"}),
            "hand_name": ("hand", [f"hands[{k}]" for k in range(n_hands)]),
        }
        return xr.Dataset(data_vars, coords=coords, attrs=dict(self.attrs))

    @classmethod
    def from_dataset(cls, ds: xr.Dataset) -> SimulationResult:
        """Rebuild a result from :meth:`to_dataset`'s output."""
        series = {name: ds[name].values for name in _SERIES if name in ds}
        telemetry = {
            str(name): ds[name].values
            for name in ds.data_vars
            if ds[name].attrs.get("role") == "telemetry"
        }
        events = [
            Event(time_s=float(t), kind=str(k), body=str(b), other=str(o), value=float(v))  # type: ignore[arg-type]
            for t, k, b, o, v in zip(
                ds["event_time"].values, ds["event_kind"].values, ds["event_body"].values,
                ds["event_other"].values, ds["event_value"].values, strict=True,
            )
        ]  # fmt: skip
        return cls(
            time=ds["time"].values,
            series=series,
            telemetry=telemetry,
            fingertip_hand=ds["fingertip_hand"].values.astype(np.int64),
            hand_object=ds["hand_object"].values.astype(np.int64),
            fingertip_radius_um=ds["fingertip_radius"].values,
            object_semi_axes_um=ds["object_semi_axes"].values.reshape(-1, 2),
            events=events,
            attrs=dict(ds.attrs),
        )

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the result as NetCDF-4 (h5netcdf), atomically.

        The file is written to a temporary name in the same directory and renamed over
        ``path`` only when complete, so ``path`` never holds a half-written file.
        """
        target = Path(path)
        if not target.parent.is_dir():
            raise FileNotFoundError(f"output directory {target.parent} does not exist")
        return write_atomically(
            target,
            lambda name: self.to_dataset().to_netcdf(name, engine="h5netcdf", invalid_netcdf=False),
        )


def load_result(path: str | os.PathLike[str]) -> SimulationResult:
    """Read a result file written by :meth:`SimulationResult.save`."""
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return SimulationResult.from_dataset(ds.load())


def describe() -> dict[str, tuple[tuple[str, ...], str, str]]:
    """Dims, units and meaning of every recorded series."""
    return dict(_SERIES)
