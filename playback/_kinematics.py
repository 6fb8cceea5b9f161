"""Forward and inverse kinematics of the hand point, batched over samples.

The chain has a handful of joints, so numpy over all samples at once is far
cheaper than a call into a physics engine per sample: one iteration of damped
least squares for a whole 1000-sample trajectory costs about as much as one
PyBullet Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from playback._errors import PlaybackError
from playback._robot import Joint, Robot


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass(frozen=True)
class IKResult:
    """Joint angles for a sequence of hand targets.

    Attributes
    ----------
    q : ndarray of shape (n_samples, n_chain)
        Chain joint angles, radians, within the joint limits.
    error : ndarray of shape (n_samples,)
        Distance from the reached hand point to its target, metres.
    iterations : int
        Iterations the batch needed.
    """

    q: np.ndarray
    error: np.ndarray
    iterations: int


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    k = _skew(axis)
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def _effective_chain(robot: Robot) -> tuple[list[Joint], np.ndarray]:
    """The chain's joints with every transform between them folded into their origins, and the hand
    offset.

    Walking from the URDF's root to the hand's link, fixed joints (a mount, a
    flange, ``tool0``) and movable joints outside the chain (held at their
    rest angle) are products of transforms; each chain joint's origin becomes
    the product since the previous chain joint, and what follows the last
    one is folded into the hand point's offset. So forward kinematics is in
    the root link's frame, as the simulation measures it.
    """
    chain = set(robot.chain)
    rest = dict(zip(robot.joint_names, robot.rest, strict=True))
    rot, pos = np.eye(3), np.zeros(3)
    joints: list[Joint] = []
    for joint in robot.path_to(robot.end_effector_link):
        origin_xyz, origin_rot = pos + rot @ joint.origin_xyz, rot @ joint.origin_rotation
        if joint.name in chain:
            joints.append(replace(joint, origin_xyz=origin_xyz, origin_rotation=origin_rot))
            rot, pos = np.eye(3), np.zeros(3)
            continue
        angle = rest.get(joint.name, 0.0) if joint.kind != "fixed" else 0.0
        rot, pos = origin_rot @ _rotation(joint.axis, angle), origin_xyz
    if [j.name for j in joints] != list(robot.chain):
        raise PlaybackError(
            f"{robot.urdf_path}: the chain {list(robot.chain)} does not lead to "
            f"{robot.end_effector_link}"
        )
    return joints, pos + rot @ robot.end_effector_offset


class HandChain:
    """The serial chain from the robot's root link to its hand point.

    Parameters
    ----------
    robot : Robot
        The model; its ``chain`` names the joints, root first.
    """

    def __init__(self, robot: Robot):
        self.joints, self.offset = _effective_chain(robot)
        self.lower = np.array([j.lower for j in self.joints])
        self.upper = np.array([j.upper for j in self.joints])
        self.rest = robot.rest[robot.chain_indices]
        self._axes = [j.axis for j in self.joints]
        self._k = [_skew(j.axis) for j in self.joints]
        self._k2 = [k @ k for k in self._k]

    @property
    def n(self) -> int:
        return len(self.joints)

    def _frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hand points (M, 3), joint axes (M, n, 3) and joint origins (M, n, 3) in the root
        frame."""
        m = len(q)
        rot = np.broadcast_to(np.eye(3), (m, 3, 3)).copy()
        pos = np.zeros((m, 3))
        axes = np.empty((m, self.n, 3))
        origins = np.empty((m, self.n, 3))
        for i, joint in enumerate(self.joints):
            pos = pos + rot @ joint.origin_xyz
            rot = rot @ joint.origin_rotation
            axes[:, i] = rot @ self._axes[i]
            origins[:, i] = pos
            s, c = np.sin(q[:, i]), np.cos(q[:, i])
            # Rodrigues' formula, one rotation per sample.
            rot = rot @ (
                np.eye(3) + s[:, None, None] * self._k[i] + (1 - c)[:, None, None] * self._k2[i]
            )
        return pos + rot @ self.offset, axes, origins

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Hand points for chain angles ``q`` of shape (n_samples, n_chain) -> (n_samples, 3)."""
        return self._frames(np.atleast_2d(q))[0]

    def jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hand points (M, 3) and positional Jacobians (M, 3, n)."""
        hand, axes, origins = self._frames(np.atleast_2d(q))
        jac = np.cross(axes, hand[:, None, :] - origins).transpose(0, 2, 1)
        return hand, jac

    def home(self) -> np.ndarray:
        """The hand point at the rest posture, shape (3,)."""
        return self.forward(self.rest[None])[0]

    def solve(
        self,
        targets: np.ndarray,
        *,
        q0: np.ndarray | None = None,
        tol: float = 1e-6,
        max_iter: int = 100,
        damping: float = 1e-3,
        rest_gain: float = 0.2,
        max_step: float = 0.2,
    ) -> IKResult:
        """Damped least squares for every target at once, within the joint limits.

        Each step solves the damped normal equations for the position error
        and, in the Jacobian's null space, pulls the redundant degree of
        freedom towards the rest posture, so neighbouring samples get
        neighbouring postures. A joint held at a limit by the step is
        dropped from the next step's Jacobian, so the others take over.

        Parameters
        ----------
        targets : ndarray of shape (n_samples, 3)
            Hand points in the root frame, metres.
        q0 : ndarray of shape (n_samples, n_chain), optional
            Starting angles; the rest posture by default.
        """
        targets = np.atleast_2d(np.asarray(targets, dtype=float))
        m = len(targets)
        q = (
            np.tile(self.rest, (m, 1))
            if q0 is None
            else np.clip(np.array(q0, dtype=float), self.lower, self.upper)
        )
        free = np.ones((m, self.n))
        eye3, eyen = np.eye(3), np.eye(self.n)
        iterations = 0
        for iterations in range(1, max_iter + 1):  # noqa: B007 - the count is reported
            hand, jac = self.jacobian(q)
            err = targets - hand
            todo = np.einsum("ij,ij->i", err, err) > tol * tol
            if not todo.any():
                break
            jac = jac[todo] * free[todo, None, :]
            jt = jac.transpose(0, 2, 1)
            pinv = jt @ np.linalg.inv(jac @ jt + damping**2 * eye3)
            step = (pinv @ err[todo, :, None])[..., 0]
            # The null-space projector comes from the undamped inverse: the damped one would leak
            # the rest-posture pull into the hand error.
            null = eyen - jt @ np.linalg.inv(jac @ jt + 1e-12 * eye3) @ jac
            step += (null @ (rest_gain * (self.rest - q[todo]))[..., None])[..., 0]
            # Far from the target a Newton step can swing the arm through a singularity; shorter
            # steps keep it on the same branch.
            norm = np.linalg.norm(step, axis=1, keepdims=True)
            step *= np.minimum(1.0, max_step / np.maximum(norm, 1e-12))
            wanted = q[todo] + step
            q[todo] = np.clip(wanted, self.lower, self.upper)
            free[todo] = (wanted == q[todo]).astype(float)
        error = np.linalg.norm(targets - self.forward(q), axis=1)
        return IKResult(q=q, error=error, iterations=iterations)

    def solve_paths(
        self, paths: np.ndarray, *, q0: np.ndarray | None = None, **options
    ) -> IKResult:
        """Follow hand paths sample by sample, each step starting from the last posture.

        Walking along the path keeps the posture continuous (a pointwise
        solve may jump between the two elbow solutions of a redundant arm)
        and each step needs only a few iterations. All paths advance
        together, so the cost per sample shrinks with the number of paths.

        Parameters
        ----------
        paths : ndarray of shape (n_paths, n_samples, 3) or (n_samples, 3)
            Hand points in the root frame, metres.
        q0 : ndarray of shape (n_paths, n_chain) or (n_chain,), optional
            Posture at the first sample's start; the rest posture by default.

        Returns
        -------
        IKResult
            ``q`` of shape (n_paths, n_samples, n_chain) and ``error`` of
            shape (n_paths, n_samples), squeezed like ``paths``; ``iterations``
            is the largest any step needed.
        """
        paths = np.asarray(paths, dtype=float)
        single = paths.ndim == 2
        paths = paths[None] if single else paths
        n_paths, n_samples, _ = paths.shape
        q = (
            np.tile(self.rest, (n_paths, 1))
            if q0 is None
            else np.broadcast_to(q0, (n_paths, self.n)).copy()
        )
        qs = np.empty((n_paths, n_samples, self.n))
        errors = np.empty((n_paths, n_samples))
        worst = 0
        for k in range(n_samples):
            step = self.solve(paths[:, k], q0=q, **options)
            q = step.q
            qs[:, k], errors[:, k] = q, step.error
            worst = max(worst, step.iterations)
        if single:
            return IKResult(q=qs[0], error=errors[0], iterations=worst)
        return IKResult(q=qs, error=errors, iterations=worst)
