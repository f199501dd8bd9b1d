"""A model of the GTernal robots behind the testbed (off by default).

The public simulator integrates the commanded unicycle exactly over ``TIME_STEP`` and returns the
true pose. With a :class:`GTernalModel` switched on (setting ``hardware``: environment
``RPS_SHIM_HARDWARE=gternal``, runner flag ``--hardware gternal``, or the shim's ``Robotarium``
keyword ``hardware=``), each ``step()`` instead runs the chain a real robot runs:

1. **transport**: the command set at iteration k reaches the robot at iteration
   ``k + command_latency`` (the robot's loop keeps the latest one; with one command an
   iteration, the latest is the one ``command_latency`` iterations old; zeros before any arrives);
2. **iteration length**: an iteration lasts ``max(loop_period, compute)``, where ``compute`` is
   the script's own wall time since the previous ``step()`` returned (``compute_time=None``) or
   the stated ``compute_time``; meanwhile the robot keeps executing the last command, and brakes
   (wheel targets 0) once ``timeout`` has passed without a new command;
3. **firmware**: the command becomes wheel-speed targets with the firmware's axle length and wheel
   radius, each clipped to ``max_wheel_speed``;
4. **wheels**: each wheel follows its target as a first-order lag of time constant
   ``wheel_time_constant`` (0: at once), integrated exactly over sub-steps of ``substep``;
5. **robot**: the wheels' body velocity (v, w), through the robot's gain errors
   ``v' = (1 + e_v) v + c_vw w``, ``w' = (1 + e_w) w + c_wv v`` (drawn once per run), moves the
   pose (Euler over the sub-steps);
6. **tracking**: ``get_poses()`` returns the true pose ``pose_latency`` iterations old plus
   Gaussian noise (``pose_noise_xy`` per axis, ``pose_noise_theta``).

Errors are counted on the true poses and the commanded velocities, as before. The testbed's
start-up drive (:meth:`Robotarium.initialize`) runs on the exact simulator; the model takes
over where it ends (its own deadlocks are the testbed's, not the script's). Every draw comes
from the model's own generator, seeded from the shim seed and the setting ``hardware_draw``, so
the charger draw of a start stays the same across hardware draws. The parameters, their
defaults and their sources are listed in ``docs/hardware.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["HARDWARE_MODELS", "GTernalModel", "HardwareState", "resolve_hardware"]


@dataclass(frozen=True)
class GTernalModel:
    """Parameters of the GTernal hardware model (see the module docstring for the chain).

    Parameters
    ----------
    gain_sigma_v, gain_sigma_w : float
        Standard deviation of the per-robot relative gain errors ``e_v``, ``e_w`` (0.1: 10 %).
    coupling_sigma_wv : float
        Standard deviation of ``c_wv``, the turn rate caused per unit forward speed (rad/m).
    coupling_sigma_vw : float
        Standard deviation of ``c_vw``, the forward speed caused per unit turn rate (m/rad).
    wheel_time_constant : float
        Time constant of each wheel's first-order lag, seconds (0: the wheels jump).
    substep : float
        Longest integration sub-step, seconds (the firmware's 100 Hz wheel loop).
    command_latency : int
        Iterations between ``set_velocities`` and the command reaching the robot.
    pose_latency : int
        Iterations by which ``get_poses()`` lags the true pose.
    pose_noise_xy : float
        Standard deviation of the tracked position, metres per axis.
    pose_noise_theta : float
        Standard deviation of the tracked heading, radians.
    compute_time : float or None
        The script's computation per iteration, seconds; ``None`` measures it (wall time between
        the end of one ``step()`` and the start of the next).
    loop_period : float
        Shortest iteration, seconds.
    timeout : float
        A robot brakes when no command arrived for this long, seconds.
    axle_length, wheel_radius : float
        The firmware's geometry, metres (commands to wheel speeds and back).
    max_wheel_speed : float
        The firmware's wheel-speed limit, rad/s.
    """

    gain_sigma_v: float = 0.10
    gain_sigma_w: float = 0.10
    coupling_sigma_wv: float = 0.2
    coupling_sigma_vw: float = 0.01
    wheel_time_constant: float = 0.05
    substep: float = 0.01
    command_latency: int = 1
    pose_latency: int = 1
    pose_noise_xy: float = 0.001
    pose_noise_theta: float = 0.005
    compute_time: float | None = None
    loop_period: float = 0.033
    timeout: float = 0.5
    axle_length: float = 0.105
    wheel_radius: float = 0.016
    max_wheel_speed: float = 12.5

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ("command_latency", "pose_latency"):
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise ValueError(f"{f.name}={value!r} must be an int >= 0 (iterations)")
                continue
            if f.name == "compute_time" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"{f.name}={value!r} must be a number")
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"{f.name}={value!r} must be finite and >= 0")
        for name in ("substep", "loop_period", "timeout", "axle_length", "wheel_radius"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}={getattr(self, name)!r} must be > 0")
        if not self.max_wheel_speed > 0:
            raise ValueError(f"max_wheel_speed={self.max_wheel_speed!r} must be > 0")

    def replace(self, **changes: object) -> GTernalModel:
        """A copy with ``changes`` (validated)."""
        return dataclasses.replace(self, **changes)


#: Named hardware models (the setting ``hardware`` takes a name or a :class:`GTernalModel`).
HARDWARE_MODELS: dict[str, GTernalModel] = {"gternal": GTernalModel()}

_OFF = ("", "off", "none", "ideal")


def resolve_hardware(value: object) -> GTernalModel | None:
    """The model a ``hardware`` setting names: a :class:`GTernalModel`, a name, or off.

    ``None``, ``""``, ``"off"``, ``"none"`` and ``"ideal"`` mean off (the exact simulator).
    """
    if value is None or isinstance(value, GTernalModel):
        return value
    if isinstance(value, str):
        name = value.strip().lower()
        if name in _OFF:
            return None
        if name in HARDWARE_MODELS:
            return HARDWARE_MODELS[name]
    raise ValueError(
        f"hardware={value!r} is not a hardware model; expected one of "
        f"{sorted(HARDWARE_MODELS)}, 'off', or a GTernalModel"
    )


class HardwareState:
    """The hardware of one Robotarium run: per-robot gains, wheels, queues and pose history.

    Parameters
    ----------
    model : GTernalModel
        The parameters.
    n : int
        Number of robots.
    rng : numpy.random.Generator
        The model's own generator (gains now, pose noise every step).
    poses : numpy.ndarray
        3 x N true start poses (the pose history starts there).
    """

    def __init__(
        self, model: GTernalModel, n: int, rng: np.random.Generator, poses: np.ndarray
    ) -> None:
        self.model = model
        self.n = n
        self.rng = rng
        m = model
        # drawn once per run, robot by robot: e_v, e_w, c_wv, c_vw
        self.gain_v = 1.0 + m.gain_sigma_v * rng.standard_normal(n)
        self.gain_w = 1.0 + m.gain_sigma_w * rng.standard_normal(n)
        self.coupling_wv = m.coupling_sigma_wv * rng.standard_normal(n)
        self.coupling_vw = m.coupling_sigma_vw * rng.standard_normal(n)
        self.wheels = np.zeros((2, n))  # actual (left, right) wheel speeds, rad/s
        self.commands = [np.zeros((2, n)) for _ in range(m.command_latency)]
        self.history = [poses.copy() for _ in range(m.pose_latency + 1)]
        self.elapsed = 0.0  # seconds of robot time
        self.durations: list[float] = []

    def reset(self, poses: np.ndarray) -> None:
        """Start over at ``poses`` (at rest, no command in flight; the gains are kept)."""
        m = self.model
        self.wheels = np.zeros((2, self.n))
        self.commands = [np.zeros((2, self.n)) for _ in range(m.command_latency)]
        self.history = [poses.copy() for _ in range(m.pose_latency + 1)]

    def wheel_targets(self, command: np.ndarray) -> np.ndarray:
        """The firmware's clipped wheel-speed targets (2, N) of unicycle ``command``."""
        m = self.model
        v, w = command
        half = 0.5 * m.axle_length * w
        targets = np.vstack([v - half, v + half]) / m.wheel_radius
        return np.clip(targets, -m.max_wheel_speed, m.max_wheel_speed)

    def advance(
        self, poses: np.ndarray, commanded: np.ndarray, compute: float
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Move ``poses`` (3 x N, in place) through one iteration of the hardware.

        Parameters
        ----------
        poses : numpy.ndarray
            True poses, updated in place (theta not wrapped).
        commanded : numpy.ndarray
            2 x N commands set by the script for this iteration.
        compute : float
            The script's measured computation before this step, seconds (used when the model's
            ``compute_time`` is None).

        Returns
        -------
        applied, wheels : numpy.ndarray
            The mean body velocity [v; w] and mean wheel speeds over the iteration (2 x N).
        duration : float
            Seconds the iteration lasted.
        """
        m = self.model
        self.commands.append(np.array(commanded, dtype=float))
        command = self.commands.pop(0)
        stated = m.compute_time
        duration = max(m.loop_period, compute if stated is None else stated)
        targets = self.wheel_targets(command)
        steps = max(1, math.ceil(duration / m.substep - 1e-9))
        h = duration / steps
        tau = m.wheel_time_constant
        decay = math.exp(-h / tau) if tau > 0 else 0.0
        mean_ratio = tau / h * (1.0 - decay) if tau > 0 else 0.0  # mean of the lag's error
        r, axle = m.wheel_radius, m.axle_length
        body = np.zeros((2, self.n))  # integral of [v'; w'] over the iteration
        wheel = np.zeros((2, self.n))  # integral of the wheel speeds
        t = 0.0
        for _ in range(steps):
            goal = targets if t < m.timeout - 1e-12 else np.zeros_like(targets)
            mean = goal + (self.wheels - goal) * mean_ratio
            self.wheels = goal + (self.wheels - goal) * decay
            v = 0.5 * r * (mean[0] + mean[1])
            w = r / axle * (mean[1] - mean[0])
            v_out = self.gain_v * v + self.coupling_vw * w
            w_out = self.gain_w * w + self.coupling_wv * v
            th = poses[2]
            poses[0] += h * v_out * np.cos(th)
            poses[1] += h * v_out * np.sin(th)
            poses[2] += h * w_out
            body[0] += h * v_out
            body[1] += h * w_out
            wheel += h * mean
            t += h
        self.elapsed += duration
        self.durations.append(duration)
        return body / duration, wheel / duration, duration

    def record_pose(self, poses: np.ndarray) -> None:
        """Remember the true poses after a step (the tracker's history)."""
        self.history.append(poses.copy())
        self.history.pop(0)

    def measured(self) -> np.ndarray:
        """What the tracker reports: the poses ``pose_latency`` iterations old, with noise."""
        m = self.model
        p = self.history[0].copy()
        if m.pose_noise_xy > 0:
            p[:2] += m.pose_noise_xy * self.rng.standard_normal((2, self.n))
        if m.pose_noise_theta > 0:
            p[2] += m.pose_noise_theta * self.rng.standard_normal(self.n)
        return p
