"""Refining a database on demonstrations: learning (dictionary), reachability (playback),
provenance."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dictionary import (
    DatabaseError,
    MovementDatabase,
    OnlineDictionaryLearning,
    Selector,
    file_sha256,
)
from ingest import Demonstration
from pipeline._command_options import REFINE_OPTIONS
from pipeline._database import MAX_IK_ERROR_M
from playback import HandChain, Robot

# A refined atom the robot cannot follow is replaced by the path it can (IK's), unless that is
# further than this from what learning asked for; then the atom keeps its stored value.
MAX_PROJECTION_M = 5e-3


@dataclass(frozen=True)
class RefineSettings:
    """How ``refine_database`` learns (Mairal et al. 2009, warm-started from the database).

    Attributes
    ----------
    lam : float
        The lasso's lambda for the codes, with y and D in metres (the paper's 0.001).
    passes : int
        Passes over the demonstrations, each in a fresh order.
    frozen : tuple of int
        Bases that never change.
    anchor : float
        Weight of the starting atoms in the learner's statistics (Mairal's slow start).
    seed : int
        Orders the passes, reproducibly.
    """

    lam: float = REFINE_OPTIONS.default("lambda")
    passes: int = REFINE_OPTIONS.default("passes")
    frozen: tuple[int, ...] = ()
    anchor: float = REFINE_OPTIONS.default("anchor")
    seed: int = REFINE_OPTIONS.default("seed")


def _check_samples(db: MovementDatabase, demos: Sequence[tuple[Path, Demonstration]]) -> np.ndarray:
    for path, demo in demos:
        if demo.n_samples != db.n_samples:
            raise DatabaseError(
                f"{path}: {demo.n_samples} samples, the database {db.n_samples}; ingest it again "
                "with --database pointing at this database"
            )
    return np.stack([demo.trajectory.ravel() for _, demo in demos])


def _reachable(
    chain: HandChain, robot: Robot, wanted: np.ndarray, old: MovementDatabase, changed: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
    """Solve the changed atoms by IK; project or restore the ones the robot cannot follow."""
    trajectories = wanted.copy()
    joints = old.joint_trajectories.copy()
    ik_error = np.asarray(old.metadata.get("ik_error_m", np.zeros(old.n_bases)), dtype=float).copy()
    notes: list[dict] = []
    if not changed.any():
        return trajectories, joints, ik_error, notes
    home = chain.home()
    index = np.flatnonzero(changed)
    ik = chain.solve_paths(home + wanted[index])
    for k, i in enumerate(index):
        worst = float(ik.error[k].max())
        reached = chain.forward(ik.q[k]) - home
        status = "refined"
        if worst > MAX_IK_ERROR_M:
            if float(np.linalg.norm(reached - wanted[i], axis=1).max()) <= MAX_PROJECTION_M:
                status, trajectories[i] = "projected", reached
                worst = 0.0  # the projected path is the one the robot follows
            else:
                status, trajectories[i] = "kept", old.trajectories[i]
                notes.append({"index": int(i), "status": status, "ik_error_m": worst})
                continue
        joints[i] = robot.full_posture(ik.q[k])
        ik_error[i] = worst
        if status == "projected":
            notes.append(
                {"index": int(i), "status": status, "ik_error_m": float(ik.error[k].max())}
            )
    return trajectories, joints, ik_error, notes


def _errors(d: np.ndarray, ys: np.ndarray, lam: float) -> list[float]:
    selector = Selector.lasso(lam)
    return [float(selector.fit(d, y).selection_.relative_error) for y in ys]


def refine_database(
    db: MovementDatabase,
    db_path: Path,
    demos: Sequence[tuple[Path, Demonstration]],
    settings: RefineSettings = RefineSettings(),
    held_out: Sequence[tuple[Path, Demonstration]] = (),
    robot: Robot | None = None,
    progress=lambda done, total: None,
) -> tuple[MovementDatabase, RefineReport]:
    """Refine ``db`` on ``demos`` by online dictionary learning, then solve the moved atoms by IK.

    Parameters
    ----------
    db : MovementDatabase
        The database to start from (N bases of M samples).
    db_path : Path
        Its file, recorded as the new database's parent (with its SHA-256).
    demos : sequence of (Path, Demonstration)
        The demonstrations to learn from, each of M samples (x, y, z in metres, robot frame).
    settings : RefineSettings
    held_out : sequence of (Path, Demonstration)
        Demonstrations scored before and after, never learnt from.
    robot : Robot, optional
        Default: the robot the database was built on.
    progress : callable(done, total)
        Called after each learning step.

    Returns
    -------
    (MovementDatabase, RefineReport)
        The refined database (atoms the robot cannot follow projected onto its reach or kept) and
        the report: errors before and after (lasso, relative), the objective per pass, each atom's
        status.
    """
    if not demos:
        raise DatabaseError("refinement needs at least one demonstration")
    ys = _check_samples(db, demos)
    held = _check_samples(db, held_out) if held_out else np.empty((0, ys.shape[1]))
    learner = OnlineDictionaryLearning(
        lam=settings.lam,
        n_passes=settings.passes,
        frozen=settings.frozen,
        anchor=settings.anchor,
        random_state=settings.seed,
    )
    learned = learner.fit(ys, dict_init=db.matrix, progress=progress)
    wanted = learned.dictionary_.T.reshape(db.trajectories.shape)
    changed = np.linalg.norm(wanted - db.trajectories, axis=(1, 2)) > 1e-12
    robot = robot or Robot.from_database(db)
    trajectories, joints, ik_error, notes = _reachable(HandChain(robot), robot, wanted, db, changed)
    metadata = copy.deepcopy(db.metadata)
    metadata["ik_error_m"] = ik_error.tolist()
    metadata["parent"] = {"path": str(db_path), "sha256": file_sha256(db_path)}
    metadata["refinement"] = {
        "method": "online dictionary learning (Mairal et al. 2009), warm-started from the parent",
        "lambda": settings.lam,
        "passes": settings.passes,
        "frozen": list(settings.frozen),
        "anchor": settings.anchor,
        "seed": settings.seed,
        "demonstrations": [
            {"path": str(p), "sha256": file_sha256(p) if Path(p).is_file() else None}
            for p, _ in demos
        ],
        "objective": learned.objective_,
    }
    refined = MovementDatabase(
        trajectories=trajectories,
        time_s=db.time_s,
        joint_trajectories=joints,
        joint_names=db.joint_names,
        metadata=metadata,
    )
    return refined, _report(db, refined, ys, held, held_out, learned, notes, settings)


@dataclass(frozen=True)
class AtomChange:
    """What refinement did to one stored movement.

    Attributes
    ----------
    index : int
    label : str
    moved_rms_m : float
        RMS distance per sample between the stored and the refined movement, metres.
    moved_relative : float
        That change's norm over the stored movement's.
    status : {"refined", "projected", "kept", "frozen", "unused", "unchanged"}
    """

    index: int
    label: str
    moved_rms_m: float
    moved_relative: float
    status: str


@dataclass(frozen=True)
class RefineReport:
    """What ``refine_database`` learnt and what it cost (``pipeline refine --json`` prints
    ``to_dict()``).

    Attributes
    ----------
    demonstrations : int
    objective : list of float
        The learning objective after each pass.
    training_error_before, training_error_after : float
        The lasso's mean relative reconstruction error on the training demonstrations.
    atoms_moved, atoms_projected, atoms_kept_unreachable : int
    max_atom_moved_rms_m : float
    atoms : tuple of AtomChange
    held_out_error_before, held_out_error_after : float or None
        The same on the held-out demonstrations (None without them).
    held_out : tuple of dict
        Per held-out demonstration: path, error_before, error_after.
    """

    demonstrations: int
    objective: list[float]
    training_error_before: float
    training_error_after: float
    atoms_moved: int
    max_atom_moved_rms_m: float
    atoms_projected: int
    atoms_kept_unreachable: int
    atoms: tuple[AtomChange, ...]
    held_out_error_before: float | None = None
    held_out_error_after: float | None = None
    held_out: tuple[dict, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Its JSON: the held-out keys only when there were held-out demonstrations."""
        out = asdict(self)
        if self.held_out_error_before is None:
            for key in ("held_out_error_before", "held_out_error_after", "held_out"):
                out.pop(key)
        else:
            out["held_out"] = list(self.held_out)
        out["atoms"] = [asdict(a) for a in self.atoms]
        return out


def _report(db, refined, ys, held, held_out, learned, notes, settings) -> RefineReport:
    delta = refined.trajectories - db.trajectories
    moved = np.sqrt(np.mean(np.sum(delta**2, axis=2), axis=1))  # RMS distance per sample, metres
    relative = np.linalg.norm(delta, axis=(1, 2)) / np.linalg.norm(db.trajectories, axis=(1, 2))
    status = {n["index"]: n["status"] for n in notes}
    labels = db.labels()
    atoms = tuple(
        AtomChange(
            i,
            labels[i],
            float(moved[i]),
            float(relative[i]),
            "frozen"
            if i in settings.frozen
            else status.get(
                i,
                "refined" if moved[i] > 0 else ("unused" if not learned.used_[i] else "unchanged"),
            ),
        )
        for i in range(db.n_bases)
    )
    held_fields: dict = {}
    if len(held):
        before, after = (
            _errors(db.matrix, held, settings.lam),
            _errors(refined.matrix, held, settings.lam),
        )
        held_fields = {
            "held_out_error_before": float(np.mean(before)),
            "held_out_error_after": float(np.mean(after)),
            "held_out": tuple(
                {"path": str(p), "error_before": b, "error_after": a}
                for (p, _), b, a in zip(held_out, before, after, strict=True)
            ),
        }
    return RefineReport(
        demonstrations=len(ys),
        objective=list(learned.objective_),
        training_error_before=float(np.mean(_errors(db.matrix, ys, settings.lam))),
        training_error_after=float(np.mean(_errors(refined.matrix, ys, settings.lam))),
        atoms_moved=int(np.count_nonzero(moved > 0)),
        max_atom_moved_rms_m=float(moved.max()),
        atoms_projected=sum(a.status == "projected" for a in atoms),
        atoms_kept_unreachable=sum(a.status == "kept" for a in atoms),
        atoms=atoms,
        **held_fields,
    )
