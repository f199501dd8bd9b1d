"""Emulated local sensing: what one planet robot perceives, in its own body frame.

The world side (which knows every global pose) builds one :class:`Observation` per planet each
step. An observation carries only relative, local quantities: the pivot's position estimated from
radio signal strength, the robot's compass heading relative to the packing's compass orientation,
spill samples of the vision disc, neighbours in sight with their light-signalled states, and the
distance-sensor readings. No global pose is in it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Distance-sensor mounts of the GRITSbot (x, y, heading) in the body frame, and the forward shift
# of the pose before the rays start (facts of the Robotarium hardware).
SENSOR_MOUNTS = np.array(
    [
        [-0.04, 0.04, np.pi],
        [0.0, 0.06, np.pi / 2],
        [0.04, 0.05, np.pi / 4],
        [0.05, 0.0, 0.0],
        [0.04, -0.05, -np.pi / 4],
        [0.0, -0.06, -np.pi / 2],
        [-0.04, -0.04, -np.pi],
    ]
)
SENSOR_CENTER_OFFSET = 0.01

#: Light-signal code of the pivot robot and of a stopped (failed) robot.
PIVOT_SIGNAL = 0
FAILED_SIGNAL = -1


@dataclass(frozen=True, eq=False)
class Observation:
    """One planet robot's local perception at one step (body frame: x forward, y left).

    Attributes
    ----------
    pivot : (2,) estimated position of the pivot relative to the robot.
    compass : robot heading minus the packing's compass heading, radians.
    vision_xy : (K, 2) positions of the vision samples (a disc of radius r_vision).
    vision_spill : (K,) whether spill is seen at each sample.
    spill_here : spill under the robot's centre.
    neighbours : (M, 2) positions of the robots within r_vision (the pivot included).
    neighbour_signals : (M,) their light signals: 0 pivot, -1 stopped, else the state 1-4.
    distances : (7,) distance-sensor readings (-1: no hit) or ``None`` without sensors.
    vision_ok : ``False`` when the vision sensor has failed.
    """

    pivot: np.ndarray
    compass: float
    vision_xy: np.ndarray
    vision_spill: np.ndarray
    spill_here: bool
    neighbours: np.ndarray
    neighbour_signals: np.ndarray
    distances: np.ndarray | None = None
    vision_ok: bool = True


def vision_template(r_vision: float, resolution: float, sample_spacing: float) -> np.ndarray:
    """Integer cell offsets (K, 2) of the vision samples, as (row, column) pairs.

    The samples are every ``stride``-th cell (``stride = round(sample_spacing / resolution)``)
    whose centre lies within ``r_vision`` of the robot's cell.
    """
    stride = max(1, round(sample_spacing / resolution))
    reach = int(np.ceil(r_vision / resolution))
    steps = np.arange(-(reach // stride) * stride, reach + 1, stride)
    rows, cols = np.meshgrid(steps, steps, indexing="ij")
    keep = (rows**2 + cols**2) * resolution**2 <= r_vision**2
    return np.stack([rows[keep], cols[keep]], axis=1)


def sensor_hit_points(distances: np.ndarray) -> np.ndarray:
    """Body-frame points (H, 2) where the distance-sensor rays hit something."""
    hit = distances >= 0
    mounts = SENSOR_MOUNTS[hit]
    rng = distances[hit]
    x = mounts[:, 0] + SENSOR_CENTER_OFFSET + rng * np.cos(mounts[:, 2])
    y = mounts[:, 1] + rng * np.sin(mounts[:, 2])
    return np.stack([x, y], axis=1)


class ObservationBuilder:
    """World-side builder of every planet's :class:`Observation` from global state.

    Parameters
    ----------
    r_vision : vision radius, metres.
    sample_spacing : spacing of vision samples, metres.
    range_noise, bearing_noise : std of the radio estimate of the pivot (metres, radians).
    rng : generator for the sensing noise.
    """

    def __init__(
        self,
        r_vision: float,
        sample_spacing: float,
        range_noise: float = 0.0,
        bearing_noise: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.r_vision = float(r_vision)
        self.sample_spacing = float(sample_spacing)
        self.range_noise = float(range_noise)
        self.bearing_noise = float(bearing_noise)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._template: np.ndarray | None = None
        self._template_key: tuple[float, float] | None = None

    def _offsets(self, resolution: float) -> np.ndarray:
        key = (resolution, self.sample_spacing)
        if self._template_key != key:
            self._template = vision_template(self.r_vision, resolution, self.sample_spacing)
            self._template_key = key
        assert self._template is not None
        return self._template

    def build(
        self,
        poses: np.ndarray,
        pivot_index: int,
        packing_heading: float,
        spill: np.ndarray,
        bounds: tuple[float, float, float, float],
        resolution: float,
        signals: np.ndarray,
        distances: np.ndarray | None = None,
        vision_ok: np.ndarray | None = None,
    ) -> list[Observation | None]:
        """Observations of all robots (``None`` at the pivot's index).

        Parameters
        ----------
        poses : (3, N) global poses.
        pivot_index : column of the pivot robot.
        packing_heading : compass orientation of the packing, radians.
        spill : (ny, nx) boolean raster of remaining spill over ``bounds``.
        bounds : (x_min, x_max, y_min, y_max) of the raster.
        resolution : cell size of the raster.
        signals : (N,) light signal of every robot.
        distances : (7, N) distance-sensor readings, or ``None``.
        vision_ok : (N,) vision health flags, or ``None`` (all healthy).
        """
        n = poses.shape[1]
        x, y, th = poses
        x_min, _, y_min, _ = bounds
        ny, nx = spill.shape
        offsets = self._offsets(resolution)
        reach = int(np.abs(offsets).max())

        # Vision samples of all robots at once: cell indices, then body-frame coordinates.
        col0 = np.floor((x - x_min) / resolution).astype(np.int64)
        row0 = np.floor((y - y_min) / resolution).astype(np.int64)
        rows = row0[:, None] + offsets[None, :, 0]
        cols = col0[:, None] + offsets[None, :, 1]
        flat_spill = spill.reshape(-1)
        if (
            row0.min() >= reach
            and col0.min() >= reach
            and (row0.max() < ny - reach and col0.max() < nx - reach)
        ):
            seen = flat_spill[rows * nx + cols]
        else:
            inside = (rows >= 0) & (rows < ny) & (cols >= 0) & (cols < nx)
            flat = np.clip(rows, 0, ny - 1) * nx + np.clip(cols, 0, nx - 1)
            seen = flat_spill[flat] & inside
        cx = x_min + (col0 + 0.5) * resolution - x
        cy = y_min + (row0 + 0.5) * resolution - y
        dx = cx[:, None] + (offsets[:, 1] * resolution)[None, :]
        dy = cy[:, None] + (offsets[:, 0] * resolution)[None, :]
        c, s = np.cos(th)[:, None], np.sin(th)[:, None]
        body = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=2)

        inside_here = (row0 >= 0) & (row0 < ny) & (col0 >= 0) & (col0 < nx)
        here = flat_spill[np.clip(row0, 0, ny - 1) * nx + np.clip(col0, 0, nx - 1)] & inside_here

        # Pivot estimate from radio signal strength: range and bearing with Gaussian noise.
        px, py = x[pivot_index], y[pivot_index]
        rel_x, rel_y = px - x, py - y
        rng_true = np.hypot(rel_x, rel_y)
        bearing = np.arctan2(rel_y, rel_x) - th
        if self.range_noise > 0:
            rng_true = np.abs(rng_true + self.rng.normal(0.0, self.range_noise, n))
        if self.bearing_noise > 0:
            bearing = bearing + self.rng.normal(0.0, self.bearing_noise, n)
        pivot_body = np.stack([rng_true * np.cos(bearing), rng_true * np.sin(bearing)], axis=1)

        # Neighbours within r_vision, in each robot's frame.
        ddx = x[None, :] - x[:, None]
        ddy = y[None, :] - y[:, None]
        in_sight = (ddx**2 + ddy**2 <= self.r_vision**2) & ~np.eye(n, dtype=bool)
        nb_x = c * ddx + s * ddy
        nb_y = -s * ddx + c * ddy

        observations: list[Observation | None] = []
        for i in range(n):
            if i == pivot_index:
                observations.append(None)
                continue
            ok = True if vision_ok is None else bool(vision_ok[i])
            j = np.flatnonzero(in_sight[i])
            observations.append(
                Observation(
                    pivot=pivot_body[i],
                    compass=float(th[i] - packing_heading),
                    vision_xy=body[i] if ok else body[i, :0],
                    vision_spill=seen[i] if ok else seen[i, :0],
                    spill_here=bool(here[i]) if ok else False,
                    neighbours=np.stack([nb_x[i, j], nb_y[i, j]], axis=1),
                    neighbour_signals=signals[j],
                    distances=None if distances is None else distances[:, i],
                    vision_ok=ok,
                )
            )
        return observations
