"""Pose generators, goal checks and helpers of ``rps.utilities.misc`` (API v2 + v1 aliases)."""

from __future__ import annotations

import datetime as _dt
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from robotarium_shim._sim.deprecation import warn_once

# Facts of the testbed (see the API notes): used by the charger-pose generator.
_CHARGER_COLUMNS = 11

RngLike = int | np.random.Generator | None


def as_matrix(
    name: str, value: Any, rows: int | tuple[int, ...], cols: int | None = None
) -> np.ndarray:
    """Return ``value`` as a finite 2-D float array with the given row count (and columns).

    Raises
    ------
    ValueError
        Naming ``name`` when the shape is wrong or an entry is NaN or infinite.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    shape = arr.shape
    allowed = (rows,) if isinstance(rows, int) else rows
    if len(shape) != 2 or shape[0] not in allowed:
        want = " or ".join(str(r) for r in allowed)
        raise ValueError(f"{name} must be a {want}xN array, got shape {shape}")
    if cols is not None and shape[1] != cols:
        raise ValueError(f"{name} must have {cols} columns, got shape {shape}")
    if np.count_nonzero(np.isfinite(arr)) != arr.size:  # as .all(), at half the cost
        raise ValueError(f"{name} must be finite, got NaN or inf in {name}")
    return arr


def resolve_rng(rng: RngLike = None) -> np.random.Generator:
    """Return a ``numpy.random.Generator``: ``rng`` itself, one seeded with it, or the shim's seed.

    With ``rng=None`` the seed comes from ``robotarium_shim._sim.settings.current_settings().seed``
    (read at call time, so the same shim seed gives the same poses).
    """
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None:
        seed = None
        try:
            from robotarium_shim._sim.settings import current_settings
        except ImportError:
            pass
        else:
            seed = getattr(current_settings(), "seed", None)
        return np.random.default_rng(seed)
    if isinstance(rng, bool) or not isinstance(rng, (int, np.integer)):
        raise TypeError(f"rng must be an int seed, a numpy Generator or None, got {rng!r}")
    return np.random.default_rng(int(rng))


def _check_count(name: str, n: Any, minimum: int = 0) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {n!r}")
    if n < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {n}")
    return int(n)


def check_positive(name: str, value: Any) -> float:
    """``value`` as a float, or ``ValueError`` naming it unless it is finite and > 0."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a positive number, got {value!r}") from exc
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def wrap_angle(theta: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi]."""
    wrapped = np.mod(np.asarray(theta, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def generate_initial_poses(
    N: int, width: float = 3.0, height: float = 1.0, rng: RngLike = None
) -> np.ndarray:
    """Charger poses: N of 22 slots (x in ``linspace(-width/2, width/2, 11)``, rows at
    ``y = +-height/2``; the testbed calls it with the arena less one robot diameter).

    Robots in the upper row face down (-pi/2), in the lower row up (pi/2). Slots are drawn
    without replacement from ``rng`` (see :func:`resolve_rng`).

    Returns
    -------
    numpy.ndarray
        3xN poses.
    """
    N = _check_count("N", N)
    width = check_positive("width", width)
    height = check_positive("height", height)
    slots = 2 * _CHARGER_COLUMNS
    if N > slots:
        raise ValueError(f"N must be at most {slots} (charger slots), got {N}")
    xs = np.linspace(-width / 2.0, width / 2.0, _CHARGER_COLUMNS)
    y_row = height / 2.0
    all_x = np.concatenate([xs, xs])
    all_y = np.concatenate([np.full(_CHARGER_COLUMNS, y_row), np.full(_CHARGER_COLUMNS, -y_row)])
    all_t = np.concatenate(
        [np.full(_CHARGER_COLUMNS, -np.pi / 2.0), np.full(_CHARGER_COLUMNS, np.pi / 2.0)]
    )
    pick = resolve_rng(rng).choice(slots, size=N, replace=False)
    return np.vstack([all_x[pick], all_y[pick], all_t[pick]])


def _grid_positions(
    N: int, spacing: float, width: float, height: float, gen: np.random.Generator
) -> np.ndarray:
    nx = int(np.floor(width / spacing + 1e-9)) + 1
    ny = int(np.floor(height / spacing + 1e-9)) + 1
    if N > nx * ny:
        raise ValueError(
            f"N={N} robots do not fit with spacing={spacing} in a {width} x {height} box "
            f"(at most {nx * ny})"
        )
    xs = (np.arange(nx) - (nx - 1) / 2.0) * spacing
    ys = (np.arange(ny) - (ny - 1) / 2.0) * spacing
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pick = gen.choice(nx * ny, size=N, replace=False)
    return np.vstack([gx.ravel()[pick], gy.ravel()[pick]])


def generate_random_positions(
    N: int, spacing: float = 0.5, width: float = 3.0, height: float = 1.8, rng: RngLike = None
) -> np.ndarray:
    """N positions (2xN) centred on the origin, pairwise at least ``spacing`` apart.

    Positions are drawn without replacement from a grid of pitch ``spacing`` covering the
    ``width`` x ``height`` box.
    """
    N = _check_count("N", N)
    spacing = check_positive("spacing", spacing)
    width = check_positive("width", width)
    height = check_positive("height", height)
    return _grid_positions(N, spacing, width, height, resolve_rng(rng))


def generate_random_poses(
    N: int, spacing: float = 0.5, width: float = 3.0, height: float = 1.8, rng: RngLike = None
) -> np.ndarray:
    """N poses (3xN): positions as :func:`generate_random_positions`, headings uniform."""
    N = _check_count("N", N)
    spacing = check_positive("spacing", spacing)
    width = check_positive("width", width)
    height = check_positive("height", height)
    gen = resolve_rng(rng)
    xy = _grid_positions(N, spacing, width, height, gen)
    theta = gen.uniform(-np.pi, np.pi, size=N)
    return np.vstack([xy, theta])


def create_at_pose(
    position_error: float = 0.05, rotation_error: float = 0.2
) -> Callable[[np.ndarray, np.ndarray], tuple[bool, np.ndarray]]:
    """Return ``f(states, poses) -> (all_done, mask)`` checking 3xN states against 3xN poses."""
    position_error = check_positive("position_error", position_error)
    rotation_error = check_positive("rotation_error", rotation_error)

    def at_pose_check(states: np.ndarray, poses: np.ndarray) -> tuple[bool, np.ndarray]:
        s = as_matrix("states", states, 3)
        p = as_matrix("poses", poses, 3, s.shape[1])
        dist = np.linalg.norm(s[:2] - p[:2], axis=0)
        rot = np.abs(wrap_angle(s[2] - p[2]))
        mask = (dist <= position_error) & (rot <= rotation_error)
        return bool(np.all(mask)), mask

    return at_pose_check


def create_at_position(
    position_error: float = 0.05,
) -> Callable[[np.ndarray, np.ndarray], tuple[bool, np.ndarray]]:
    """Return ``f(states, points) -> (all_done, mask)`` for 2xN or 3xN states and 2xN points."""
    position_error = check_positive("position_error", position_error)

    def at_position_check(states: np.ndarray, points: np.ndarray) -> tuple[bool, np.ndarray]:
        s = as_matrix("states", states, (2, 3))
        p = as_matrix("points", points, (2, 3), s.shape[1])
        mask = np.linalg.norm(s[:2] - p[:2], axis=0) <= position_error
        return bool(np.all(mask)), mask

    return at_position_check


def rotation_matrix(theta: Any) -> np.ndarray:
    """Rotations about z for each angle: a 3x3xN array (N = number of angles)."""
    t = np.atleast_1d(np.asarray(theta, dtype=float)).ravel()
    if not np.all(np.isfinite(t)):
        raise ValueError(f"theta must be finite, got {theta!r}")
    c, s = np.cos(t), np.sin(t)
    out = np.zeros((3, 3, t.size))
    out[0, 0], out[0, 1] = c, -s
    out[1, 0], out[1, 1] = s, c
    out[2, 2] = 1.0
    return out


def unique_filename(file_name: str) -> str:
    """Return ``<file_name>_<YYYYmmdd_HHMMSS_ffffff>.npy``, made unique against existing files."""
    if not isinstance(file_name, str) or not file_name:
        raise ValueError(f"file_name must be a non-empty string, got {file_name!r}")
    stamp = _dt.datetime.now().strftime("%Y%m%d_%H%M%S_%f")
    candidate = f"{file_name}_{stamp}.npy"
    k = 1
    while os.path.exists(candidate):
        candidate = f"{file_name}_{stamp}_{k}.npy"
        k += 1
    return candidate


def determine_font_size(robotarium_instance: Any, font_height_meters: float) -> float:
    """Font size in points whose height is ``font_height_meters`` on the arena figure.

    Uses the instance's axes (``_axes_handle``, or v1 ``axes``) and figure (``_fig`` or
    ``figure``) to convert metres to pixels to points.
    """
    height = check_positive("font_height_meters", font_height_meters)
    ax = getattr(robotarium_instance, "_axes_handle", None) or getattr(
        robotarium_instance, "axes", None
    )
    fig = getattr(robotarium_instance, "_fig", None) or getattr(robotarium_instance, "figure", None)
    if ax is None or fig is None:
        raise ValueError(
            "robotarium_instance has no figure/axes (create it with show_figure=True), "
            f"got {type(robotarium_instance).__name__}"
        )
    bbox = ax.get_window_extent()
    y0, y1 = ax.get_ylim()
    pixels_per_meter = bbox.height / abs(y1 - y0)
    return float(height * pixels_per_meter * 72.0 / fig.dpi)


# ---------------------------------------------------------------- v1 aliases


def generate_initial_conditions(
    N: int, spacing: float = 0.3, width: float = 3, height: float = 1.8, rng: RngLike = None
) -> np.ndarray:
    """v1 name: random well-spaced 3xN poses (use :func:`generate_random_poses`)."""
    warn_once("generate_initial_conditions", "generate_random_poses")
    return generate_random_poses(N, spacing=spacing, width=width, height=height, rng=rng)


def at_pose(
    states: np.ndarray, poses: np.ndarray, position_error: float = 0.05, rotation_error: float = 0.2
) -> np.ndarray:
    """v1 name: indices of robots at their pose (use :func:`create_at_pose`)."""
    warn_once("at_pose", "create_at_pose")
    _, mask = create_at_pose(position_error, rotation_error)(states, poses)
    return np.nonzero(mask)[0]


def at_position(states: np.ndarray, points: np.ndarray, position_error: float = 0.02) -> np.ndarray:
    """v1 name: indices of robots at their point (use :func:`create_at_position`)."""
    warn_once("at_position", "create_at_position")
    _, mask = create_at_position(position_error)(states, points)
    return np.nonzero(mask)[0]
