"""A fair comparison: the direct interface's limits from the robot, oracle bounds, the preview-using
operator, per-person statistics, and human mode that cannot end quietly short."""

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.test_cli import run


@pytest.fixture(scope="module")
def selection(tmp_path_factory, database):
    out = tmp_path_factory.mktemp("selection")
    assert run("demo", "--out", out).returncode == 0
    return out / "selection.json"


@pytest.fixture(scope="module")
def scene(selection):
    from pipeline._play import scene_from_selection
    from pipeline._select import read_selection

    return scene_from_selection(read_selection(selection))


def _target(spec, scene, database):
    from pipeline._study import resolve_target
    from playback import Mapping

    return resolve_target(spec, scene, database, Mapping())


def test_the_direct_speed_limit_is_what_the_joints_allow(robot, database):
    """At the derived speed every per-axis velocity is reachable within the joint limits at 95 % of
    the workspace's points (least-norm joint velocities), and not at twice the speed."""
    from playback import HandChain, direct_speed_limit
    from playback._oracle import SPEED_MARGIN

    points = database.trajectories[:, ::4].reshape(-1, 3)
    speed = direct_speed_limit(robot, points)
    chain = HandChain(robot)
    q = chain.solve(chain.home() + points).q
    pinv = np.linalg.pinv(chain.jacobian(q)[1])
    # every axis at full deflection
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1)
    limits = robot.velocity_limits[robot.chain_indices]

    def share_within(s):
        joint_speed = np.abs(pinv @ (s * corners)).max(axis=2)  # (points, joints): the worst corner
        return np.mean(np.all(joint_speed <= limits * (1 + 1e-9), axis=1))

    assert share_within(speed / SPEED_MARGIN) >= 0.95 - 1e-9
    assert share_within(speed) > share_within(speed / SPEED_MARGIN)
    assert share_within(4 * speed / SPEED_MARGIN) < 0.5
    from dataclasses import replace

    slower = replace(robot, joints=tuple(replace(j, velocity=j.velocity / 2) for j in robot.joints))
    # the joints set it
    assert direct_speed_limit(slower, points) == pytest.approx(speed / 2, rel=1e-9)


@pytest.mark.parametrize(
    "spec", ["modulated:0", "modulated:7", "basis:10", "basis:56", "demonstration"]
)
def test_with_the_defaults_a_perfect_direct_controller_can_follow_every_default_target(
    spec, scene, database, robot, selection
):
    from pipeline._study import StudySettings, study_conditions
    from playback import Mapping

    spec = str(selection.parent / "demonstration.mcap") if spec == "demonstration" else spec
    target = _target(spec, scene, database)
    settings = StudySettings(
        selection=str(selection), interface="direct", operator="model", target=spec
    )
    conditions = study_conditions(settings, scene, database, Mapping(), target, robot)
    assert conditions.oracles["direct"] <= 0.05 and conditions.fair
    assert conditions.window_s == pytest.approx(conditions.cursor_s + 0.25)
    old = study_conditions(
        StudySettings(
            selection=str(selection),
            interface="direct",
            operator="model",
            target=spec,
            speed_m_s=0.1,
            time_scale=1.0,
        ),
        scene,
        database,
        Mapping(),
        target,
        robot,
    )
    if spec.startswith("modulated"):  # the paper-era setting: 0.1 m/s and the target's own 1.2 s
        assert old.oracles["direct"] > 0.25 and not old.fair


def test_the_direct_oracle_is_a_bound_no_controller_beats(scene, database):
    """A cursor follower clamped to the same speed and workspace never scores better than the
    oracle, and the oracle path keeps the limits it was given."""
    from playback import direct_oracle
    from playback._oracle import relative_rms

    target = _target("modulated:3", scene, database).path
    for run_s, speed in ((1.2, 0.1), (2.0, 0.15), (3.0, 0.2)):
        oracle = direct_oracle(target, run_s, speed, 0.08, 0.01)
        steps = np.abs(np.diff(oracle.path, axis=0))
        assert steps.max() <= speed * 0.01 * (1 + 1e-6) and np.abs(oracle.path).max() <= 0.08 + 1e-9
        assert np.abs(oracle.path[0]).max() < 1e-9
        cursor = np.stack(
            [
                np.interp(
                    np.linspace(0, 1, int(run_s / 0.01) + 1),
                    np.linspace(0, 1, len(target)),
                    target[:, k],
                )
                for k in range(3)
            ],
            1,
        )
        hand = [np.zeros(3)]
        for point in cursor[1:]:
            hand.append(hand[-1] + np.clip(point - hand[-1], -speed * 0.01, speed * 0.01))
        assert relative_rms(np.array(hand), target) >= oracle.error_rms_relative - 1e-6


def test_the_spiral_oracle_is_the_best_four_weights_within_the_sticks(scene, database):
    from playback import Mapping, spiral_oracle
    from playback._oracle import relative_rms

    mapping = Mapping()
    # made by the sticks: the oracle finds it
    reachable = _target("modulated:4", scene, database).path
    found = spiral_oracle(scene, mapping, reachable)
    assert found.error_rms_relative < 1e-6 and np.all(np.abs(found.sticks) <= 1.0)
    other = _target("basis:10", scene, database).path
    best = spiral_oracle(scene, mapping, other)
    rng = np.random.default_rng(0)
    gains = mapping.gains(4) * np.abs(scene.weights[:4])
    for axes in rng.uniform(-1, 1, size=(300, 4)):  # no stick setting does better
        weights = scene.weights.copy()
        weights[:4] += gains * axes
        path = scene.rest + np.tensordot(weights, scene.bases, axes=1)
        assert relative_rms(path, other) >= best.error_rms_relative - 1e-9


@pytest.mark.slow  # over 15 s: make test-slow (CI runs it)
def test_the_preview_operator_improves_on_x_star_before_its_first_press(selection, tmp_path):
    """Trial 1 of the blind operator is x* itself (sticks at 0); the one who watches the preview has
    already moved the sticks towards the target. Both are reproducible from their seed."""
    from pipeline._study import StudySettings, run_study

    def first(kind, seed, name):
        settings = StudySettings(
            selection=str(selection),
            interface="spiral",
            operator=f"{kind}:{seed}",
            target=f"modulated:{seed}",
            trials=2,
        )
        return run_study(settings, tmp_path / name, rrd=False).trials

    for seed in (1, 2, 3):
        seeing, blind = first("model", seed, f"p{seed}"), first("model-blind", seed, f"b{seed}")
        assert blind[0]["sticks"] == [0.0] * 4
        assert seeing[0]["error_rms_relative"] < blind[0]["error_rms_relative"]
        assert seeing[0]["oracle_error_rms_relative"] < 1e-6  # a modulated target is reachable
    again = first("model", 1, "again")
    assert [r["sticks"] for r in again] == [r["sticks"] for r in first("model", 1, "p1-copy")]


def _script(path, presses, span, axes=(0.3, -0.2, 0.1, 0.0)):
    """A stick script: the axes held, execute pressed at each time in ``presses``, until ``span``
    s."""
    lines = ["time_s,axis0,axis1,axis2,axis3,button_execute"]
    for t in np.arange(0.0, span, 0.05):
        pressed = any(0 <= t - p < 0.1 for p in presses)
        # the sticks move, so a replay from the wrong time shows in the weights
        drift = 0.2 * np.sin(t)
        lines.append(f"{t:.2f},{axes[0] + drift:.4f},{axes[1]},{axes[2]},{axes[3]},{int(pressed)}")
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.slow  # two studies, about 13 s: make test-slow (CI runs it)
def test_a_resumed_stick_script_continues_where_its_trials_stopped(selection, tmp_path):
    from pipeline._study import StudySettings, run_study

    script = _script(tmp_path / "sticks.csv", presses=[0.5, 3.0, 5.5, 8.0], span=11.0)

    def study(folder, trials):
        settings = StudySettings(
            selection=str(selection),
            interface="spiral",
            operator=str(script),
            target="basis:56",
            trials=trials,
        )
        return run_study(settings, tmp_path / folder, rrd=False).trials

    once = study("once", 4)
    study("twice", 2)
    twice = study("twice", 4)  # trials may grow on resume: the script goes on from trial 2's end
    assert [r["session"] for r in twice] == [1, 1, 2, 2]
    np.testing.assert_allclose([r["sticks"] for r in twice], [r["sticks"] for r in once], atol=1e-9)
    assert abs(twice[2]["sticks"][0] - twice[0]["sticks"][0]) > 1e-2  # not trial 1 replayed


def test_a_script_that_runs_out_says_so_and_exits_non_zero(selection, tmp_path):
    script = _script(tmp_path / "short.csv", presses=[0.5, 3.0], span=5.0)
    out = tmp_path / "short"
    done = run(
        "study",
        selection,
        "--operator",
        script,
        "--target",
        "basis:56",
        "--trials",
        "5",
        "--out",
        out,
    )
    assert done.returncode == 3
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "the stick script ran out after 2 of 5 trials" in errors[0]
    table = pq.read_table(out / "trials.parquet").to_pylist()
    assert [r["status"] for r in table] == ["ok", "ok", "not_run", "not_run", "not_run"]
    assert [r["trial"] for r in table] == [1, 2, 3, 4, 5] and np.isnan(
        table[3]["error_rms_relative"]
    )


@pytest.mark.parametrize(
    "change, said",
    [
        (["--speed", "0.3"], "speed_m_s"),
        (["--time-scale", "2"], "time_scale"),
        (["--operator", "model-blind:1"], "operator"),
    ],
)
def test_a_resume_with_other_settings_is_refused_in_one_line(
    selection, tmp_path_factory, change, said
):
    out = tmp_path_factory.mktemp("resume") / "st"
    base = [
        "study",
        selection,
        "--operator",
        "model:1",
        "--target",
        "modulated:1",
        "--trials",
        "1",
        "--out",
        out,
    ]
    assert run(*base).returncode == 0
    options = dict(zip(base[2::2], base[3::2], strict=True)) | dict(
        zip(change[::2], change[1::2], strict=True)
    )
    refused = run("study", selection, *[x for kv in options.items() for x in kv], "--trials", "2")
    assert (
        refused.returncode == 2
        and said in refused.stderr
        and len(refused.stderr.strip().splitlines()) == 1
    )
    # the stored study unchanged
    assert json.loads((out / "study.json").read_text())["settings"]["trials"] == 1


def test_a_changed_selection_is_refused_on_resume(selection, tmp_path):
    import shutil

    from dictionary import InputError as INPUT_ERRORS
    from pipeline._study import StudySettings, run_study

    mine = shutil.copy(selection, tmp_path / "selection.json")
    settings = StudySettings(
        selection=str(mine), interface="spiral", operator="model:0", target="modulated:0", trials=1
    )
    run_study(settings, tmp_path / "st", rrd=False)
    record = json.loads((tmp_path / "selection.json").read_text())
    record["weights"][0] *= 1.5
    (tmp_path / "selection.json").write_text(json.dumps(record))
    with pytest.raises(INPUT_ERRORS, match="changed since this study began"):
        run_study(settings, tmp_path / "st", rrd=False)


def test_a_direct_trial_whose_hand_is_not_home_fails_and_the_study_goes_on(
    selection, tmp_path, monkeypatch
):
    import playback._study as trials_module
    from pipeline._study import StudySettings, run_study

    monkeypatch.setattr(trials_module, "HOME_TOLERANCE_M", -1.0)  # the hand is never close enough
    settings = StudySettings(
        selection=str(selection),
        interface="direct",
        operator="model:0",
        target="modulated:0",
        trials=2,
    )
    report = run_study(settings, tmp_path, rrd=False)
    assert [r["status"] for r in report.trials] == ["failed", "failed"]
    assert all("did not return home within 5 s" in r["reason"] for r in report.trials)
    assert report.summary()["failed_trials"] == 2 and report.summary()["error_last5_mean"] is None


def _rows(participant, interface, errors, oracle=0.0):
    return [
        {
            "participant": participant,
            "interface": interface,
            "trial": i + 1,
            "error_rms_relative": e,
            "oracle_error_rms_relative": oracle,
            "status": "ok",
        }
        for i, e in enumerate(errors)
    ]


def test_statistics_are_taken_per_person_and_agree_with_scipy():
    from scipy import stats

    from pipeline._stats import summarize_rows

    rng = np.random.default_rng(3)
    rows, spiral_means, ratios = [], [], []
    for p in range(6):
        # people differ in level: pooling trials would mix that into the spread
        level = 0.05 * (1 + p)
        spiral = level * np.exp(-np.arange(10) / 5) * rng.uniform(0.9, 1.1, 10)
        direct = 3 * level * rng.uniform(0.9, 1.1, 10) * (1 + 0.3 * p)
        rows += _rows(f"P{p:02d}", "spiral", spiral) + _rows(
            f"P{p:02d}", "direct", direct, oracle=0.01
        )
        spiral_means.append(spiral[:5].mean())
        ratios.append(direct[-5:].mean() / spiral[-5:].mean())
    # counts for nothing
    rows.append(_rows("P00", "spiral", [9.9])[0] | {"trial": 11, "status": "failed"})
    info = summarize_rows(rows)
    block = info["interfaces"]["spiral"]["blocks"][0]
    assert block["mean"] == pytest.approx(np.mean(spiral_means)) and block["n"] == 6
    assert block["sd"] == pytest.approx(np.std(spiral_means, ddof=1))
    low, high = stats.t.interval(0.95, 5, loc=np.mean(spiral_means), scale=stats.sem(spiral_means))
    assert block["ci95"] == pytest.approx([low, high])
    assert info["direct_over_spiral_last5"] == pytest.approx(np.median(ratios))
    boot = stats.bootstrap(
        (np.array(ratios),),
        np.median,
        n_resamples=9999,
        method="percentile",
        random_state=np.random.default_rng(0),
    ).confidence_interval
    assert info["direct_over_spiral"]["ci95"] == pytest.approx([boot.low, boot.high])
    assert info["fair"] and info["interfaces"]["direct"]["oracle_error_rms_relative"][
        "mean"
    ] == pytest.approx(0.01)


def test_summarize_takes_counterbalanced_folders_once_each(selection, tmp_path):
    from dictionary import InputError as INPUT_ERRORS
    from pipeline._study import StudySettings, run_study, summarize

    for participant, interface in (("P01", "spiral"), ("P01", "direct"), ("P02", "spiral")):
        settings = StudySettings(
            selection=str(selection),
            interface=interface,
            operator="model:0",
            target="modulated:0",
            trials=1,
            participant=participant,
        )
        run_study(settings, tmp_path / participant / interface, rrd=False)
    # counterbalanced folders: spiral/ and direct/ inside
    info = summarize([tmp_path / "P01", tmp_path / "P02"])
    assert (
        info["participants"] == ["P01", "P02"] and info["interfaces"]["spiral"]["participants"] == 2
    )
    assert "direct_over_spiral" in info and info["direct_over_spiral"]["n"] == 1
    with pytest.raises(INPUT_ERRORS, match="the same study as"):
        summarize([tmp_path / "P01", tmp_path / "P01" / "spiral"])
    import shutil

    shutil.copytree(tmp_path / "P02", tmp_path / "copy")
    with pytest.raises(INPUT_ERRORS, match="participant P02 on the spiral interface"):
        summarize([tmp_path / "P02", tmp_path / "copy"])


@pytest.mark.slow  # three counterbalanced participants, about 20 s
def test_the_docs_summarize_example_runs_as_written(selection, tmp_path):
    """The studies page's `study summarize` line, taken from the page itself, on counterbalanced
    folders."""
    import shlex

    page = (Path(__file__).parents[1] / "docs" / "studies.md").read_text(encoding="utf-8")
    line = next(
        line for line in page.splitlines() if line.startswith("pipeline study summarize study/P01")
    )
    for participant in ("P01", "P02", "P03"):
        done = run(
            "study",
            selection,
            "--operator",
            f"model:{participant[-1]}",
            "--target",
            "modulated:3",
            "--participant",
            participant,
            "--interface",
            "counterbalanced",
            "--trials",
            "1",
            "--out",
            tmp_path / "study" / participant,
        )
        assert done.returncode == 0, done.stderr
    done = run(*shlex.split(line, comments=True)[1:], "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert (
        summary["participants"] == ["P01", "P02", "P03"] and summary["direct_over_spiral"]["n"] == 3
    )
