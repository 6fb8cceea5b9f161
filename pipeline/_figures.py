"""The paper's figures, regenerated: Fig. 4 (selection and modulation), Fig. 6 (learning), Fig. 7
(interfaces).

Every plotted number also goes into ``figures.json``. The studies behind
Fig. 6 and 7 are model-operator studies (``pipeline study --operator
model:SEED``), one per operator seed, each following the target
``modulated:SEED`` on the first sample's selection; real participants'
study folders can be overlaid.

Three model studies run per seed: the spiral interface with the operator
who watches the preview (``model``), with the blind (1+1)-ES
(``model-blind``), and the direct interface. Each curve is the mean across
operators of their own block means with a 95 % CI band, and each
interface's oracle (the best any controller could do) is drawn dashed.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from dictionary import MovementDatabase, SelectionFile, Selector
from ingest import IngestOptions, ingest_file
from pipeline._command_options import FIGURES_OPTIONS
from pipeline._database import resolve_database
from pipeline._demo import SAMPLE_OPTIONS, samples_dir
from pipeline._plots import _axes3d, _save, plt
from pipeline._select import select_demonstration, selection_record, write_json
from pipeline._stats import (
    BLOCK,
    MeanCI,
    MedianCI,
    StudySummary,
    by_person,
    median_ci,
    paired_ratio,
    scored,
    summarize_rows,
)
from pipeline._study import StudySettings, TrialRow, run_study, summarize
from playback import FAIR_ORACLE, Mapping, trial_kind

SAMPLES = ("spiral_a", "spiral_b", "spiral_c")
STOP_GRACE_S = 1.5  # after Ctrl-C or SIGTERM, how long workers get to stop before they are killed


def _selections(
    out: Path, db: MovementDatabase, db_path: Path, paper: bool = False
) -> dict[str, Path]:
    """Each shipped sample ingested and selected (the paper's three demonstrations) on ``db`` (read
    from ``db_path``), by the defaults or, with ``paper``, by the paper's rules."""
    selector = Selector.paper() if paper else Selector()
    found = {}
    for sample in SAMPLES:
        options = IngestOptions(**SAMPLE_OPTIONS, n_samples=db.n_samples, duration_s=db.duration_s)
        demo = ingest_file(samples_dir() / f"{sample}.csv", options, db.trajectories)
        record = selection_record(select_demonstration(demo, db, selector), demo, db, db_path, None)
        found[sample] = write_json(out / "selections" / f"{sample}.json", record)
    return found


def _modulated(selection: SelectionFile, db, extreme: float = 1.0) -> list[np.ndarray]:
    """y~ with each stick axis at +-extreme in turn (the paper's Fig. 4 (C), (F), (I))."""
    x = selection.x_star.copy()
    if not selection.keeps_rest:
        # a refit rule's interface is its k bases at their refit weights, nothing else
        x = np.zeros_like(x)
        x[list(selection.selected)] = selection.weights
    gains = Mapping().gains(len(selection.selected))
    paths = []
    for axis in range(min(4, len(selection.selected))):
        for sign in (-1.0, 1.0):
            xt = x.copy()
            i = selection.selected[axis]
            xt[i] = x[i] + sign * extreme * gains[axis] * abs(x[i])
            paths.append(np.tensordot(xt, db.trajectories, axes=1))
    return paths


def _fig4_axes(fig, position, title: str):
    """A 3-D panel with few, readable ticks (three panels a row must not crowd each other's
    labels)."""
    ax = _axes3d(fig, position, title)
    ax.tick_params(labelsize=7, pad=0)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(plt.MaxNLocator(4))
    return ax


class Fig4Sample(TypedDict):
    """One sample's row of Fig. 4: its selection and how far its sticks move the spiral."""

    selected: list[int]
    weights: list[float]
    nnz: int
    relative_error: float
    relative_error_topk: float
    modulated_extent_m: list[float]


class SeedLearning(TypedDict):
    """One model operator's learning: its last five trials against its first five, trial 1, the
    oracle."""

    last5_over_first5: float
    last5_over_trial1: float
    last5_minus_oracle: float
    oracle: float


class VariantLearning(TypedDict):
    """One model study's learning across its operators, each ratio a median with its CI."""

    per_seed: list[SeedLearning]
    last5_over_first5: MedianCI
    last5_over_trial1: MedianCI
    last5_minus_oracle: MedianCI
    seeds_halving: int


class Fig6Curve(TypedDict):
    """One model study's curve in Fig. 6: per block of five, the mean with its CI across
    operators."""

    trials: list[list[int]]
    mean: list[float]
    ci95_low: list[float]
    ci95_high: list[float]
    sd: list[float]
    oracle_error_rms_relative: MeanCI | None


class Fig7Trial(TypedDict):
    """A trial drawn in Fig. 7."""

    error_rms_relative: float
    error_shape_m: float
    oracle_error_rms_relative: float | None


class FiguresSummary(TypedDict):
    """The headline numbers of figures.json, across operators of their own means."""

    spiral_first5: float
    spiral_last5: float
    spiral_last_over_first: float
    spiral_blind_first5: float
    spiral_blind_last5: float
    direct_first5: float
    direct_last5: float
    direct_over_spiral_last5: float
    direct_over_spiral_last5_ci95: list[float] | None
    direct_over_spiral_blind_last5: float
    direct_over_spiral_blind_last5_ci95: list[float] | None
    spiral_oracle: float | None
    direct_oracle_worst: float
    fair: bool
    method: str


class FiguresNumbers(TypedDict):
    """figures.json: every plotted number. ``fig6`` holds ``operators``, ``method``, a
    :class:`Fig6Curve` per model study by its name, ``participants`` (when given) and ``summary``
    (the models' :class:`~pipeline._stats.StudySummary`)."""

    fig4: dict[str, Fig4Sample]
    fig6: dict[str, Any]  # fixed keys and one curve per study (see above)
    fig7: dict[str, Fig7Trial]
    learning: dict[str, VariantLearning]
    summary: FiguresSummary
    files: dict[str, str]


def figure4(selections: dict[str, Path], db: MovementDatabase, path: Path) -> dict[str, Fig4Sample]:
    fig = plt.figure(figsize=(14, 4.4 * len(selections)))
    numbers: dict[str, Fig4Sample] = {}
    for row, (sample, path_in) in enumerate(selections.items()):
        selection = SelectionFile.load(path_in)
        record = selection.record
        demo, recon = selection.demonstration, np.asarray(record["reconstruction"])
        ax = _fig4_axes(
            fig,
            (len(selections), 3, 3 * row + 1),
            f"{sample}: demonstration and reconstruction ({record['relative_error']:.1%})",
        )
        ax.plot(*(demo * 100).T, color=COLORS["target"], lw=1.4, label="demonstration")
        ax.plot(*(recon * 100).T, color=COLORS["spiral"], lw=1.0, label="D x*")
        ax.legend(fontsize=7, loc="upper left")
        ax = _fig4_axes(
            fig, (len(selections), 3, 3 * row + 2), f"the {len(record['selected'])} kept bases"
        )
        for i, w in zip(record["selected"], record["weights"], strict=True):
            ax.plot(*(w * db.trajectories[i] * 100).T, lw=1.0, label=f"#{i} x {w:+.2f}")
        ax.legend(fontsize=7, loc="upper left")
        ax = _fig4_axes(
            fig, (len(selections), 3, 3 * row + 3), "modulated: each stick at its extremes"
        )
        modulated = _modulated(selection, db)
        for k, m in enumerate(modulated):
            ax.plot(
                *(m * 100).T,
                color="tab:green",
                lw=0.7,
                alpha=0.8,
                label="y~, one stick at -1 or +1" if k == 0 else None,
            )
        ax.plot(*(recon * 100).T, color=COLORS["spiral"], lw=1.2, label="D x* (sticks centred)")
        ax.legend(fontsize=7, loc="upper left")
        numbers[sample] = {
            "selected": record["selected"],
            "weights": record["weights"],
            "nnz": record["nnz"],
            "relative_error": record["relative_error"],
            "relative_error_topk": record["relative_error_topk"],
            "modulated_extent_m": [float(np.ptp(m, axis=0).max()) for m in modulated],
        }
    fig.suptitle(
        "Fig. 4: demonstrated and reconstructed spirals, kept bases, modulated spirals (cm)"
    )
    _save(fig, path)
    return numbers


def _study(args: tuple) -> list[TrialRow]:
    settings, folder, database = args
    try:
        return run_study(settings, Path(folder), database=database, rrd=False).trials
    except KeyboardInterrupt:
        import multiprocessing
        import os

        if multiprocessing.parent_process() is not None:
            # A worker stopped by SIGTERM (stop_workers) ends here, its study's trials saved and
            # temporary files gone: the pool would otherwise swallow the signal and take the next
            # job.
            os._exit(143)
        raise


# The model studies behind Fig. 6 and 7: (name, interface, operator kind). One colour per name, in
# every figure.
VARIANTS = (
    ("spiral", "spiral", "model"),
    ("spiral-blind", "spiral", "model-blind"),
    ("direct", "direct", "model"),
)
COLORS = {"spiral": "#1f77b4", "spiral-blind": "#17becf", "direct": "#d62728", "target": "#ff7f0e"}
# other interfaces: each picks one by its name (see _color)
EXTRA_COLORS = ("#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22")
LABELS = {
    "spiral": "proposed (spiral), watching the preview",
    "spiral-blind": "proposed (spiral), blind (1+1)-ES",
    "direct": "direct",
}


def variants(interfaces: Sequence[str] = ()) -> tuple[tuple[str, str, str], ...]:
    """The paper's three model studies, then one per other registered interface asked for (the model
    operator)."""
    return VARIANTS + tuple(
        (name, name, "model")
        for name in dict.fromkeys(interfaces)
        if name not in {v[0] for v in VARIANTS}
    )


def _color(name: str) -> str:
    """A variant's colour: the paper's three fixed, another interface's picked by its name (the same
    each run)."""
    return COLORS.get(name) or EXTRA_COLORS[zlib.crc32(name.encode()) % len(EXTRA_COLORS)]


def _label(name: str) -> str:
    return LABELS.get(name, name)


def run_operator_studies(
    selection: Path,
    out: Path,
    operators: int,
    trials: int,
    database: Path | None,
    workers: int = 2,
    progress: Callable[[], None] = lambda: None,
    interfaces: Sequence[str] = (),
) -> dict[str, list[list[TrialRow]]]:
    """Per operator seed: a spiral study with the preview operator and with the blind one, a direct
    study, and one on each other interface named (see ``variants``)."""
    chosen = variants(interfaces)
    jobs = [
        (
            StudySettings(
                selection=str(selection),
                interface=interface,
                operator=f"{kind}:{seed}",
                target=f"modulated:{seed}",
                trials=trials,
                participant=f"model-{seed}",
            ),
            str(out / name / f"operator-{seed}"),
            database,
        )
        for name, interface, kind in chosen
        for seed in range(operators)
    ]
    results: list[list[TrialRow]] = []
    if workers <= 1:
        for job in jobs:
            results.append(_study(job))
            progress()
    else:  # studies are independent; fork so workers inherit the imported toolkit
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("fork")) as pool:
            try:
                for rows in pool.map(_study, jobs):
                    results.append(rows)
                    progress()
            except KeyboardInterrupt:
                stop_workers(pool)
                raise
    return {
        name: results[i * operators : (i + 1) * operators] for i, (name, _, _) in enumerate(chosen)
    }


def stop_workers(pool: ProcessPoolExecutor, grace_s: float = STOP_GRACE_S) -> None:
    """Ctrl-C or SIGTERM: what has not started will not, and the workers stop now, not after their
    queue.

    Each worker was forked with the CLI's SIGTERM handler, so it stops as the command does (its
    study keeps the trials it finished, its temporary files go); one still running after ``grace_s``
    is killed."""
    import time

    # 3.14 has terminate_workers()
    processes = list((getattr(pool, "_processes", None) or {}).values())
    # (which forgets the processes: they are taken first)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    end = time.monotonic() + grace_s
    for process in processes:
        process.join(max(end - time.monotonic(), 0.0))
        if process.is_alive():
            process.kill()


def _as_participants(studies: dict[str, list[list[TrialRow]]]) -> list[TrialRow]:
    """Every model study's rows, each seed a participant and each variant an interface of its
    own."""
    return [
        {**r, "interface": name} for name, runs in studies.items() for rows in runs for r in rows
    ]


def learning(studies: dict[str, list[list[TrialRow]]]) -> dict[str, VariantLearning]:
    """Per variant and seed: last five over first five, over trial 1, and the excess over the
    oracle; CIs."""
    out: dict[str, VariantLearning] = {}
    for name, runs in studies.items():
        per_seed: list[SeedLearning] = []
        for rows in runs:
            counted = scored(rows)
            errors = np.array([r["error_rms_relative"] for r in counted])
            oracle = float(counted[0]["oracle_error_rms_relative"]) if counted else float("nan")
            per_seed.append(
                {
                    "last5_over_first5": float(
                        errors[-BLOCK:].mean() / max(errors[:BLOCK].mean(), 1e-12)
                    ),
                    "last5_over_trial1": float(errors[-BLOCK:].mean() / max(errors[0], 1e-12)),
                    "last5_minus_oracle": float(errors[-BLOCK:].mean() - oracle),
                    "oracle": oracle,
                }
            )
        out[name] = {
            "per_seed": per_seed,
            "last5_over_first5": median_ci([s["last5_over_first5"] for s in per_seed]),
            "last5_over_trial1": median_ci([s["last5_over_trial1"] for s in per_seed]),
            "last5_minus_oracle": median_ci([s["last5_minus_oracle"] for s in per_seed]),
            "seeds_halving": sum(s["last5_over_first5"] <= 0.5 for s in per_seed),
        }
    return out


def _percent_axis(ax) -> None:
    """A log error axis labelled in percent (1 %, 2 %, 5 %, ...), not in powers of ten."""
    from matplotlib.ticker import FuncFormatter, LogLocator

    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_minor_locator(LogLocator(base=10, subs=()))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{100 * v:.3g} %"))
    ax.tick_params(labelsize=9)


def _oracles(ax, oracles: dict[str, MeanCI | None]) -> None:
    """Each oracle dashed; one below the data's range sits on the axis' floor, its value written
    beside it."""
    bottom, top = ax.get_ylim()
    bottom = bottom / 3.0  # room under the data for the oracles that lie below it
    floor = bottom * 1.2
    below = 0
    for k, (name, oracle) in enumerate(oracles.items()):
        value = oracle["mean"] if oracle is not None else None
        if value is None or not np.isfinite(value):  # an interface with no oracle
            continue
        ax.axhline(max(value, floor), color=_color(name), ls="--", lw=1.0, dashes=(4, 2 + 2 * k))
        if value < floor:
            text = f"< {100 * floor:.2g} %" if value < 1e-4 else f"{100 * value:.2g} %"
            ax.annotate(
                f"{name} oracle {text}",
                (0.0, floor),
                xycoords=("axes fraction", "data"),
                xytext=(4, 3 + 10 * below),
                textcoords="offset points",
                ha="left",
                fontsize=7,
                color=_color(name),
            )
            below += 1
    ax.set_ylim(bottom, top)


def figure6(
    studies: dict[str, list[list[TrialRow]]],
    models: StudySummary,
    participants: list[Path],
    path: Path,
) -> dict[str, Any]:
    """Error over trials: each variant's mean across operators with a 95 % CI band, its oracle
    dashed. The numbers are figures.json's ``fig6`` (see :class:`FiguresNumbers`); ``models`` is
    the studies' summary."""
    numbers: dict[str, Any] = {"operators": len(studies["spiral"]), "method": models["method"]}
    curves: dict[str, Fig6Curve] = {}
    fig, ax = plt.subplots(figsize=(9, 4.6))
    for name in studies:
        info = models["interfaces"][name]
        centres = [np.mean(b["trials"]) for b in info["blocks"]]
        means = [b["mean"] for b in info["blocks"]]
        low = [b["ci95"][0] if b["ci95"] else b["mean"] for b in info["blocks"]]
        high = [b["ci95"][1] if b["ci95"] else b["mean"] for b in info["blocks"]]
        ax.plot(
            centres,
            means,
            marker="o",
            color=_color(name),
            label=f"{_label(name)}: {info['participants']} model operators",
        )
        ax.fill_between(centres, np.maximum(low, 1e-4), high, color=_color(name), alpha=0.18, lw=0)
        oracle = info["oracle_error_rms_relative"]
        curve: Fig6Curve = {
            "trials": [b["trials"] for b in info["blocks"]],
            "mean": means,
            "ci95_low": low,
            "ci95_high": high,
            "sd": [b["sd"] for b in info["blocks"]],
            "oracle_error_rms_relative": oracle,
        }
        curves[name] = numbers[name] = curve
    if participants:
        people = summarize(participants)
        numbers["participants"] = people
        for interface, info in people["interfaces"].items():
            centres = [np.mean(b["trials"]) for b in info["blocks"]]
            ax.errorbar(
                centres,
                [b["mean"] for b in info["blocks"]],
                yerr=[
                    [b["mean"] - (b["ci95"] or [b["mean"]] * 2)[0] for b in info["blocks"]],
                    [(b["ci95"] or [b["mean"]] * 2)[1] - b["mean"] for b in info["blocks"]],
                ],
                marker="s",
                ls=":",
                capsize=3,
                color=COLORS.get(interface, "black"),
                label=f"{interface}: {info['participants']} participant(s), 95 % CI",
            )
    ax.set_xlabel("trial", fontsize=10)
    ax.set_ylabel("error (rms, relative to the target's size)", fontsize=10)
    _percent_axis(ax)
    _oracles(ax, {name: curves[name]["oracle_error_rms_relative"] for name in studies})
    ax.plot([], [], color="grey", ls="--", lw=1.0, label="oracle: the best the interface allows")
    ax.set_title(
        "Fig. 6: error over trials, mean per five trials, 95 % CI across operators", fontsize=10
    )
    # beside the data
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    _save(fig, path)
    numbers["summary"] = models
    return numbers


def figure7(
    studies: dict[str, list[list[TrialRow]]], out: Path, path: Path
) -> dict[str, Fig7Trial]:
    import json

    fig = plt.figure(figsize=(10, 4.2 * len(studies)))
    numbers: dict[str, Fig7Trial] = {}
    for row, name in enumerate(studies):
        folder = out / name / "operator-0"
        target = np.asarray(json.loads((folder / "target.json").read_text())["path"])
        rows = scored(studies[name][0])
        for col, index in enumerate((0, len(rows) - 1)):
            executed = _executed(folder, rows[index])
            ax = _axes3d(
                fig,
                (len(studies), 2, 2 * row + col + 1),
                f"{_label(name)}, trial {rows[index]['trial']}: "
                f"{rows[index]['error_rms_relative']:.1%}",
            )
            ax.tick_params(labelsize=8)
            for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
                axis.set_major_locator(plt.MaxNLocator(4))
            ax.plot(*(target * 100).T, color=COLORS["target"], lw=1.6, label="target")
            ax.plot(*(executed * 100).T, color=_color(name), lw=1.0, label="executed")
            ax.legend(fontsize=8, loc="upper left")
            numbers[f"{name}_trial_{rows[index]['trial']}"] = {
                "error_rms_relative": rows[index]["error_rms_relative"],
                "error_shape_m": rows[index]["error_shape_m"],
                "oracle_error_rms_relative": rows[index]["oracle_error_rms_relative"],
            }
    fig.suptitle(
        "Fig. 7: target and executed hand paths, first and last trial, the same model operator (cm)"
    )
    _save(fig, path)
    return numbers


def _executed(folder: Path, row: TrialRow) -> np.ndarray:
    """A trial's executed hand path, read back from its session MCAP (the measured path of its
    movement)."""
    mcap = folder / f"session-{row['session']}.mcap"
    if trial_kind(row["interface"]) == "track":  # the hand during the trial's window
        return _window(mcap, row)
    from pipeline._review import hand_paths

    # the movement that ended when the trial did (a resumed session starts later)
    paths = hand_paths(mcap)
    end = _epoch_s(mcap) + row["end_s"]
    return min(paths, key=lambda p: abs(p[0] - end))[1]


def _epoch_s(mcap: Path) -> float:
    """What a session adds to its own times in the file (a live session: the wall clock at its
    start)."""
    import json

    from mcap.reader import make_reader

    with open(mcap, "rb") as handle:
        meta = {m.name: m.metadata for m in make_reader(handle).iter_metadata()}
    return float(json.loads(meta.get("settings", {}).get("epoch_s", "0")))


def _window(mcap: Path, row: TrialRow) -> np.ndarray:
    """The hand during a direct trial's window, by forward kinematics of the session's joint
    states."""
    from mcap_ros2.reader import read_ros2_messages

    from pipeline._review import session_robot
    from playback import HandChain

    robot = session_robot(mcap)
    chain = HandChain(robot)
    states = list(read_ros2_messages(str(mcap), topics=["/joint_states"]))
    t = np.array([m.log_time_ns * 1e-9 for m in states]) - _epoch_s(mcap)
    q = np.array([m.ros_msg.position for m in states])[:, robot.chain_indices]
    inside = (t >= row["start_s"] - 1e-6) & (t <= row["end_s"] + 1e-6)
    return chain.forward(q[inside]) - chain.home()


def make_figures(
    out: Path,
    *,
    operators: int = FIGURES_OPTIONS.default("operators"),
    trials: int = FIGURES_OPTIONS.default("trials"),
    participants: Sequence[Path] = (),
    database: Path | None = None,
    workers: int = FIGURES_OPTIONS.default("workers"),
    progress=lambda: None,
    paper: bool = False,
    interfaces: Sequence[str] = (),
) -> FiguresNumbers:
    """Fig. 4, 6 and 7 as PNGs in ``out``, and figures.json with every plotted number.

    Parameters
    ----------
    out : Path
        The folder for the figures, figures.json and the model studies.
    operators, trials, workers : int
        Model operators (seeds), trials per study, studies run at once.
    participants : sequence of Path
        Real participants' study folders, overlaid on Fig. 6.
    database : Path, optional
        Default: the default database (the paper's with ``paper``), built and cached.
    progress : callable
        Called once per finished study.
    paper : bool
        The paper's rules (its tilt family's database, the four largest |x*|), as the paper drew
        them.
    interfaces : sequence of str
        Other registered interfaces to study with the model operator and draw beside the paper's.

    Returns
    -------
    FiguresNumbers
        What figures.json holds: every plotted number, the headline summary, the files.
    """
    out = Path(out)
    db, db_path = resolve_database(
        database, paper=paper
    )  # read once, for Fig. 4 and its selections
    selections = _selections(out, db, db_path, paper)
    fig4 = figure4(selections, db, out / "fig4.png")
    studies = run_operator_studies(
        selections["spiral_a"],
        out / "studies",
        operators,
        trials,
        database,
        workers,
        progress,
        interfaces,
    )
    models = summarize_rows(_as_participants(studies))
    fig6 = figure6(studies, models, list(participants), out / "fig6.png")
    fig7 = figure7(studies, out / "studies", out / "fig7.png")
    learned = learning(studies)
    numbers: FiguresNumbers = {
        "fig4": fig4,
        "fig6": fig6,
        "fig7": fig7,
        "learning": learned,
        "summary": _summary(studies, models, learned),
        "files": {name: str(out / f"{name}.png") for name in ("fig4", "fig6", "fig7")},
    }
    numbers = _nan_as_null(numbers)  # an interface with no oracle: its oracle numbers are null
    write_json(out / "figures.json", numbers)
    return numbers


def _summary(
    studies: dict[str, list[list[TrialRow]]],
    models: StudySummary,
    learned: dict[str, VariantLearning],
) -> FiguresSummary:
    """The headline numbers: the models' first and last five, and direct over spiral per
    operator."""
    spiral, direct = models["interfaces"]["spiral"], models["interfaces"]["direct"]
    people = by_person(_as_participants(studies))
    per_seed = paired_ratio(people, "direct", "spiral", lambda n: n["last5_mean"])
    blind = paired_ratio(people, "direct", "spiral-blind", lambda n: n["last5_mean"])
    assert per_seed is not None and blind is not None
    direct_oracle = max(s[0]["oracle_error_rms_relative"] for s in studies["direct"])
    spiral_oracle = spiral["oracle_error_rms_relative"]
    return {
        "spiral_first5": spiral["first5_mean"],
        "spiral_last5": spiral["last5_mean"],
        "spiral_last_over_first": learned["spiral"]["last5_over_first5"]["median"],
        "spiral_blind_first5": models["interfaces"]["spiral-blind"]["first5_mean"],
        "spiral_blind_last5": models["interfaces"]["spiral-blind"]["last5_mean"],
        "direct_first5": direct["first5_mean"],
        "direct_last5": direct["last5_mean"],
        "direct_over_spiral_last5": per_seed["median"],
        "direct_over_spiral_last5_ci95": per_seed["ci95"],
        "direct_over_spiral_blind_last5": blind["median"],
        "direct_over_spiral_blind_last5_ci95": blind["ci95"],
        "spiral_oracle": spiral_oracle["mean"] if spiral_oracle else None,
        "direct_oracle_worst": direct_oracle,
        "fair": direct_oracle <= FAIR_ORACLE,
        "method": "each number across operators of their own means; ratios are medians of "
        "per-operator ratios",
    }


def _nan_as_null(value):
    """The same numbers with every NaN as None (JSON's null), in dicts and lists at any depth."""
    if isinstance(value, dict):
        return {k: _nan_as_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_nan_as_null(v) for v in value]
    if isinstance(value, float) and value != value:
        return None
    return value
