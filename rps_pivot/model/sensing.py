"""Emulated local sensing: what one planet robot perceives, in its own body frame.

The world side (which knows every global pose) builds one :class:`Observation` per planet each
step. An observation carries only relative, local quantities: the pivot's position estimated from
radio signal strength (only within the radio range r_comm: farther away there is no fix), the
robot's compass heading relative to the packing's compass orientation, spill samples of the vision
disc, neighbours in sight with their light-signalled states (range and bearing, optionally noisy
and with dropouts), and the distance-sensor readings. No global pose is in it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: Light-signal code of the pivot robot and of a stopped (failed) robot.
PIVOT_SIGNAL = 0
FAILED_SIGNAL = -1

#: kernel(builder, x, y, planets, ci, si, spill, bounds, resolution, ok, rng, cos_b, sin_b, fix,
#: turn) -> (seen (n, K) bool, body_x (n, K) float32, body_y (n, K) float32, here (n,) bool,
#: owner (M,) int64, other (M,) int64, neighbours (M, 2), pivot (n, 2), pivot_fix (n,) bool,
#: pivot_heading (n,)): :meth:`ObservationBuilder._local_numpy`'s arguments and results
ObservationKernel = Callable[..., tuple[np.ndarray, ...]]


@dataclass(frozen=True, eq=False)
class DistanceSensors:
    """Where a robot's distance sensors sit and look (body frame: x forward, y left).

    The layout is a fact of the robot that the ``rps`` API states; the mission reads it from
    the Robotarium (:func:`rps_pivot.mission.api.distance_sensors`) and hands it in here.

    Attributes
    ----------
    mounts : (K, 3) each sensor's (x, y, heading) in the body frame.
    center_offset : forward shift of the pose before the rays start, metres.
    """

    mounts: np.ndarray
    center_offset: float

    @classmethod
    def from_orientation(cls, orientation: np.ndarray, center_offset: float) -> DistanceSensors:
        """From v2's ``DISTANCE_SENSORS_ORIENTATION`` layout: rows x, y, heading; a column each."""
        o = np.asarray(orientation, dtype=float)
        if o.ndim != 2 or o.shape[0] != 3:
            raise ValueError(f"sensor orientation must be (3, K) rows x, y, heading; got {o.shape}")
        return cls(np.ascontiguousarray(o.T), float(center_offset))

    def hit_points(self, distances: np.ndarray) -> np.ndarray:
        """Body-frame points (H, 2) where the rays with readings ``distances`` (K,) hit."""
        hit = distances >= 0
        mounts = self.mounts[hit]
        rng = distances[hit]
        x = mounts[:, 0] + self.center_offset + rng * np.cos(mounts[:, 2])
        y = mounts[:, 1] + rng * np.sin(mounts[:, 2])
        return np.stack([x, y], axis=1)


@dataclass(frozen=True, eq=False)
class Observation:
    """One planet robot's local perception at one step (body frame: x forward, y left).

    Attributes
    ----------
    pivot : (2,) estimated position of the pivot relative to the robot (NaN without a fix).
    compass : robot heading minus the packing's compass heading, radians.
    vision_xy : (K, 2) positions of the vision samples (a disc of radius r_vision).
    vision_spill : (K,) whether spill is seen at each sample.
    spill_here : spill under the robot's centre.
    neighbours : (M, 2) positions of the robots within r_vision (the pivot included).
    neighbour_signals : (M,) their light signals: 0 pivot, -1 stopped, else the state 1-4.
    distances : (7,) distance-sensor readings (-1: no hit) or ``None`` without sensors.
    vision_ok : ``False`` when the vision sensor has failed.
    pivot_fix : ``False`` when the pivot is beyond radio range (``pivot`` is then NaN).
    pivot_heading : the pivot's heading relative to the robot's (its compass reading, sent
        with its radio beacon, minus the robot's own), radians; NaN without a fix, ``None``
        when not sensed.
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
    pivot_fix: bool = True
    pivot_heading: float | None = None


@dataclass(frozen=True, eq=False)
class ObservationBatch:
    """Several planets' observations stacked row by row (row ``r`` is robot ``robots[r]``).

    Each row holds only what that robot perceives; stacking lets the controller do the same
    per-robot arithmetic for the whole team in one pass. Neighbours of all rows are
    concatenated, ``neighbour_owner`` giving the row each one belongs to.
    """

    robots: np.ndarray  # (n,) robot indices (bookkeeping of the world side; not sensed)
    pivot: np.ndarray  # (n, 2)
    compass: np.ndarray  # (n,)
    vision_x: np.ndarray  # (n, K) body-frame x of the vision samples
    vision_y: np.ndarray  # (n, K)
    vision_spill: np.ndarray  # (n, K)
    spill_here: np.ndarray  # (n,)
    neighbours: np.ndarray  # (M, 2)
    neighbour_signals: np.ndarray  # (M,)
    neighbour_owner: np.ndarray  # (M,)
    distances: np.ndarray | None  # (n, 7)
    vision_ok: np.ndarray  # (n,)
    pivot_fix: np.ndarray | None = None  # (n,) pivot within radio range (None: all)
    pivot_heading: np.ndarray | None = None  # (n,)
    sensors: DistanceSensors | None = None  # the layout behind ``distances``

    def __len__(self) -> int:
        return int(self.robots.shape[0])

    def hit_points(self, r: int) -> np.ndarray:
        """Body-frame points (H, 2) where row ``r``'s distance-sensor rays hit something."""
        if self.distances is None:
            return np.zeros((0, 2))
        if self.sensors is None:
            raise ValueError(
                "distance readings without the sensors' layout: build the observations with "
                "ObservationBuilder(sensors=DistanceSensors...) (the mission reads it from rps)"
            )
        return self.sensors.hit_points(self.distances[r])

    def row(self, r: int) -> Observation:
        """The :class:`Observation` of row ``r``."""
        ok = bool(self.vision_ok[r])
        mine = self.neighbour_owner == r
        return Observation(
            pivot=self.pivot[r],
            compass=float(self.compass[r]),
            vision_xy=np.stack([self.vision_x[r], self.vision_y[r]], axis=1)[: None if ok else 0],
            vision_spill=self.vision_spill[r] if ok else self.vision_spill[r, :0],
            spill_here=bool(self.spill_here[r]) and ok,
            neighbours=self.neighbours[mine],
            neighbour_signals=self.neighbour_signals[mine],
            distances=None if self.distances is None else self.distances[r],
            vision_ok=ok,
            pivot_fix=True if self.pivot_fix is None else bool(self.pivot_fix[r]),
            pivot_heading=None if self.pivot_heading is None else float(self.pivot_heading[r]),
        )

    @classmethod
    def stack(
        cls, observations: list[Observation], sensors: DistanceSensors | None = None
    ) -> ObservationBatch:
        """Stack single observations (a robot whose vision failed gets empty vision rows).

        ``sensors`` is the layout behind their distance readings (the robots' own knowledge).
        """
        k = max((o.vision_xy.shape[0] for o in observations), default=0)

        def padded(a: np.ndarray, shape: tuple[int, ...], dtype) -> np.ndarray:
            return a if a.shape[0] == k else np.zeros(shape, dtype=dtype)

        counts = [o.neighbours.shape[0] for o in observations]
        return cls(
            robots=np.arange(len(observations)),
            pivot=np.array([o.pivot for o in observations], dtype=float).reshape(-1, 2),
            compass=np.array([o.compass for o in observations], dtype=float),
            vision_x=np.array(
                [padded(o.vision_xy, (k, 2), float)[:, 0] for o in observations]
            ).reshape(len(observations), k),
            vision_y=np.array(
                [padded(o.vision_xy, (k, 2), float)[:, 1] for o in observations]
            ).reshape(len(observations), k),
            vision_spill=np.array(
                [padded(o.vision_spill, (k,), bool) for o in observations], dtype=bool
            ).reshape(len(observations), k),
            spill_here=np.array([o.spill_here for o in observations], dtype=bool),
            neighbours=np.concatenate([o.neighbours.reshape(-1, 2) for o in observations])
            if observations
            else np.zeros((0, 2)),
            neighbour_signals=np.concatenate(
                [np.asarray(o.neighbour_signals, dtype=np.int64) for o in observations]
            )
            if observations
            else np.zeros(0, np.int64),
            neighbour_owner=np.repeat(np.arange(len(observations)), counts),
            distances=None
            if any(o.distances is None for o in observations)
            else np.array([o.distances for o in observations], dtype=float),
            vision_ok=np.array([o.vision_ok for o in observations], dtype=bool),
            pivot_fix=np.array([o.pivot_fix for o in observations], dtype=bool),
            pivot_heading=None
            if any(o.pivot_heading is None for o in observations)
            else np.array([o.pivot_heading for o in observations], dtype=float),
            sensors=sensors,
        )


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


class ObservationBuilder:
    """World-side builder of every planet's :class:`Observation` from global state.

    Parameters
    ----------
    r_vision : vision radius, metres.
    sample_spacing : spacing of vision samples, metres.
    range_noise, bearing_noise : std of the radio estimate of the pivot (metres, radians).
    rng : generator for the sensing noise.
    r_comm : radio range: a planet farther than this from the pivot gets no pivot fix
        (``None``: unlimited).
    neighbour_range_noise, neighbour_bearing_noise : std of the range and bearing of each robot
        in sight (metres, radians).
    neighbour_dropout : probability that a robot in sight is missed in a step.
    sensors : the distance sensors' layout (read from the rps API by the mission), stamped on
        the observations that carry distance readings.
    """

    def __init__(
        self,
        r_vision: float,
        sample_spacing: float,
        range_noise: float = 0.0,
        bearing_noise: float = 0.0,
        rng: np.random.Generator | None = None,
        r_comm: float | None = None,
        neighbour_range_noise: float = 0.0,
        neighbour_bearing_noise: float = 0.0,
        neighbour_dropout: float = 0.0,
        sensors: DistanceSensors | None = None,
    ) -> None:
        self.r_vision = float(r_vision)
        self.sample_spacing = float(sample_spacing)
        self.range_noise = float(range_noise)
        self.bearing_noise = float(bearing_noise)
        self.r_comm = None if r_comm is None else float(r_comm)
        self.neighbour_range_noise = float(neighbour_range_noise)
        self.neighbour_bearing_noise = float(neighbour_bearing_noise)
        self.neighbour_dropout = float(neighbour_dropout)
        self.sensors = sensors
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._template: np.ndarray | None = None
        self._template_key: tuple[float, float] | None = None
        self.reach_cells = 0
        self._scaled: tuple[np.ndarray, np.ndarray] = (np.zeros((1, 0)), np.zeros((1, 0)))
        self._flat: np.ndarray | None = None
        self._flat_key: tuple[int, int] | None = None
        #: a compiled body of :meth:`_local_numpy` (the vision samples, the robots in sight, the
        #: pivot's estimate; e.g. ``rps_pivot.accel.kernel("observation")``) with its results
        #: (called with the builder first); None: numpy
        self.kernel: ObservationKernel | None = None

    def flat_offsets(self, offsets: np.ndarray, nx: int) -> np.ndarray:
        if self._flat_key != (id(offsets), nx):
            self._flat = offsets[:, 0] * nx + offsets[:, 1]
            self._flat_key = (id(offsets), nx)
        return self._flat

    def vision_offsets(self, resolution: float) -> np.ndarray:
        key = (resolution, self.sample_spacing)
        if self._template_key != key:
            self._template = vision_template(self.r_vision, resolution, self.sample_spacing)
            self._template_key = key
            self.reach_cells = int(np.abs(self._template).max())
            scaled = self._template * resolution
            self._scaled = (
                scaled[None, :, 1].astype(np.float32),
                scaled[None, :, 0].astype(np.float32),
            )
        assert self._template is not None
        return self._template

    def scaled_offsets(self, resolution: float) -> tuple[np.ndarray, np.ndarray]:
        """(1, K) float32 x and y offsets of the vision samples, metres (cached)."""
        self.vision_offsets(resolution)
        return self._scaled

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
    ) -> ObservationBatch:
        """The observations of every planet (all robots but the pivot), stacked.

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
        planets = np.flatnonzero(np.arange(n) != pivot_index)
        th_p = th[planets]
        ci, si = np.cos(th_p), np.sin(th_p)
        ok = (
            np.ones(planets.size, bool)
            if vision_ok is None
            else np.asarray(vision_ok, bool)[planets]
        )

        # Pivot estimate from radio signal strength: range and bearing with Gaussian noise, only
        # within the radio range (beyond it: no fix, NaN).
        px, py = x[pivot_index], y[pivot_index]
        rel_x, rel_y = px - x, py - y
        rng_true = np.hypot(rel_x, rel_y)
        fix = np.ones(n, bool) if self.r_comm is None else rng_true <= self.r_comm
        bearing = np.arctan2(rel_y, rel_x) - th
        if self.range_noise > 0:
            rng_true = np.abs(rng_true + self.rng.normal(0.0, self.range_noise, n))
        if self.bearing_noise > 0:
            bearing = bearing + self.rng.normal(0.0, self.bearing_noise, n)
        # the pivot's compass reading (sent with its radio beacon) minus the planet's own
        turn = np.angle(np.exp(1j * (th[pivot_index] - th_p)))

        local = (x, y, planets, ci, si, spill, bounds, resolution, ok)
        radio = (rng_true, np.cos(bearing), np.sin(bearing), fix, turn)
        if self.kernel is None:
            parts = self._local_numpy(*local, *radio)
        else:
            parts = self.kernel(self, *local, *radio)
        seen, body_x, body_y, here, owner, other, nb, pivot, pivot_fix, pivot_heading = parts

        # Neighbours in sight: dropouts, then noisy range and bearing.
        if self.neighbour_dropout > 0 and owner.size:
            seen_now = self.rng.random(owner.size) >= self.neighbour_dropout
            owner, other, nb = owner[seen_now], other[seen_now], nb[seen_now]
        if (self.neighbour_range_noise > 0 or self.neighbour_bearing_noise > 0) and owner.size:
            dist = np.hypot(nb[:, 0], nb[:, 1])
            ang = np.arctan2(nb[:, 1], nb[:, 0])
            if self.neighbour_range_noise > 0:
                dist = np.abs(dist + self.rng.normal(0.0, self.neighbour_range_noise, dist.size))
            if self.neighbour_bearing_noise > 0:
                ang = ang + self.rng.normal(0.0, self.neighbour_bearing_noise, ang.size)
            nb = np.stack([dist * np.cos(ang), dist * np.sin(ang)], axis=1)
        return ObservationBatch(
            robots=planets,
            pivot=pivot,
            compass=th_p - packing_heading,
            vision_x=body_x,
            vision_y=body_y,
            vision_spill=seen,
            spill_here=here,
            neighbours=nb,
            neighbour_signals=np.asarray(signals)[other],
            neighbour_owner=owner,
            distances=None if distances is None else np.asarray(distances, float).T[planets],
            vision_ok=ok,
            pivot_fix=pivot_fix,
            pivot_heading=pivot_heading,
            sensors=self.sensors,
        )

    def _local_numpy(
        self,
        x: np.ndarray,
        y: np.ndarray,
        planets: np.ndarray,
        ci: np.ndarray,
        si: np.ndarray,
        spill: np.ndarray,
        bounds: tuple[float, float, float, float],
        resolution: float,
        ok: np.ndarray,
        rng: np.ndarray,
        cos_b: np.ndarray,
        sin_b: np.ndarray,
        fix: np.ndarray,
        turn: np.ndarray,
    ) -> tuple[np.ndarray, ...]:
        """The per-planet arithmetic of :meth:`build`, in numpy (see :data:`ObservationKernel`).

        Every planet's vision samples (spill seen, masked by its vision health ``ok``; their
        body-frame x and y, float32), the spill under it (masked by ``ok``), the robots within
        r_vision (owner row, robot, body-frame position) and the pivot's estimate from the
        noisy range ``rng`` and the cosine and sine of the bearing (N,) (NaN without a
        ``fix``), the fix, and the pivot's heading ``turn`` (NaN without a fix). A
        :attr:`kernel` replaces it, compiled and held to it at stated tolerances.
        """
        n = x.shape[0]
        x_min, _, y_min, _ = bounds
        ny, nx = spill.shape
        offsets = self.vision_offsets(resolution)
        reach = self.reach_cells
        xp, yp = x[planets], y[planets]

        # Vision samples of all planets at once: cell indices, then body-frame coordinates.
        col0 = np.floor((xp - x_min) / resolution).astype(np.int64)
        row0 = np.floor((yp - y_min) / resolution).astype(np.int64)
        flat_spill = spill.reshape(-1)
        if planets.size == 0:
            seen = np.zeros((0, offsets.shape[0]), bool)
        elif (
            row0.min() >= reach
            and col0.min() >= reach
            and (row0.max() < ny - reach and col0.max() < nx - reach)
        ):
            flat = (row0 * nx + col0)[:, None] + self.flat_offsets(offsets, nx)[None, :]
            seen = flat_spill[flat]
        else:
            rows = row0[:, None] + offsets[None, :, 0]
            cols = col0[:, None] + offsets[None, :, 1]
            inside = (rows >= 0) & (rows < ny) & (cols >= 0) & (cols < nx)
            flat = np.clip(rows, 0, ny - 1) * nx + np.clip(cols, 0, nx - 1)
            seen = flat_spill[flat] & inside
        # body = R(-theta) (centre of the robot's cell - robot + offset of the sample)
        cx = x_min + (col0 + 0.5) * resolution - xp
        cy = y_min + (row0 + 0.5) * resolution - yp
        # float32: the samples are 2 cm apart, and half the bytes make the team's pass faster
        c32, s32 = ci.astype(np.float32)[:, None], si.astype(np.float32)[:, None]
        ox32, oy32 = self.scaled_offsets(resolution)
        body_x = (ci * cx + si * cy).astype(np.float32)[:, None] + c32 * ox32 + s32 * oy32
        body_y = (ci * cy - si * cx).astype(np.float32)[:, None] + c32 * oy32 - s32 * ox32

        inside_here = (row0 >= 0) & (row0 < ny) & (col0 >= 0) & (col0 < nx)
        cell = np.minimum(np.maximum(row0, 0), ny - 1) * nx + np.minimum(
            np.maximum(col0, 0), nx - 1
        )
        here = flat_spill[cell] & inside_here

        # Neighbours within r_vision, in each robot's frame.
        ddx = x[None, :] - x[:, None]
        ddy = y[None, :] - y[:, None]
        in_sight = (ddx**2 + ddy**2 <= self.r_vision**2) & ~np.eye(n, dtype=bool)
        in_sight = in_sight[planets]
        owner, other = np.nonzero(in_sight)
        rx, ry = ddx[planets][owner, other], ddy[planets][owner, other]
        nb = np.empty((owner.size, 2))
        co, so = ci[owner], si[owner]
        np.add(co * rx, so * ry, out=nb[:, 0])
        np.add(-so * rx, co * ry, out=nb[:, 1])

        pivot_body = np.empty((n, 2))
        np.multiply(rng, cos_b, out=pivot_body[:, 0])
        np.multiply(rng, sin_b, out=pivot_body[:, 1])
        pivot_body[~fix] = np.nan
        pivot_fix = fix[planets]
        # the compass reading comes with the radio beacon: none beyond r_comm
        heading = np.where(pivot_fix, turn, np.nan)
        vision = (seen & ok[:, None], body_x, body_y, here & ok)
        return *vision, owner, other, nb, pivot_body[planets], pivot_fix, heading
