"""What a perfect controller could do: the direct interface's limits from the robot, and oracle
bounds.

A comparison between two interfaces is fair only if each can, in principle,
produce the target: a perfect operator (no delay, no noise, full knowledge
of the target) must be able to win. This module says what each interface
allows and how close the best possible input comes:

* ``direct_speed_limit``: the hand speed per axis that the arm's joint
  velocity limits allow everywhere in the direct interface's workspace, with
  a margin; the direct interface's full deflection by default.
* ``direct_window``: a lead-in of the operator's reaction time, then the
  cursor's run along the target, stretched so that the oracle can follow it
  under that speed; the hand is scored over the run.
* ``direct_oracle``: the best hand path any stick input could produce over
  the run, under the speed limit and the workspace, scored as a trial is.
* ``spiral_oracle``: the best weights within the sticks' ranges, scored the
  same way.

Both oracles bound the interface, not the robot's tracking: they score the
commanded hand path, which the robot follows to a fraction of a millimetre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from playback._kinematics import HandChain
from playback._modulate import Mapping
from playback._robot import Robot
from playback._scene import PlaybackScene

# of what the joints allow: the tracking controller needs room to catch up and turn
SPEED_MARGIN = 0.8
SPEED_COVERAGE = 0.95  # the speed holds at this share of the workspace's points
CURSOR_MARGIN = 0.8  # the cursor's fastest axis runs at this fraction of the speed limit at most
# The window opens with this lead-in, the cursor waiting at the target's start: a simple visual
# reaction time, about 0.2-0.3 s (Luce 1986, Response Times), so the operator's reaction to the
# press is not scored.
REACTION_ALLOWANCE_S = 0.25
FAIR_ORACLE = 0.05  # an interface whose oracle misses by more than this cannot be compared fairly


@dataclass(frozen=True)
class Oracle:
    """The best an interface allows on a target.

    Attributes
    ----------
    error_rms_relative : float
        The oracle's error, scored as a trial is (``trial_errors``).
    path : ndarray of shape (n, 3)
        The oracle's hand path, relative to home, metres.
    sticks : ndarray of shape (4,) or None
        The spiral oracle's stick axes (None for the direct oracle, whose
        sticks change every tick).
    """

    error_rms_relative: float
    path: np.ndarray
    sticks: np.ndarray | None = None


@dataclass(frozen=True)
class OracleProblem:
    """What an interface's ``oracle`` is computed from: a study's target and its resolved settings.

    Attributes
    ----------
    scene : PlaybackScene
    target : ndarray of shape (n, 3)
        Metres from home, robot frame.
    mapping : Mapping
        The sticks' mapping (what the spiral interface's weights may reach).
    speed_m_s : float
        A tracking interface's hand speed per axis at full deflection.
    run_s : float
        The cursor's run along the target, seconds.
    dt : float
        The loop's tick, seconds.
    """

    scene: PlaybackScene
    target: np.ndarray
    mapping: Mapping
    speed_m_s: float
    run_s: float
    dt: float


def direct_speed_limit(
    robot: Robot,
    points: np.ndarray,
    *,
    margin: float = SPEED_MARGIN,
    coverage: float = SPEED_COVERAGE,
) -> float:
    """The per-axis hand speed (m/s) that the joint velocity limits allow across a workspace.

    The direct interface drives each axis at up to the limit at once, so
    every velocity with |v_k| <= s must be reachable: with the least-norm
    joint velocity J+ v, joint j needs up to s * sum_k |J+_jk|. At each hand
    point the allowed s is the smallest limit_j / sum_k |J+_jk|; the result
    is that speed at ``coverage`` of the points (0.95: all but the 5 % closest
    to a singularity), times ``margin``.

    Parameters
    ----------
    robot : Robot
    points : ndarray of shape (n, 3)
        Hand points relative to home where the interface is used (a study
        takes its database's movements), metres.
    """
    chain = HandChain(robot)
    ik = chain.solve(chain.home() + np.asarray(points, dtype=float).reshape(-1, 3))
    reached = ik.q[ik.error < 1e-3]  # a point the arm cannot reach is never commanded at speed
    if len(reached) == 0:
        reached = chain.rest[None]
    _, jac = chain.jacobian(reached)
    # joint speed per unit of per-axis hand speed, (m, n)
    need = np.abs(np.linalg.pinv(jac)).sum(axis=2)
    limits = robot.velocity_limits[robot.chain_indices]
    allowed = np.min(limits[None, :] / np.maximum(need, 1e-12), axis=1)
    return float(margin * np.quantile(allowed, 1.0 - coverage))


def cursor_time_scale(
    target: np.ndarray, time_s: np.ndarray, speed_m_s: float, margin: float = CURSOR_MARGIN
) -> float:
    """The smallest stretch (>= 1) of the target's timing whose fastest axis stays within margin x
    speed.

    Parameters
    ----------
    target : ndarray of shape (n, 3)
        Metres from home.
    time_s : ndarray of shape (n,)
    speed_m_s : float
        The direct interface's speed per axis at full deflection.
    margin : float

    Returns
    -------
    float
    """
    velocity = np.gradient(np.asarray(target, dtype=float), np.asarray(time_s, dtype=float), axis=0)
    return float(max(1.0, np.abs(velocity).max() / (margin * speed_m_s)))


def direct_window(duration_s: float, time_scale: float, reaction_s: float) -> tuple[float, float]:
    """(cursor_s, window_s): the cursor's run along the target, and the whole window (lead-in and
    run).

    Parameters
    ----------
    duration_s, time_scale, reaction_s : float

    Returns
    -------
    (float, float)
    """
    cursor_s = duration_s * time_scale
    return cursor_s, cursor_s + reaction_s


def resampling(n_from: int, n_to: int) -> np.ndarray:
    """The matrix (n_to, n_from) of linear interpolation at n_to points evenly over n_from
    samples."""
    old = np.linspace(0.0, 1.0, n_from)
    new = np.linspace(0.0, 1.0, n_to)
    return np.stack([np.interp(new, old, row) for row in np.eye(n_from)], axis=1)


def relative_rms(path: np.ndarray, target: np.ndarray) -> float:
    """A path's time-normalised rms distance from the target over the target's rms size (a trial's
    score)."""
    from playback._study import trial_errors  # one scoring rule for trials and oracles

    return trial_errors(path, target)["error_rms_relative"]


def direct_oracle(
    target: np.ndarray, run_s: float, speed_m_s: float, workspace_m: float, dt: float
) -> Oracle:
    """The best hand path the direct interface allows: a convex QP per axis, solved by Clarabel.

    The hand starts at home; each tick it moves by at most ``speed_m_s * dt``
    per axis and stays within ``workspace_m`` of home. The path over the
    cursor's run of ``run_s`` (one sample per tick) is scored against the
    target as a trial is: resampled to the target's samples over its own
    duration.

    Parameters
    ----------
    target : ndarray of shape (n, 3)
        Metres from home.
    run_s : float
        The cursor's run along the target.
    speed_m_s : float
    workspace_m : float
        The hand's reach from home along each axis.
    dt : float
        The loop's tick.

    Returns
    -------
    Oracle
    """
    import cvxpy as cp

    target = np.asarray(target, dtype=float)
    n = int(round(run_s / dt)) + 1
    resample = resampling(n, len(target))
    h = cp.Variable((n, 3))
    step = speed_m_s * dt
    constraints = [h[0] == 0, cp.abs(h[1:] - h[:-1]) <= step, cp.abs(h) <= workspace_m]
    problem = cp.Problem(cp.Minimize(cp.sum_squares(resample @ h - target)), constraints)
    problem.solve(solver=cp.CLARABEL)
    path = np.asarray(h.value, dtype=float)
    return Oracle(relative_rms(path, target), path)


def spiral_oracle(scene: PlaybackScene, mapping: Mapping, target: np.ndarray) -> Oracle:
    """The best movement the spiral interface allows: weights within the sticks' ranges, least
    squares.

    The four driven weights move within x*_i +- r_i |x*_i| (r: the gain in
    absolute mode, the clamp in rate mode, never past the clamp); the others
    stay at x*. A bounded linear least-squares problem (scipy's
    ``lsq_linear``) gives its exact optimum.

    Parameters
    ----------
    scene : PlaybackScene
    mapping : Mapping
    target : ndarray of shape (M, 3)

    Returns
    -------
    Oracle
    """
    from scipy.optimize import lsq_linear

    target = np.asarray(target, dtype=float)
    k = len(scene.weights)
    driven = np.arange(min(4, k))
    gains = mapping.gains(k)[driven]
    reach = (
        np.minimum(gains, mapping.clamp)
        if mapping.mode == "absolute"
        else np.full(len(driven), mapping.clamp)
    )
    radius = reach * np.abs(scene.weights[driven])
    resample = resampling(len(scene.rest), len(target))
    fixed = scene.rest + np.tensordot(scene.weights, scene.bases, axes=1)  # the movement at x*
    columns = np.stack([(resample @ scene.bases[i]).ravel() for i in driven], axis=1)
    residual = (target - resample @ fixed).ravel()
    free = radius > 0
    delta = np.zeros(len(driven))
    if free.any():
        solved = lsq_linear(columns[:, free], residual, bounds=(-radius[free], radius[free]))
        delta[free] = solved.x
    weights = scene.weights.copy()
    weights[driven] += delta
    path = scene.rest + np.tensordot(weights, scene.bases, axes=1)
    sticks = np.zeros(4)
    scale = gains * np.abs(scene.weights[driven])
    sticks[driven] = np.divide(delta, scale, out=np.zeros_like(delta), where=scale > 0)
    return Oracle(relative_rms(path, target), path, np.clip(sticks, -1.0, 1.0))
