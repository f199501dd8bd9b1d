"""The testbed's start-up drive: from the charger poses to the script's initial conditions.

:meth:`Robotarium.initialize <robotarium_shim.robotarium.Robotarium.initialize>` runs
:func:`drive_to_initial_conditions` (:func:`robotarium_shim._sim.startup.startup_iterations` runs
just the drive from a given initial-condition set and seed).

The drive, as the testbed's (see ``docs/shim.md``):

- one ``step()`` before the loop (zero commands);
- each iteration reads the poses, commands ``create_pose_controller_hybrid(angular_velocity_limit
  = pi/3, position_epsilon=0.03, position_error=0.05, rotation_error=0.1)`` (built afresh each
  iteration, so its approach flags never persist) toward each robot's
  goal (or its deadlock waypoint), certifies with ``create_uni_barrier_certificate()`` at its
  defaults (no boundary terms) solved with the testbed's cvxopt settings whenever cvxopt is
  installed (whatever the ``solver`` setting: the loose solver's answers decide whether tight
  goal sets finish), sets the velocities and steps;
- deadlocks: a robot whose timer reaches 150 steps having moved less than 0.1 m since the timer
  started gets a waypoint within 0.25 m of it (per axis, clipped to the arena) with a uniform
  heading, re-drawn every 150 steps while it waypoints; it returns to its goal once 0.1 m from
  where it stalled. A controller output toward the initial conditions of norm <= 0.1 resets
  the timer (also while the robot drives to a waypoint). Only the robots
  ``arange(N)[~isin(arange(N), done_mask)]`` take part, with the boolean ``done_mask`` compared as
  0/1 (the testbed's quirk): robot 0 never while some robot is away from its pose, robot 1 never
  while some robot is at its pose;
- it ends when ``create_at_pose(0.05, 0.2)`` holds for every robot on the poses read at the top of
  the iteration (so one step old when the loop ends). There is no cap unless one is given.

Every random draw comes from the Robotarium's seeded ``numpy.random.Generator`` (the testbed uses
Python's ``random`` and numpy's global generator), so a seed gives one reproducible draw.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

__all__ = [
    "DEADLOCK_DISTANCE",
    "DEADLOCK_STEPS",
    "WAYPOINT_REACH",
    "DriveTarget",
    "drive_to_initial_conditions",
]

#: A robot that moved less than this over DEADLOCK_STEPS steps is deadlocked (m).
DEADLOCK_DISTANCE = 0.1
#: Steps of the deadlock timer (and between waypoint re-draws).
DEADLOCK_STEPS = 150
#: Waypoints are drawn within this distance of the stalled robot, per axis (m).
WAYPOINT_REACH = 0.25
#: A controller output of at most this norm resets the robot's timer.
_RESET_NORM = 0.1


class DriveTarget(Protocol):
    """What the drive needs of the Robotarium it drives (``Robotarium`` has it)."""

    number_of_robots: int
    BOUNDARIES: np.ndarray
    poses: np.ndarray
    velocities: np.ndarray
    _iterations: int

    def _advance(self) -> None: ...


def drive_to_initial_conditions(
    r: DriveTarget, goals: np.ndarray, rng: np.random.Generator, limit: int | None
) -> bool:
    """Drive ``r``'s robots to ``goals`` (3 x N) as the testbed's ``initialize()`` does.

    Parameters
    ----------
    r : DriveTarget
        The Robotarium, in its initializing state (errors are not counted).
    goals : numpy.ndarray
        3 x N initial conditions.
    rng : numpy.random.Generator
        Source of the waypoint draws.
    limit : int or None
        Give up once the Robotarium's iteration count reaches this (None: never).

    Returns
    -------
    bool
        Whether every robot reached its initial condition.
    """
    from robotarium_shim.utilities.barrier_certificates import create_uni_barrier_certificate
    from robotarium_shim.utilities.controllers import create_pose_controller_hybrid
    from robotarium_shim.utilities.misc import create_at_pose

    n = r.number_of_robots

    def controller(states: np.ndarray, poses: np.ndarray) -> np.ndarray:
        # A fresh controller every step, as the testbed's loop builds it: its approach flags
        # start set each time, so a robot pushed off its goal always approaches again.
        return create_pose_controller_hybrid(
            angular_velocity_limit=np.pi / 3,
            position_epsilon=0.03,
            position_error=0.05,
            rotation_error=0.1,
        )(states, poses)

    certificate = create_uni_barrier_certificate()
    if certificate.si.solver != "testbed" and _have_cvxopt():
        # The drive is the testbed's own code with its own solver: OSQP's exact projections onto
        # the speed octagon slide a robot turning in place off its goal, the loose cvxopt answer
        # does not, and that decides whether tight sets (e.g. a 4 x 4 grid) ever finish.
        from robotarium_shim._sim.settings import use_settings

        with use_settings(solver="testbed"):
            certificate = create_uni_barrier_certificate()
    at_pose = create_at_pose(position_error=0.05, rotation_error=0.2)
    x_min, x_max, y_min, y_max = (float(v) for v in r.BOUNDARIES)
    everyone = np.arange(n)

    r.velocities[:] = 0.0
    r._advance()
    timer = np.zeros(n, dtype=int)
    anchor = r.poses[:2].copy()
    stalled_at = np.zeros((2, n))
    waypointing = np.zeros(n, dtype=bool)
    targets = goals.copy()
    while True:
        if limit is not None and r._iterations >= limit:
            return False
        x = r.poses.copy()
        done, mask = at_pose(x, goals)
        dxu = controller(x, targets)

        eligible = np.zeros(n, dtype=bool)
        eligible[everyone[~np.isin(everyone, mask)]] = True
        moved_off = waypointing & (np.hypot(*(x[:2] - stalled_at)) >= DEADLOCK_DISTANCE)
        back = eligible & moved_off
        if back.any():
            waypointing[back] = False
            targets[:, back] = goals[:, back]
            timer[back] = 0
            anchor[:, back] = x[:2, back]
        # The timer reads the output toward the initial conditions (the drive computes that for
        # everyone, then swaps in waypoint commands): a robot parked on its waypoint keeps
        # ticking and gets a new one, instead of resetting its timer for good.
        toward_goals = controller(x, goals) if waypointing.any() else dxu
        quiet = eligible & (np.hypot(toward_goals[0], toward_goals[1]) <= _RESET_NORM)
        timer[quiet] = 0
        anchor[:, quiet] = x[:2, quiet]
        ticking = eligible & ~quiet
        timer[ticking] += 1
        due = ticking & (timer >= DEADLOCK_STEPS)
        if due.any():
            stuck = due & ~waypointing & (np.hypot(*(x[:2] - anchor)) < DEADLOCK_DISTANCE)
            stalled_at[:, stuck] = x[:2, stuck]
            waypointing |= stuck
            redraw = due & waypointing
            k = int(redraw.sum())
            if k:
                px, py = x[0, redraw], x[1, redraw]
                targets[0, redraw] = rng.uniform(
                    np.maximum(px - WAYPOINT_REACH, x_min), np.minimum(px + WAYPOINT_REACH, x_max)
                )
                targets[1, redraw] = rng.uniform(
                    np.maximum(py - WAYPOINT_REACH, y_min), np.minimum(py + WAYPOINT_REACH, y_max)
                )
                targets[2, redraw] = rng.uniform(-np.pi, np.pi, k)
                dxu[:, redraw] = controller(x, targets)[:, redraw]
            timer[due] = 0
            anchor[:, due] = x[:2, due]

        r.velocities[:] = certificate(dxu, x)
        r._advance()
        if done:
            return True


def _have_cvxopt() -> bool:
    try:
        import cvxopt  # noqa: F401
    except ImportError:
        return False
    return True
