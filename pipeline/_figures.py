"""The paper's figures, regenerated: Fig. 4 (selection and modulation), Fig. 6 (learning), Fig. 7 (interfaces).

Every plotted number also goes into ``figures.json``. The studies behind
Fig. 6 and 7 are model-operator studies (``pipeline study --operator
model:SEED``), one per operator seed, each following the target
``modulated:SEED`` on the first sample's selection; real participants'
study folders can be overlaid.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from dictionary import SparseSelector
from ingest import IngestOptions, ingest_file
from pipeline._database import resolve_database
from pipeline._demo import SAMPLE_OPTIONS, samples_dir
from pipeline._plots import _axes3d, _save, plt
from pipeline._select import select_demonstration, selection_record, write_json
from pipeline._study import StudySettings, run_study, summarize
from playback import Mapping

SAMPLES = ("spiral_a", "spiral_b", "spiral_c")
BLOCK = 5


def _selections(out: Path, database: Path | None) -> dict[str, Path]:
    """Each shipped sample ingested and selected (the paper's three demonstrations)."""
    db, db_path = resolve_database(database)
    found = {}
    for sample in SAMPLES:
        options = IngestOptions(**SAMPLE_OPTIONS, n_samples=db.n_samples, duration_s=db.duration_s)
        demo = ingest_file(samples_dir() / f"{sample}.csv", options, db.trajectories)
        record = selection_record(select_demonstration(demo, db, SparseSelector()), demo, db, db_path, None)
        found[sample] = write_json(out / "selections" / f"{sample}.json", record)
    return found


def _modulated(record: dict, db, extreme: float = 1.0) -> list[np.ndarray]:
    """y~ with each stick axis at +-extreme in turn (the paper's Fig. 4 (C), (F), (I))."""
    x = np.asarray(record["x_star"], dtype=float)
    gains = Mapping().gains(len(record["selected"]))
    paths = []
    for axis in range(min(4, len(record["selected"]))):
        for sign in (-1.0, 1.0):
            xt = x.copy()
            i = record["selected"][axis]
            xt[i] = x[i] + sign * extreme * gains[axis] * abs(x[i])
            paths.append(np.tensordot(xt, db.trajectories, axes=1))
    return paths


def figure4(selections: dict[str, Path], database: Path | None, path: Path) -> dict:
    import json

    db, _ = resolve_database(database)
    fig = plt.figure(figsize=(13, 4.0 * len(selections)))
    numbers = {}
    for row, (sample, selection) in enumerate(selections.items()):
        record = json.loads(Path(selection).read_text())
        demo, recon = np.asarray(record["demonstration"]), np.asarray(record["reconstruction"])
        ax = _axes3d(fig, (len(selections), 3, 3 * row + 1), f"{sample}: demonstration and reconstruction "
                                                              f"({record['relative_error']:.1%})")
        ax.plot(*(demo * 100).T, color="tab:orange", lw=1.4, label="demonstration")
        ax.plot(*(recon * 100).T, color="tab:blue", lw=1.0, label="D x*")
        ax.legend(fontsize=7)
        ax = _axes3d(fig, (len(selections), 3, 3 * row + 2), f"the {len(record['selected'])} kept bases")
        for i, w in zip(record["selected"], record["weights"], strict=True):
            ax.plot(*(w * db.trajectories[i] * 100).T, lw=1.0, label=f"#{i} x {w:+.2f}")
        ax.legend(fontsize=6)
        ax = _axes3d(fig, (len(selections), 3, 3 * row + 3), "modulated: each stick at its extremes")
        modulated = _modulated(record, db)
        for m in modulated:
            ax.plot(*(m * 100).T, color="tab:green", lw=0.7, alpha=0.8)
        ax.plot(*(recon * 100).T, color="tab:blue", lw=1.2)
        numbers[sample] = {"selected": record["selected"], "weights": record["weights"], "nnz": record["nnz"],
                           "relative_error": record["relative_error"],
                           "relative_error_topk": record["relative_error_topk"],
                           "modulated_extent_m": [float(np.ptp(m, axis=0).max()) for m in modulated]}
    fig.suptitle("Fig. 4: demonstrated and reconstructed spirals, kept bases, modulated spirals (cm)")
    _save(fig, path)
    return numbers


def _study(args: tuple) -> list[dict]:
    settings, folder, database = args
    return run_study(settings, Path(folder), database=database, rrd=False).trials


def run_operator_studies(selection: Path, out: Path, operators: int, trials: int, database: Path | None,
                         workers: int = 2, progress: Callable[[], None] = lambda: None) -> dict[str, list]:
    """One spiral and one direct model study per operator seed; returns each interface's trial rows."""
    jobs = [(StudySettings(selection=str(selection), interface=interface, operator=f"model:{seed}",
                           target=f"modulated:{seed}", trials=trials, participant=f"model-{seed}"),
             str(out / interface / f"operator-{seed}"), database)
            for interface in ("spiral", "direct") for seed in range(operators)]
    results: list[list[dict]] = []
    if workers <= 1:
        for job in jobs:
            results.append(_study(job))
            progress()
    else:  # studies are independent; fork so workers inherit the imported toolkit
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("fork")) as pool:
            for rows in pool.map(_study, jobs):
                results.append(rows)
                progress()
    return {"spiral": results[:operators], "direct": results[operators:]}


def _blocks(errors: np.ndarray) -> dict:
    """Mean and sd over operators and the five trials of each block (errors: (operators, trials))."""
    n = errors.shape[1]
    starts = list(range(0, n, BLOCK))
    return {"trials": [[s + 1, min(s + BLOCK, n)] for s in starts],
            "mean": [float(errors[:, s:s + BLOCK].mean()) for s in starts],
            "sd": [float(errors[:, s:s + BLOCK].std()) for s in starts]}


def figure6(studies: dict[str, list], participants: list[Path], path: Path) -> dict:
    spiral = np.array([[r["error_rms_relative"] for r in rows] for rows in studies["spiral"]])
    direct = np.array([[r["error_rms_relative"] for r in rows] for rows in studies["direct"]])
    numbers: dict = {"spiral": _blocks(spiral), "direct": _blocks(direct), "operators": len(spiral)}
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for name, values, color in (("proposed (spiral)", numbers["spiral"], "tab:blue"),
                                ("direct", numbers["direct"], "tab:red")):
        centres = [np.mean(t) for t in values["trials"]]
        ax.errorbar(centres, values["mean"], yerr=values["sd"], marker="o", capsize=3, color=color,
                    label=f"{name}: {numbers['operators']} model operators")
    if participants:
        people = summarize(participants)
        numbers["participants"] = people
        for interface, info in people["interfaces"].items():
            centres = [np.mean(b["trials"]) for b in info["blocks"]]
            ax.errorbar(centres, [b["mean"] for b in info["blocks"]], yerr=[b["sd"] for b in info["blocks"]],
                        marker="s", ls="--", capsize=3, label=f"{interface}: {info['participants']} participant(s)")
    ax.set_xlabel("trial")
    ax.set_ylabel("error (rms, relative to the target's size)")
    ax.set_yscale("log")
    ax.set_title("Fig. 6: error over trials, mean and sd per five trials")
    ax.legend(fontsize=8)
    _save(fig, path)
    return numbers


def figure7(studies: dict[str, list], out: Path, path: Path) -> dict:
    import json

    target = np.asarray(json.loads((out / "spiral" / "operator-0" / "target.json").read_text())["path"])
    fig = plt.figure(figsize=(10, 9))
    numbers: dict = {}
    for row, interface in enumerate(("spiral", "direct")):
        rows = studies[interface][0]
        for col, index in enumerate((0, len(rows) - 1)):
            executed = _executed(out / interface / "operator-0", rows[index])
            ax = _axes3d(fig, (2, 2, 2 * row + col + 1), f"{'(A) proposed' if interface == 'spiral' else '(B) direct'}"
                                                         f", trial {rows[index]['trial']}: "
                                                         f"{rows[index]['error_rms_relative']:.1%}")
            ax.plot(*(target * 100).T, color="tab:orange", lw=1.6, label="target")
            ax.plot(*(executed * 100).T, color="tab:blue", lw=1.0, label="executed")
            ax.legend(fontsize=7)
            numbers[f"{interface}_trial_{rows[index]['trial']}"] = {
                "error_rms_relative": rows[index]["error_rms_relative"], "error_shape_m": rows[index]["error_shape_m"]}
    fig.suptitle("Fig. 7: target and executed hand paths, first and last trial, the same model operator (cm)")
    _save(fig, path)
    return numbers


def _executed(folder: Path, row: dict) -> np.ndarray:
    """A trial's executed hand path, read back from its session MCAP (the measured path of its movement)."""
    mcap = folder / f"session-{row['session']}.mcap"
    if row["interface"] != "spiral":  # the direct interface: the hand during the trial's window
        return _window(mcap, row)
    from pipeline._review import hand_paths

    paths = hand_paths(mcap)  # the movement that ended when the trial did (a resumed session starts later)
    end = _epoch_s(mcap) + row["end_s"]
    return min(paths, key=lambda p: abs(p[0] - end))[1]


def _epoch_s(mcap: Path) -> float:
    """What a session adds to its own times in the file (a live session: the wall clock at its start)."""
    import json

    from mcap.reader import make_reader

    with open(mcap, "rb") as handle:
        meta = {m.name: m.metadata for m in make_reader(handle).iter_metadata()}
    return float(json.loads(meta.get("settings", {}).get("epoch_s", "0")))


def _window(mcap: Path, row: dict) -> np.ndarray:
    """The hand during a direct trial's window, by forward kinematics of the session's joint states."""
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


def make_figures(out: Path, *, operators: int = 10, trials: int = 30, participants: Sequence[Path] = (),
                 database: Path | None = None, workers: int = 2, progress=lambda: None) -> dict:
    """Fig. 4, 6 and 7 as PNGs in ``out``, and figures.json with every plotted number."""
    out = Path(out)
    selections = _selections(out, database)
    numbers = {"fig4": figure4(selections, database, out / "fig4.png")}
    studies = run_operator_studies(selections["spiral_a"], out / "studies", operators, trials, database, workers,
                                   progress)
    numbers["fig6"] = figure6(studies, list(participants), out / "fig6.png")
    numbers["fig7"] = figure7(studies, out / "studies", out / "fig7.png")
    spiral_last = numbers["fig6"]["spiral"]["mean"][-1]
    numbers["summary"] = {
        "spiral_first5": numbers["fig6"]["spiral"]["mean"][0], "spiral_last5": spiral_last,
        "spiral_last_over_first": spiral_last / max(numbers["fig6"]["spiral"]["mean"][0], 1e-12),
        "direct_first5": numbers["fig6"]["direct"]["mean"][0], "direct_last5": numbers["fig6"]["direct"]["mean"][-1],
        "direct_over_spiral_last5": numbers["fig6"]["direct"]["mean"][-1] / max(spiral_last, 1e-12)}
    numbers["files"] = {name: str(out / f"{name}.png") for name in ("fig4", "fig6", "fig7")}
    write_json(out / "figures.json", numbers)
    return numbers
