"""PNG figures: the database's family and a selection (like the paper's Fig. 4)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")  # files only: never needs a display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dictionary import MovementDatabase, write_atomic  # noqa: E402

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pipeline._batch_tables import BatchRow
    from pipeline._refine import RefineReport
    from pipeline._select import LambdaPathRow, SelectionRecord


def _save(fig, path: Path) -> Path:
    path = Path(path)
    write_atomic(
        path, lambda handle: fig.savefig(handle, format="png", dpi=110, bbox_inches="tight")
    )
    plt.close(fig)
    return path


def _axes3d(fig, position, title: str):
    ax = fig.add_subplot(*position, projection="3d")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (cm)", fontsize=7)
    ax.set_ylabel("y (cm)", fontsize=7)
    ax.set_zlabel("z (cm)", fontsize=7)
    ax.tick_params(labelsize=6)
    return ax


def plot_database(db: MovementDatabase, path: Path) -> Path:
    """One small 3-D panel per group of the family (for spirals, each size and length), members
    overlaid."""
    stored = db.metadata.get("params")
    params = stored if isinstance(stored, list) else []
    groups: dict[str, list[int]] = {}
    for i in range(db.n_bases):
        p = params[i] if i < len(params) and isinstance(params[i], dict) else {}
        groups.setdefault(str(p.get("group", "all movements")), []).append(i)
    cols = min(len(groups), 3)
    rows = int(np.ceil(len(groups) / cols))
    fig = plt.figure(figsize=(3.4 * cols, 3.0 * rows))
    colors = plt.cm.viridis(np.linspace(0, 1, max(len(g) for g in groups.values())))
    for n, (title, members) in enumerate(groups.items()):
        ax = _axes3d(fig, (rows, cols, n + 1), title)
        for c, i in zip(colors, members, strict=False):
            t = db.trajectories[i] * 100
            ax.plot(t[:, 0], t[:, 1], t[:, 2], color=c, lw=0.8)
    kind = db.metadata.get("family_kind", "spiral")
    fig.suptitle(f"movement database: {db.n_bases} {kind} movements x {db.n_samples} samples")
    return _save(fig, path)


def plot_selection(selection: SelectionRecord, db: MovementDatabase, path: Path) -> Path:
    """Demonstration and reconstruction; the kept bases at their weights; the weights of x*."""
    demo = np.asarray(selection["demonstration"]) * 100
    recon = np.asarray(selection["reconstruction"]) * 100
    fig = plt.figure(figsize=(13, 4.2))
    ax = _axes3d(
        fig,
        (1, 3, 1),
        f"demonstration and reconstruction (error {selection['relative_error']:.1%})",
    )
    ax.plot(*demo.T, color="tab:orange", lw=1.4, label="demonstration")
    ax.plot(*recon.T, color="tab:blue", lw=1.0, label="reconstruction D x*")
    ax.legend(fontsize=7)
    ax = _axes3d(fig, (1, 3, 2), f"the {len(selection['selected'])} kept bases, at their weights")
    labels = db.labels()
    for i, w in zip(selection["selected"], selection["weights"], strict=True):
        t = db.trajectories[i] * w * 100
        ax.plot(*t.T, lw=1.0, label=f"{labels[i]}  w={w:+.2f}")
    ax.legend(fontsize=6)
    ax = fig.add_subplot(1, 3, 3)
    x = np.asarray(selection["x_star"])
    ax.bar(
        np.arange(len(x)),
        x,
        color=["tab:red" if i in selection["selected"] else "tab:gray" for i in range(len(x))],
    )
    ax.set_xlabel("basis", fontsize=8)
    ax.set_ylabel("x*", fontsize=8)
    ax.set_title(
        f"lasso weights, lambda={selection['lambda']:g}: {selection['nnz']} non-zero", fontsize=9
    )
    return _save(fig, path)


def plot_lambda_path(path_rows: list[LambdaPathRow], lam: float, path: Path) -> Path:
    """Support size and reconstruction error against lambda, the chosen lambda marked."""
    lambdas = np.array([r["lambda"] for r in path_rows])
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.5, 5.2), sharex=True)
    top.step(lambdas, [r["nnz"] for r in path_rows], where="mid", color="tab:blue")
    top.axhline(10, color="0.7", lw=0.8, ls=":")
    top.set_ylabel("non-zero weights")
    bottom.plot(lambdas, [100 * r["relative_error"] for r in path_rows], label="all of x*")
    bottom.plot(lambdas, [100 * r["relative_error_topk"] for r in path_rows], label="top k kept")
    bottom.set_ylabel("reconstruction error (%)")
    bottom.set_xlabel("lambda (squared metres per unit weight)")
    bottom.set_xscale("log")
    bottom.legend(fontsize=8)
    for ax in (top, bottom):
        ax.axvline(lam, color="tab:red", lw=1.0)
        ax.grid(alpha=0.3)
    top.set_title(f"lasso path; red: lambda = {lam:g}", fontsize=10)
    return _save(fig, path)


def plot_refinement(
    before: MovementDatabase,
    after: MovementDatabase,
    report: RefineReport,
    path: Path,
    n_atoms: int = 4,
) -> Path:
    """The learning curve, and the atoms that moved most, before (dashed) and after."""
    fig = plt.figure(figsize=(12, 4.2))
    curve = fig.add_subplot(1, 1 + n_atoms, 1)
    curve.plot(range(len(report.objective)), report.objective, marker="o", ms=3)
    curve.set_xlabel("pass over the demonstrations", fontsize=8)
    curve.set_ylabel("sum of lasso objectives", fontsize=8)
    curve.set_title("learning curve", fontsize=9)
    curve.tick_params(labelsize=7)
    moved = sorted(report.atoms, key=lambda a: -a.moved_rms_m)[:n_atoms]
    for k, atom in enumerate(moved):
        i = atom.index
        ax = _axes3d(
            fig, (1, 1 + n_atoms, 2 + k), f"{atom.label}\nmoved {atom.moved_rms_m * 1e3:.1f} mm rms"
        )
        old, new = before.trajectories[i] * 100, after.trajectories[i] * 100
        ax.plot(*old.T, color="0.55", ls="--", lw=1, label="stored")
        ax.plot(*new.T, color="tab:blue", lw=1.2, label="refined")
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
    return _save(fig, path)


def plot_batch(rows: Sequence[BatchRow], n_bases: int, path: Path) -> Path:
    """A dataset at a glance: reconstruction errors, support sizes, and how often each basis is
    kept."""
    ok = [r for r in rows if r.ok]
    fig, (errors, sizes, bases) = plt.subplots(1, 3, figsize=(13, 3.6))
    errors.hist(
        [100 * (r.relative_error or 0.0) for r in ok],
        bins=20,
        color="tab:blue",
        alpha=0.8,
        label="all of x*",
    )
    errors.hist(
        [100 * (r.relative_error_topk or 0.0) for r in ok],
        bins=20,
        color="tab:orange",
        alpha=0.6,
        label="top k kept",
    )
    errors.set_xlabel("reconstruction error (%)")
    errors.set_ylabel("recordings")
    errors.legend(fontsize=8)
    nnz = [r.nnz or 0 for r in ok]
    sizes.hist(nnz, bins=np.arange(0, max(nnz, default=1) + 2) - 0.5, color="tab:green")
    sizes.axvline(9.5, color="0.6", ls=":", lw=1)
    sizes.set_xlabel("non-zero weights")
    counts = np.bincount([i for r in ok for i in r.selected or []], minlength=n_bases)
    bases.bar(np.arange(n_bases), counts, width=1.0, color="tab:purple")
    bases.set_xlabel("basis")
    bases.set_ylabel("times kept")
    fig.suptitle(f"{len(ok)} of {len(rows)} recordings selected", fontsize=10)
    return _save(fig, path)
