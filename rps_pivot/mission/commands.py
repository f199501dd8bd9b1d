"""From body-frame velocities to the unicycle commands the Robotarium takes, within its limits.

:func:`to_world` turns each planet's body-frame single-integrator velocity into the world frame;
the rps mapping (``create_si_to_uni_mapping``) makes unicycle commands of it. Before they are
sent, :func:`limit_wheels` keeps both wheels within the actuator limit with the testbed's exact
arithmetic (:func:`wheel_speeds`).
"""

from __future__ import annotations

import numpy as np

#: commands are scaled so that both wheels stay within this share of MAX_WHEEL_VELOCITY
WHEEL_MARGIN = 0.99


def to_world(body: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Body-frame velocities (2, N) of robots at ``poses`` (3, N) in the world frame."""
    c, s = np.cos(poses[2]), np.sin(poses[2])
    out = np.empty((2, body.shape[1]))
    np.subtract(c * body[0], s * body[1], out=out[0])
    np.add(s * body[0], c * body[1], out=out[1])
    return out


def wheel_speeds(dxu: np.ndarray, wheel_radius: float, base: float) -> np.ndarray:
    """(left, right) wheel speeds (2, N) of commands (2, N), with the testbed's exact arithmetic:
    ``(1 / (2 r)) * (2 v -+ base omega)``."""
    v2, turn = 2 * dxu[0], base * dxu[1]
    out = np.empty((2, dxu.shape[1]))
    np.subtract(v2, turn, out=out[0])  # left
    np.add(v2, turn, out=out[1])  # right
    return np.multiply(1 / (2 * wheel_radius), out, out=out)


def limit_wheels(dxu: np.ndarray, max_wheel: float, wheel_radius: float, base: float) -> np.ndarray:
    """Scale each (v, omega) so that both wheels stay within ``WHEEL_MARGIN * max_wheel``.

    Keeps the curvature. The 1% margin keeps the commanded wheel speeds strictly inside the
    testbed's actuator limit whatever the rounding of its arithmetic (:func:`wheel_speeds`).
    Returns a new array.
    """
    dxu = np.asarray(dxu, float)
    peak = np.abs(wheel_speeds(dxu, wheel_radius, base)).max(axis=0)
    cap = WHEEL_MARGIN * max_wheel
    scale = np.where(peak > cap, cap / np.maximum(peak, 1e-300), 1.0)
    return dxu * scale[None, :]
