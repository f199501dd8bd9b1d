"""Position and pose controllers of ``rps.utilities.controllers`` (API v2 + v1 aliases)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from robotarium_shim._sim.deprecation import warn_once

from .misc import as_matrix, wrap_angle
from .misc import check_positive as _pos
from .transformations import create_si_to_uni_dynamics, create_si_to_uni_mapping

Controller = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    norms = np.linalg.norm(v, axis=0)
    return v * np.minimum(1.0, limit / np.maximum(norms, 1e-300))


def create_si_position_controller(
    x_velocity_gain: float = 0.8,
    y_velocity_gain: float = 0.8,
    velocity_magnitude_limit: float = 0.15,
) -> Controller:
    """Return ``f(states, points) -> dxi`` (2xN): proportional, speed clipped to the limit."""
    gains = np.array(
        [[_pos("x_velocity_gain", x_velocity_gain)], [_pos("y_velocity_gain", y_velocity_gain)]]
    )
    limit = _pos("velocity_magnitude_limit", velocity_magnitude_limit)

    def si_position_controller(states: np.ndarray, points: np.ndarray) -> np.ndarray:
        s = as_matrix("states", states, (2, 3))
        p = as_matrix("points", points, (2, 3), s.shape[1])
        return _clip_norm(gains * (p[:2] - s[:2]), limit)

    return si_position_controller


def create_uni_position_controller(
    x_velocity_gain: float = 0.8,
    y_velocity_gain: float = 0.8,
    velocity_magnitude_limit: float = 0.15,
    projection_distance: float = 0.03,
) -> Controller:
    """Return ``f(states, points) -> dxu`` (3xN states, 2xN points): drives the point
    ``projection_distance`` ahead of each robot to its goal with the SI position controller."""
    si = create_si_position_controller(x_velocity_gain, y_velocity_gain, velocity_magnitude_limit)
    si_to_uni, uni_to_si_states = create_si_to_uni_mapping(projection_distance)

    def uni_position_controller(states: np.ndarray, points: np.ndarray) -> np.ndarray:
        s = as_matrix("states", states, 3)
        return si_to_uni(si(uni_to_si_states(s), points), s)

    return uni_position_controller


def _limit_wheels(
    dxu: np.ndarray, wheel_velocity_limit: float, wheel_radius: float, base_length: float
) -> np.ndarray:
    """Scale each robot's (v, omega) so that neither wheel exceeds the limit (keeps curvature)."""
    right = (dxu[0] + dxu[1] * base_length / 2.0) / wheel_radius
    left = (dxu[0] - dxu[1] * base_length / 2.0) / wheel_radius
    peak = np.maximum(np.abs(right), np.abs(left))
    return dxu * np.minimum(1.0, wheel_velocity_limit / np.maximum(peak, 1e-300))


def _clf_pose(
    states: np.ndarray, poses: np.ndarray, k_approach: float, k_angle: float, k_rotation: float
) -> np.ndarray:
    """Aicardi-style CLF pose law: rho distance, alpha heading error to the goal direction,
    beta goal-direction error to the desired heading; V = rho^2/2 + (alpha^2 + h beta^2)/2."""
    s = as_matrix("states", states, 3)
    p = as_matrix("poses", poses, 3, s.shape[1])
    err = p[:2] - s[:2]
    rho = np.linalg.norm(err, axis=0)
    bearing = np.arctan2(err[1], err[0])
    alpha = wrap_angle(bearing - s[2])
    beta = wrap_angle(bearing - p[2])
    ca = np.cos(alpha)
    v = k_approach * rho * ca
    # sin(a)/a, finite at a = 0
    sinc = np.sinc(alpha / np.pi)
    omega = k_angle * alpha + k_approach * ca * sinc * (alpha + k_rotation * beta)
    # At the goal position only the heading is left: turn toward it.
    at_goal = rho < 1e-9
    omega = np.where(at_goal, k_angle * wrap_angle(p[2] - s[2]), omega)
    return np.vstack([v, omega])


def create_pose_controller_clf(
    approach_angle_gain: float = 1,
    desired_angle_gain: float = 2.7,
    rotation_error_gain: float = 1,
    wheel_velocity_limit: float = 10.0,
    wheel_radius: float = 0.016,
    base_length: float = 0.105,
) -> Controller:
    """Return ``f(states, poses) -> dxu`` (3xN each): CLF pose controller, wheel-limited."""
    k1 = _pos("approach_angle_gain", approach_angle_gain)
    k2 = _pos("desired_angle_gain", desired_angle_gain)
    k3 = _pos("rotation_error_gain", rotation_error_gain)
    wl = _pos("wheel_velocity_limit", wheel_velocity_limit)
    wr = _pos("wheel_radius", wheel_radius)
    bl = _pos("base_length", base_length)

    def pose_controller_clf(states: np.ndarray, poses: np.ndarray) -> np.ndarray:
        return _limit_wheels(_clf_pose(states, poses, k1, k2, k3), wl, wr, bl)

    return pose_controller_clf


def _parking(ctrl: Controller, position_error: float, rotation_error: float) -> Controller:
    """Wrap a pose controller so robots within both errors of their pose get zero commands."""
    pe = _pos("position_error", position_error)
    re = _pos("rotation_error", rotation_error)

    def parking(states: np.ndarray, poses: np.ndarray) -> np.ndarray:
        dxu = ctrl(states, poses)
        s, p = np.asarray(states, float), np.asarray(poses, float)
        done = (np.linalg.norm(p[:2] - s[:2], axis=0) < pe) & (np.abs(wrap_angle(p[2] - s[2])) < re)
        dxu[:, done] = 0.0
        return dxu

    return parking


def create_pose_parking_controller_clf(
    approach_angle_gain: float = 1,
    desired_angle_gain: float = 2.7,
    rotation_error_gain: float = 1,
    wheel_velocity_limit: float = 10.0,
    wheel_radius: float = 0.016,
    base_length: float = 0.105,
    position_error: float = 0.05,
    rotation_error: float = 0.2,
) -> Controller:
    """:func:`create_pose_controller_clf`, zeroing robots within ``position_error`` and
    ``rotation_error`` of their pose."""
    ctrl = create_pose_controller_clf(
        approach_angle_gain,
        desired_angle_gain,
        rotation_error_gain,
        wheel_velocity_limit,
        wheel_radius,
        base_length,
    )
    return _parking(ctrl, position_error, rotation_error)


def create_pose_controller_hybrid(
    linear_velocity_gain: float = 0.8,
    angular_velocity_limit: float = np.pi,
    velocity_magnitude_limit: float = 0.15,
    position_error: float = 0.03,
    position_epsilon: float = 0.01,
    rotation_error: float = 0.05,
) -> Controller:
    """Return ``f(states, poses) -> dxu``: approach the position, then rotate in place (v2 law).

    Each robot keeps an approach flag between calls (initially set). While the flag is set and
    the robot is farther than ``position_error - position_epsilon`` from its goal, it approaches:
    the goal offset, clipped to ``velocity_magnitude_limit``, mapped with
    :func:`create_si_to_uni_dynamics` (``linear_velocity_gain``, ``angular_velocity_limit``).
    Otherwise, while its heading error exceeds ``rotation_error``, it turns in place with
    ``omega = 2 * heading_error`` and its flag becomes ``distance > position_error``; else it
    stops.
    """
    k = _pos("linear_velocity_gain", linear_velocity_gain)
    w_lim = _pos("angular_velocity_limit", angular_velocity_limit)
    v_lim = _pos("velocity_magnitude_limit", velocity_magnitude_limit)
    pe = _pos("position_error", position_error)
    eps = _pos("position_epsilon", position_epsilon)
    re = _pos("rotation_error", rotation_error)
    si_to_uni = create_si_to_uni_dynamics(linear_velocity_gain=k, angular_velocity_limit=w_lim)
    state: dict[str, np.ndarray] = {}

    def pose_controller_hybrid(states: np.ndarray, poses: np.ndarray) -> np.ndarray:
        s = as_matrix("states", states, 3)
        p = as_matrix("poses", poses, 3, s.shape[1])
        n = s.shape[1]
        approach = state.get("approach")
        if approach is None or approach.size != n:
            approach = np.ones(n, dtype=bool)
        offset = p[:2] - s[:2]
        dist = np.hypot(offset[0], offset[1])
        heading_err = wrap_angle(p[2] - s[2])
        approaching = approach & (dist > pe - eps)
        rotating = ~approaching & (np.abs(heading_err) > re)
        dxu = si_to_uni(_clip_norm(offset, v_lim), s)
        dxu[:, ~approaching] = 0.0
        dxu[1, rotating] = 2.0 * heading_err[rotating]
        approach = approach.copy()
        approach[rotating] = dist[rotating] > pe
        state["approach"] = approach
        return dxu

    return pose_controller_hybrid


def create_pose_parking_controller_hybrid(
    linear_velocity_gain: float = 0.8,
    angular_velocity_limit: float = np.pi,
    velocity_magnitude_limit: float = 0.15,
    position_error: float = 0.05,
    position_epsilon: float = 0.01,
    rotation_error: float = 0.2,
) -> Controller:
    """:func:`create_pose_controller_hybrid`, zeroing robots within ``position_error`` and
    ``rotation_error`` of their pose."""
    ctrl = create_pose_controller_hybrid(
        linear_velocity_gain,
        angular_velocity_limit,
        velocity_magnitude_limit,
        position_error,
        position_epsilon,
        rotation_error,
    )
    return _parking(ctrl, position_error, rotation_error)


# ---------------------------------------------------------------- v1 aliases


def create_clf_unicycle_position_controller(
    linear_velocity_gain: float = 0.8, angular_velocity_gain: float = 3
) -> Controller:
    """v1 name: ``f(states, points)`` with v = k_v d cos(a), omega = k_w d sin(a), where d is the
    distance and a the heading error to the point (use :func:`create_uni_position_controller`)."""
    warn_once("create_clf_unicycle_position_controller", "create_uni_position_controller")
    kv = _pos("linear_velocity_gain", linear_velocity_gain)
    kw = _pos("angular_velocity_gain", angular_velocity_gain)

    def position_uni_clf_controller(states: np.ndarray, points: np.ndarray) -> np.ndarray:
        s = as_matrix("states", states, 3)
        p = as_matrix("points", points, (2, 3), s.shape[1])
        err = p[:2] - s[:2]
        dist = np.linalg.norm(err, axis=0)
        a = np.arctan2(err[1], err[0]) - s[2]
        return np.vstack([kv * dist * np.cos(a), kw * dist * np.sin(a)])

    return position_uni_clf_controller


def create_clf_unicycle_pose_controller(
    approach_angle_gain: float = 1, desired_angle_gain: float = 2.7, rotation_error_gain: float = 1
) -> Controller:
    """v1 name of the CLF pose controller, without wheel limits (use
    :func:`create_pose_controller_clf`)."""
    warn_once("create_clf_unicycle_pose_controller", "create_pose_controller_clf")
    k1 = _pos("approach_angle_gain", approach_angle_gain)
    k2 = _pos("desired_angle_gain", desired_angle_gain)
    k3 = _pos("rotation_error_gain", rotation_error_gain)

    def pose_uni_clf_controller(states: np.ndarray, poses: np.ndarray) -> np.ndarray:
        return _clf_pose(states, poses, k1, k2, k3)

    return pose_uni_clf_controller


def create_hybrid_unicycle_pose_controller(
    linear_velocity_gain: float = 1,
    angular_velocity_gain: float = 2,
    velocity_magnitude_limit: float = 0.15,
    angular_velocity_limit: float = np.pi,
    position_error: float = 0.05,
    position_epsilon: float = 0.02,
    rotation_error: float = 0.05,
) -> Controller:
    """v1 name of the hybrid pose controller (use :func:`create_pose_controller_hybrid`).

    ``angular_velocity_gain`` is accepted for v1 compatibility; the in-place turn uses
    ``angular_velocity_limit`` as in v2.
    """
    warn_once("create_hybrid_unicycle_pose_controller", "create_pose_controller_hybrid")
    _pos("angular_velocity_gain", angular_velocity_gain)
    return create_pose_controller_hybrid(
        linear_velocity_gain,
        angular_velocity_limit,
        velocity_magnitude_limit,
        position_error,
        position_epsilon,
        rotation_error,
    )
