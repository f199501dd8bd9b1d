"""Single-integrator / unicycle maps of ``rps.utilities.transformations`` (API v2 + v1 aliases)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .misc import as_matrix
from .misc import check_positive as _gain


def _check_pair(dx: Any, states: Any, dx_name: str) -> tuple[np.ndarray, np.ndarray]:
    s = as_matrix("poses", states, 3)
    d = as_matrix(dx_name, dx, 2, s.shape[1])
    return d, s


def _to_body(d: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(forward, left): world vectors ``d`` (2, N) in the frames of headings ``theta`` (N,).

    forward = cos d_x + sin d_y, left = cos d_y - sin d_x (the same floats as -sin d_x + cos d_y).
    """
    c, s = np.cos(theta), np.sin(theta)
    return c * d[0] + s * d[1], c * d[1] - s * d[0]


def create_si_to_uni_dynamics(
    linear_velocity_gain: float = 1, angular_velocity_limit: float = np.pi
) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Return ``f(dxi, poses) -> dxu`` with v = k heading.u and
    omega = limit atan2(left.u, heading.u) / (pi/2).

    ``dxi`` is 2xN, ``poses`` 3xN, the result 2xN [v; omega].
    """
    return _si_to_uni(linear_velocity_gain, angular_velocity_limit, backwards=False)


def create_si_to_uni_dynamics_with_backwards_motion(
    linear_velocity_gain: float = 1, angular_velocity_limit: float = np.pi
) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Like :func:`create_si_to_uni_dynamics`, but drives backwards when ``dxi`` points more
    than 90 degrees off the heading (the turn is then measured from the reversed heading)."""
    return _si_to_uni(linear_velocity_gain, angular_velocity_limit, backwards=True)


def _si_to_uni(
    linear_velocity_gain: float, angular_velocity_limit: float, backwards: bool
) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    k = _gain("linear_velocity_gain", linear_velocity_gain)
    limit = _gain("angular_velocity_limit", angular_velocity_limit)

    def si_to_uni_dyn(dxi: np.ndarray, poses: np.ndarray) -> np.ndarray:
        d, s = _check_pair(dxi, poses, "dxi")
        forward, left = _to_body(d, s[2])
        if backwards:
            # Reversed heading: forward and left components both change sign.
            reverse = forward < 0
            turn = np.arctan2(np.where(reverse, -left, left), np.where(reverse, -forward, forward))
        else:
            turn = np.arctan2(left, forward)
        out = np.empty((2, d.shape[1]))
        np.multiply(k, forward, out=out[0])
        np.divide(limit * turn, np.pi / 2.0, out=out[1])
        return out

    return si_to_uni_dyn


def create_si_to_uni_mapping(
    projection_distance: float = 0.05,
) -> tuple[Callable[[np.ndarray, np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]]:
    """Return ``(si_to_uni_dyn(dxi, poses), uni_to_si_states(poses))`` for the point ``l`` ahead.

    [v; omega] = diag(1, 1/l) R(-theta) dxi, and the point is position + l (cos theta, sin theta).
    """
    ell = _gain("projection_distance", projection_distance)

    def si_to_uni_dyn(dxi: np.ndarray, poses: np.ndarray) -> np.ndarray:
        d, s = _check_pair(dxi, poses, "dxi")
        forward, left = _to_body(d, s[2])
        out = np.empty((2, d.shape[1]))
        out[0] = forward
        np.divide(left, ell, out=out[1])
        return out

    def uni_to_si_states(poses: np.ndarray) -> np.ndarray:
        s = as_matrix("poses", poses, 3)
        return s[:2] + ell * np.vstack([np.cos(s[2]), np.sin(s[2])])

    return si_to_uni_dyn, uni_to_si_states


def create_uni_to_si_mapping(
    projection_distance: float = 0.05,
) -> tuple[
    Callable[[np.ndarray, np.ndarray], np.ndarray],
    Callable[[np.ndarray, np.ndarray], np.ndarray],
]:
    """Return ``(uni_to_si_dyn(dxu, poses), si_to_uni_states(uni_states, si_states))``.

    ``uni_to_si_dyn`` gives the velocity of the point ``l`` ahead: R(theta) diag(1, l) [v; omega].
    ``si_to_uni_states`` places the unicycle so that its projection point is ``si_states``:
    [si - l (cos theta, sin theta); theta], theta taken from ``uni_states``.
    """
    ell = _gain("projection_distance", projection_distance)

    def uni_to_si_dyn(dxu: np.ndarray, poses: np.ndarray) -> np.ndarray:
        d, s = _check_pair(dxu, poses, "dxu")
        c, sn = np.cos(s[2]), np.sin(s[2])
        return np.vstack([c * d[0] - ell * sn * d[1], sn * d[0] + ell * c * d[1]])

    def si_to_uni_states(uni_states: np.ndarray, si_states: np.ndarray) -> np.ndarray:
        u = as_matrix("uni_states", uni_states, 3)
        p = as_matrix("si_states", si_states, (2, 3), u.shape[1])
        xy = p[:2] - ell * np.vstack([np.cos(u[2]), np.sin(u[2])])
        return np.vstack([xy, u[2]])

    return uni_to_si_dyn, si_to_uni_states
