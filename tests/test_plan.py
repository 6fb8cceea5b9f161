"""A study plan across participants, practice trials, and the report's statistics against scipy
itself."""

import json
from collections import Counter
from itertools import pairwise

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy import stats

from pipeline._errors import BatchError
from pipeline._plan import StudyPlan, make_plan, williams_square
from tests.test_cli import run

PEOPLE = ("P01", "P02", "P03", "P04", "P05", "P06")


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_the_square_is_balanced_for_position_and_for_what_came_before(n):
    rows = williams_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for row in rows:
        assert sorted(row) == list(range(n))
    for position in range(n):  # each treatment in each position equally often
        assert set(Counter(row[position] for row in rows).values()) == {len(rows) // n}
    # each ordered pair equally often
    follows = Counter(pair for row in rows for pair in pairwise(row))
    assert len(follows) == n * (n - 1) and len(set(follows.values())) == 1


def test_a_plan_alternates_orders_and_never_repeats_a_target(tmp_path):
    plan = make_plan(tmp_path / "s.json", 6, trials=10, practice=2)
    assert [p.id for p in plan.participants] == ["P01", "P02", "P03", "P04", "P05", "P06"]
    assert [p.order for p in plan.participants] == [("spiral", "direct"), ("direct", "spiral")] * 3
    targets = [b.target for p in plan.participants for b in p.blocks]
    assert len(set(targets)) == len(targets) and all(t.startswith("modulated:") for t in targets)
    plan.save(tmp_path / "plan.json")
    again = StudyPlan.load(tmp_path / "plan.json")
    assert again == plan and again.participant("P04").order == ("direct", "spiral")


def test_bad_plans_are_one_line_naming_the_file_or_field(tmp_path):
    path = tmp_path / "plan.json"
    path.write_text(
        json.dumps(
            {
                "schema": 1,
                "selection": "s.json",
                "trials": 5,
                "practice": 1,
                "seed": 0,
                "interfaces": ["spiral", "direct"],
                "participants": [
                    {
                        "id": "P01",
                        "order": ["spiral"],
                        "blocks": [{"interface": "spiral", "target": "basis:0"}],
                    }
                ],
            }
        )
    )
    with pytest.raises(
        BatchError, match=r"plan.json: not a study plan \(participant P01: blocks must cover"
    ):
        StudyPlan.load(path)
    with pytest.raises(BatchError, match="--participants: must be at least 1"):
        make_plan(path, 0)
    with pytest.raises(BatchError, match="--participant: participant 'P09' is not in the plan"):
        make_plan(path, 2).participant("P09")
    done = run(
        "study", "plan", path, "--participants", "2", "--interfaces", "spiral,spiral", "--out", path
    )
    assert done.returncode == 2 and "--interfaces: give each interface once" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def planned_study(tmp_path_factory, database):
    """Six planned participants with model operators: one practice and three counted trials a
    block."""
    root = tmp_path_factory.mktemp("planned")
    done = run("demo", "--out", root / "demo")
    assert done.returncode == 0, done.stderr
    selection = root / "demo" / "selection.json"
    assert (
        run(
            "study",
            "plan",
            selection,
            "--participants",
            "6",
            "--trials",
            "3",
            "--practice",
            "1",
            "--out",
            root / "plan.json",
        ).returncode
        == 0
    )
    for seed, pid in enumerate(PEOPLE, start=1):
        done = run(
            "study",
            selection,
            "--plan",
            root / "plan.json",
            "--participant",
            pid,
            "--operator",
            f"model:{seed}",
            "--out",
            root / "study" / pid,
        )
        assert done.returncode == 0, done.stderr
    done = run(
        "study",
        "report",
        *(root / "study" / pid for pid in PEOPLE),
        "--out",
        root / "report",
        "--json",
    )
    assert done.returncode == 0, done.stderr
    return root, json.loads(done.stdout)


@pytest.mark.slow  # four model-operator studies and a demo: about 40 s
def test_a_planned_participant_runs_both_blocks_in_the_plans_order(planned_study):
    root, _ = planned_study
    plan = StudyPlan.load(root / "plan.json")
    for person in plan.participants:
        for block in person.blocks:
            folder = root / "study" / person.id / block.interface
            rows = pq.read_table(folder / "trials.parquet").to_pylist()
            assert [r["trial"] for r in rows] == [1, 2, 3, 4]
            assert [r["practice"] for r in rows] == [True, False, False, False]
            assert {r["target"] for r in rows} == {block.target}
            assert json.loads((folder / "study.json").read_text())["settings"]["practice"] == 1
    p02 = sorted((root / "study" / "P02").iterdir())  # P02 began with direct: AB, BA
    assert {p.name for p in p02} == {"spiral", "direct"}


@pytest.mark.slow  # shares the planned study above
def test_the_reports_numbers_are_scipys_on_the_tables(planned_study):
    root, printed = planned_study
    saved = json.loads((root / "report" / "stats.json").read_text())
    assert printed["direct_vs_spiral"] == saved["direct_vs_spiral"]
    counted = [
        r
        for r in pq.read_table(root / "report" / "trials.parquet").to_pylist()
        if not r["practice"]
    ]
    assert len(counted) == 6 * 2 * 3 and saved["practice_trials_excluded"] == 12
    # A trial can fail (a direct hand that does not get home in time): it is kept, flagged, and in
    # no statistic.
    assert all(r["status"] == "ok" or (r["status"] == "failed" and r["reason"]) for r in counted)
    rows = [r for r in counted if r["status"] == "ok"]
    # three counted trials: the last five are all of them
    last5 = {
        (r["participant"], r["interface"]): np.mean(
            [
                q["error_rms_relative"]
                for q in rows
                if (q["participant"], q["interface"]) == (r["participant"], r["interface"])
            ]
        )
        for r in rows
    }
    direct = [last5[(p, "direct")] for p in PEOPLE]
    spiral = [last5[(p, "spiral")] for p in PEOPLE]
    comparison = saved["direct_vs_spiral"]
    assert comparison["t_test"]["p"] == pytest.approx(
        stats.ttest_rel(direct, spiral).pvalue, rel=1e-12
    )
    assert comparison["wilcoxon"]["p"] == pytest.approx(
        stats.wilcoxon(direct, spiral).pvalue, rel=1e-12
    )
    diff = np.subtract(direct, spiral)
    assert comparison["t_test"]["cohens_dz"] == pytest.approx(
        diff.mean() / diff.std(ddof=1), rel=1e-12
    )
    assert comparison["ratio"]["median"] == pytest.approx(
        np.median(np.divide(direct, spiral)), rel=1e-12
    )
    for pid in PEOPLE:
        assert saved["per_participant"][pid]["direct"]["last5_mean"] == pytest.approx(
            last5[(pid, "direct")]
        )
    slopes = []
    for pid in PEOPLE:
        mine = sorted(
            (r for r in rows if r["participant"] == pid and r["interface"] == "spiral"),
            key=lambda r: r["trial"],
        )
        slopes.append(
            stats.linregress(
                [r["trial"] - 1 for r in mine], np.log([r["error_rms_relative"] for r in mine])
            ).slope
        )
    learning = saved["learning"]["spiral"]["log_error_slope_per_trial"]
    assert learning["mean"] == pytest.approx(np.mean(slopes), rel=1e-9) and learning["n"] == 6
    page = (root / "report" / "report.html").read_text()
    assert "data:image/png;base64," in page and "Wilcoxon" in page and "P06" in page


def _synthetic_rows(rng, people=5, trials=8, practice=1):
    """Trial rows as a study writes them, from a generator of its own: errors falling
    log-linearly."""
    rows = []
    for i in range(people):
        for interface, level in (("spiral", 0.02), ("direct", 0.09)):
            for trial in range(1, practice + trials + 1):
                error = (
                    level * (1 + rng.uniform(0, 1)) * np.exp(-0.03 * trial) * rng.lognormal(0, 0.2)
                )
                rows.append(
                    {
                        "participant": f"P{i + 1:02d}",
                        "interface": interface,
                        "trial": trial,
                        "error_rms_relative": error,
                        "status": "ok",
                        "practice": trial <= practice,
                        "oracle_error_rms_relative": 0.0,
                    }
                )
    rows[7]["status"], rows[7]["error_rms_relative"] = (
        "failed",
        float("nan"),
    )  # one failed trial: not counted
    return rows


def test_report_statistics_are_scipys_on_synthetic_rows():
    from pipeline._report import report_stats

    rows = _synthetic_rows(np.random.default_rng(4))
    got = report_stats(rows)
    counted = [r for r in rows if not r["practice"] and r["status"] == "ok"]
    people = sorted({r["participant"] for r in rows})

    def errors(pid, interface):
        return [
            r["error_rms_relative"]
            for r in sorted(counted, key=lambda r: r["trial"])
            if r["participant"] == pid and r["interface"] == interface
        ]

    direct = [np.mean(errors(p, "direct")[-5:]) for p in people]
    spiral = [np.mean(errors(p, "spiral")[-5:]) for p in people]
    comparison = got["direct_vs_spiral"]
    assert (
        comparison["n"] == 5
        and got["practice_trials_excluded"] == 10
        and got["failed_trials_excluded"] == 1
    )
    assert comparison["wilcoxon"]["p"] == pytest.approx(
        stats.wilcoxon(direct, spiral).pvalue, rel=1e-12
    )
    assert comparison["wilcoxon"]["rank_biserial_r"] == 1.0  # direct is worse for everyone here
    assert comparison["t_test"]["statistic"] == pytest.approx(
        stats.ttest_rel(direct, spiral).statistic, rel=1e-12
    )
    first = [np.mean(errors(p, "spiral")[:5]) for p in people]
    ratios = np.divide([np.mean(errors(p, "spiral")[-5:]) for p in people], first)
    assert got["learning"]["spiral"]["last5_over_first5"]["median"] == pytest.approx(
        np.median(ratios), rel=1e-12
    )
    slopes = []
    for p in people:
        mine = sorted(
            (r for r in counted if r["participant"] == p and r["interface"] == "direct"),
            key=lambda r: r["trial"],
        )
        log_errors = np.log([r["error_rms_relative"] for r in mine])
        slopes.append(stats.linregress([r["trial"] for r in mine], log_errors).slope)
    slope = got["learning"]["direct"]["log_error_slope_per_trial"]
    assert slope["mean"] == pytest.approx(np.mean(slopes), rel=1e-12)
    low, high = stats.t.interval(
        0.95, len(slopes) - 1, loc=np.mean(slopes), scale=stats.sem(slopes)
    )
    assert slope["ci95"] == pytest.approx([low, high], rel=1e-12)


@pytest.mark.parametrize(("dz", "needed"), [(0.5, 34), (0.8, 15), (1.0, 10), (1.2, 8)])
def test_participants_for_power_match_the_published_tables(dz, needed):
    """Two-sided paired t at alpha 0.05 and 80 % power, as G*Power and Cohen's tables give them."""
    from pipeline._plan import paired_t_power, participants_for_power

    assert participants_for_power(dz) == needed
    assert paired_t_power(dz, needed) >= 0.8 > paired_t_power(dz, needed - 1)


@pytest.mark.slow  # a model pilot of two seeds on both interfaces: about 30 s
def test_plan_power_runs_a_model_pilot_and_stores_its_answer(tmp_path, database):
    assert run("demo", "--out", tmp_path / "demo").returncode == 0
    done = run(
        "study",
        "plan",
        tmp_path / "demo" / "selection.json",
        "--participants",
        "4",
        "--trials",
        "2",
        "--practice",
        "0",
        "--power",
        "--pilot-seeds",
        "2",
        "--out",
        tmp_path / "plan.json",
        "--json",
    )
    assert done.returncode == 0, done.stderr
    power = json.loads(done.stdout)["power"]
    assert power["pilot"]["n"] == 2 and power["participants_needed"] >= 2
    assert (
        "assumption" in power
        and (tmp_path / "plan-pilot" / "P02" / "direct" / "trials.parquet").is_file()
    )
    assert json.loads((tmp_path / "plan.json").read_text())["power"] == power
    assert StudyPlan.load(tmp_path / "plan.json").trials == 2
