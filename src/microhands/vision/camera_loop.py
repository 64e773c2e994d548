"""The camera pipeline end to end: frames → detections → tracks → measurements.

* Offline: :func:`track_stack` runs detection and tracking over an image stack (from a
  microscope or the synthetic camera); :func:`write_tracks` saves the tracks as CSV or NetCDF.
* Online: :class:`CameraMeasurement` is a :class:`microhands.vision.measurement.MeasurementModel`:
  it
  renders each frame of the simulated state with the synthetic camera, detects, tracks and
  delivers the measurement ``latency_frames`` late, so a simulation can feed its controller from
  the camera instead of the ground truth. It keeps the measured next to the true positions.
"""

from __future__ import annotations

import csv
import io
import os
from collections import deque
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from microhands.interface import Measurement
from microhands.storage.atomic import write_atomically
from microhands.vision.background import Background, fit_background
from microhands.vision.camera import CameraSpec, render
from microhands.vision.detection import DetectorSpec, FovDetections, detect
from microhands.vision.tracking import Tracker, TrackerSpec, TrackEvent, TrackFrame, flag_text

FloatArray = NDArray[np.float64]

TRACK_COLUMNS = ("frame", "time_s", "kind", "id", "hand", "x_um", "y_um", "angle_rad", "flags")
"""Columns of a tracks CSV file: one row per body per frame, stage frame, µm."""


def track_stack(
    frames: NDArray,
    *,
    detector: DetectorSpec,
    tracker: TrackerSpec,
    frame_interval_s: float,
    stage_position_um: FloatArray | None = None,
    background_every: int = 25,
) -> tuple[list[TrackFrame], Tracker]:
    """Detect and track every frame of a (T, ny, nx) stack.

    Identities come from the first frame (:meth:`Tracker.from_detections`). The background is
    refitted every ``background_every`` frames. ``stage_position_um`` (T, 2) is the encoder
    reading of each frame; ``None`` means a fixed stage at 0 (tracks in the FOV frame).
    """
    count = len(frames)
    z = np.zeros((count, 2)) if stage_position_um is None else np.asarray(stage_position_um)
    background: Background | None = None
    tracks: list[TrackFrame] = []
    state: Tracker | None = None
    for n in range(count):
        if background is None or n % max(background_every, 1) == 0:
            background = fit_background(frames[n], detector.background_block_px)
        seen = detect(frames[n], detector, background).to_fov_um(detector.pixel_size_um)
        if state is None:
            state = Tracker.from_detections(
                tracker, seen, bead_radius_um=detector.bead_radius_um, stage_position_um=z[0]
            )
        tracks.append(state.update(n, n * frame_interval_s, seen, z[n]))
    if state is None:
        raise ValueError("empty stack: no frames to track")
    return tracks, state


def _rows(tracks: Sequence[TrackFrame], fingertip_hand: NDArray[np.int64]) -> list[list[str]]:
    rows = []
    for t in tracks:
        for i, (x, y) in enumerate(t.fingertip_position_um):
            flags = flag_text(int(t.fingertip_flags[i]))
            rows.append([str(t.frame), f"{t.time_s:.6f}", "fingertip", str(i),
                         str(fingertip_hand[i]), f"{x:.4f}", f"{y:.4f}", "", flags])  # fmt: skip
        for k, (x, y) in enumerate(t.object_position_um):
            flags = flag_text(int(t.object_flags[k]))
            angle = f"{t.object_angle_rad[k]:.5f}"
            rows.append([str(t.frame), f"{t.time_s:.6f}", "object", str(k), str(k),
                         f"{x:.4f}", f"{y:.4f}", angle, flags])  # fmt: skip
    return rows


def tracks_dataset(tracks: Sequence[TrackFrame], fingertip_hand: NDArray[np.int64]) -> xr.Dataset:
    """The tracks as an :class:`xarray.Dataset` (dims ``frame``, ``fingertip``, ``object``)."""
    stack = lambda name: np.stack([getattr(t, name) for t in tracks])  # noqa: E731
    data = {
        "y": (("frame", "fingertip", "axis"), stack("fingertip_position_um"), {"units": "um"}),
        "x": (("frame", "object", "axis"), stack("object_position_um"), {"units": "um"}),
        "theta": (("frame", "object"), stack("object_angle_rad"), {"units": "rad"}),
        "fingertip_flags": (("frame", "fingertip"), stack("fingertip_flags")),
        "object_flags": (("frame", "object"), stack("object_flags")),
        "z": (("frame", "axis"), stack("stage_position_um"), {"units": "um"}),
        "fingertip_hand": (("fingertip",), np.asarray(fingertip_hand)),
    }
    coords = {"time": ("frame", [t.time_s for t in tracks], {"units": "s"}), "axis": ["x", "y"]}
    attrs = {"flags": "bits: 1 missed, 2 lost, 4 angle unobserved, 8 dropped frame"}
    return xr.Dataset(data, coords=coords, attrs=attrs)


def write_tracks(
    path: str | os.PathLike[str], tracks: Sequence[TrackFrame], fingertip_hand: NDArray[np.int64]
) -> Path:
    """Write tracks atomically: CSV (:data:`TRACK_COLUMNS`) or, for a ``.nc`` path, NetCDF."""
    target = Path(path)

    def write(name: str) -> None:
        if target.suffix == ".nc":
            tracks_dataset(tracks, fingertip_hand).to_netcdf(name, engine="h5netcdf")
            return
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(TRACK_COLUMNS)
        writer.writerows(_rows(tracks, fingertip_hand))
        Path(name).write_text(buffer.getvalue(), encoding="utf-8")

    return write_atomically(target, write)


class CameraMeasurement:
    """Measurements from the synthetic camera, detection and tracking (a measurement model).

    Parameters
    ----------
    camera
        The synthetic camera (its ``latency_frames`` delays the measurements).
    bead_radius_um
        Bead radius, scalar or (F,).
    object_semi_axes_um
        (O, 2) semi-axes of the objects, for rendering.
    fingertip_hand
        (F,) hand of each fingertip.
    rng
        Noise of the camera, frame drops and missed detections.
    detector, tracker
        Detection and tracking settings (default: matched to ``camera``).
    drop_probability
        Probability that a frame is lost (no image: the tracker predicts).
    miss_probability
        Probability that any one bead detection is missing from a frame.
    """

    def __init__(
        self,
        camera: CameraSpec,
        *,
        bead_radius_um: float | FloatArray,
        object_semi_axes_um: FloatArray,
        fingertip_hand: NDArray[np.int64],
        rng: np.random.Generator,
        detector: DetectorSpec | None = None,
        tracker: TrackerSpec | None = None,
        drop_probability: float = 0.0,
        miss_probability: float = 0.0,
    ) -> None:
        self.camera = camera
        radius = float(np.mean(bead_radius_um))
        self.detector = detector or DetectorSpec(
            pixel_size_um=camera.pixel_size_um, bead_radius_um=radius
        )
        self.tracker_spec = tracker or TrackerSpec()
        self._radius = bead_radius_um
        self._axes = np.asarray(object_semi_axes_um, dtype=float).reshape(-1, 2)
        self._hands = np.asarray(fingertip_hand, dtype=np.int64)
        self._rng = rng
        self._drop, self._miss = drop_probability, miss_probability
        self._background: Background | None = None
        self._tracker: Tracker | None = None
        self._queue: deque[Measurement] = deque()
        self.history: list[tuple[Measurement, TrackFrame]] = []
        """(truth, tracked) of every frame, in order."""

    @property
    def events(self) -> list[TrackEvent]:
        """Tracking events so far (missed detections, lost identities)."""
        return [] if self._tracker is None else self._tracker.events

    def _detections(self, truth: Measurement) -> FovDetections | None:
        if self._rng.random() < self._drop:
            return None
        z = truth.stage_position_um
        frame = render(self.camera, truth.fingertip_position_um - z, self._radius,
                       truth.object_position_um - z, self._axes, truth.object_angle_rad,
                       self._rng)  # fmt: skip
        if self._background is None:
            self._background = fit_background(frame, self.detector.background_block_px)
        seen = detect(frame, self.detector, self._background).to_fov_um(self.camera)
        if self._miss > 0 and len(seen.bead_position_um):
            keep = self._rng.random(len(seen.bead_position_um)) >= self._miss
            seen = FovDetections(
                bead_position_um=seen.bead_position_um[keep],
                object_position_um=seen.object_position_um,
                object_angle_rad=seen.object_angle_rad,
                object_semi_axes_um=seen.object_semi_axes_um,
            )
        return seen

    def observe(self, truth: Measurement) -> Measurement:
        """Image the true state, detect, track; deliver the measurement ``latency`` frames old."""
        frame = len(self.history)
        if self._tracker is None:  # identities known at the start, as an operator would set them
            self._tracker = Tracker(
                self.tracker_spec,
                fingertip_position_um=truth.fingertip_position_um,
                object_position_um=truth.object_position_um,
                object_angle_rad=truth.object_angle_rad,
                fingertip_hand=self._hands,
                time_s=truth.time_s,
                frame=frame,
            )
        tracked = self._tracker.update(
            frame, truth.time_s, self._detections(truth), truth.stage_position_um,
            truth.stage_velocity_um_s,
        )  # fmt: skip
        self.history.append((truth, tracked))
        self._queue.append(tracked.to_measurement())
        if len(self._queue) > self.camera.latency_frames + 1:
            self._queue.popleft()
        return self._queue[0]
