"""`pipeline study report`: a plan's participants in one folder a lab can attach to a paper.

Written to REPORT/:

* ``trials.parquet`` and ``trials.csv``: every trial of every participant,
  one row each, practice trials flagged (``practice``), for R or pandas;
* ``stats.json``: the statistics below, each with its method and n;
* ``report.html``: one self-contained page (figures embedded as PNG).

The statistics take the participant as the unit (``pipeline._stats``):

* per participant and interface, the mean error of the first and the last
  five counted trials;
* direct against spiral on the last five: a paired Wilcoxon signed-rank
  test (``scipy.stats.wilcoxon``, two-sided) with the matched-pairs
  rank-biserial correlation r, a paired t-test (``scipy.stats.ttest_rel``)
  with Cohen's d_z (the mean difference over its sd), and the median of the
  per-participant ratios with a 95 % percentile bootstrap interval;
* learning, per interface: each participant's least-squares slope of
  log(error) over counted trials (``scipy.stats.linregress``), their mean
  with a 95 % t interval across participants, and the median last-5/first-5
  ratio with its bootstrap interval.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path
from typing import TYPE_CHECKING, NotRequired, TypedDict, final

import numpy as np

from dictionary import write_atomic
from pipeline._errors import BatchError
from pipeline._select import write_json

if TYPE_CHECKING:
    from pipeline._study import TrialRow
from pipeline._stats import (
    BLOCK,
    MeanCI,
    MedianCI,
    PersonNumbers,
    by_person,
    mean_ci,
    median_ci,
    person_numbers,
)


class TTest(TypedDict):
    """A paired t-test with Cohen's d_z."""

    statistic: float
    p: float
    df: int
    cohens_dz: float
    mean_difference: float
    method: str


class Wilcoxon(TypedDict):
    """A Wilcoxon signed-rank test with its matched-pairs rank-biserial r."""

    statistic: float
    p: float
    rank_biserial_r: float
    method: str


class PairedTests(TypedDict):
    """Both paired tests of a against b (no Wilcoxon where every difference is zero)."""

    t_test: TTest | None
    wilcoxon: NotRequired[Wilcoxon]


@final
class PairedQuestionnaire(PairedTests):
    """Both paired tests of one questionnaire score, over the participants with both."""

    n: int


class Paired(PairedTests):
    """One interface against another on the last five trials, across participants."""

    n: int
    participants: list[str]
    measure: str
    numerator: str
    denominator: str
    ratio: MedianCI


class Learning(TypedDict):
    """How one interface's error fell over its trials, across participants."""

    log_error_slope_per_trial: MeanCI
    last5_over_first5: MedianCI


class QuestionnaireStats(TypedDict):
    """Raw NASA-TLX and SUS per interface (keyed by name), and direct against spiral."""

    n_rows: int
    method: str
    tlx_raw: dict[str, MeanCI | PairedQuestionnaire]
    sus_score: dict[str, MeanCI | PairedQuestionnaire]


class ReportStats(TypedDict):
    """``stats.json`` of a study report."""

    participants: list[str]
    interfaces: list[str]
    unit: str
    practice_trials_excluded: int
    failed_trials_excluded: int
    per_participant: dict[str, dict[str, PersonNumbers]]
    learning: dict[str, Learning]
    direct_vs_spiral: NotRequired[Paired | None]
    questionnaires: NotRequired[QuestionnaireStats]


def collect_rows(folders: list[Path]) -> list[TrialRow]:
    """Every trial row under the study folders given (a counterbalanced or planned folder holds one
    per interface); each folder once."""
    from pipeline._study import read_rows, study_folders

    rows = [r for folder in study_folders(folders) for r in read_rows(folder)]
    if not rows:
        raise BatchError(
            f"no trials under {', '.join(str(f) for f in folders)}",
            hint="give the folders 'pipeline study --out' wrote",
        )
    return rows


def _paired(people: dict, numerator: str, denominator: str) -> Paired | None:
    """Paired tests of the last-five means, numerator against denominator, across participants."""

    pairs = [
        (
            person_numbers(ifs[numerator])["last5_mean"],
            person_numbers(ifs[denominator])["last5_mean"],
            pid,
        )
        for pid, ifs in sorted(people.items())
        if numerator in ifs and denominator in ifs
    ]
    if len(pairs) < 2:
        return None
    a, b = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
    ratio = median_ci(a / np.maximum(b, 1e-12))
    ratio["method"] = (
        "median of per-participant ratios; 95 % percentile bootstrap (scipy.stats.bootstrap, 9999 "
        "resamples, seed 0)"
    )
    return {
        "n": len(pairs),
        "participants": [p[2] for p in pairs],
        "measure": f"mean error of the last {BLOCK} counted trials, per participant",
        "numerator": numerator,
        "denominator": denominator,
        **_paired_tests(a, b),
        "ratio": ratio,
    }


def _paired_tests(a: np.ndarray, b: np.ndarray) -> PairedTests:
    """The Wilcoxon signed-rank test with its rank-biserial r (where any difference is not zero) and
    the paired t-test, of a against b."""
    from scipy import stats

    out: PairedTests = {"t_test": _t_test(a, b)}
    diff = a - b
    if np.any(diff != 0):
        w = stats.wilcoxon(a, b, alternative="two-sided")
        ranks = stats.rankdata(np.abs(diff[diff != 0]))
        positive = float(ranks[diff[diff != 0] > 0].sum())
        negative = float(ranks[diff[diff != 0] < 0].sum())
        out["wilcoxon"] = {
            "statistic": float(w.statistic),
            "p": float(w.pvalue),
            "rank_biserial_r": (positive - negative) / (positive + negative),
            "method": "scipy.stats.wilcoxon, two-sided, zero differences dropped (wilcox); "
            "r = (W+ - W-) / (W+ + W-)",
        }
    return out


def _t_test(a: np.ndarray, b: np.ndarray) -> TTest | None:
    """A paired t-test with Cohen's d_z; None where every difference is the same (no spread to
    test)."""
    from scipy import stats

    diff = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    sd = float(diff.std(ddof=1))
    if not sd > 0:
        return None
    t = stats.ttest_rel(a, b)
    return {
        "statistic": float(t.statistic),
        "p": float(t.pvalue),
        "df": len(diff) - 1,
        "cohens_dz": float(diff.mean() / sd),
        "mean_difference": float(diff.mean()),
        "method": "scipy.stats.ttest_rel, two-sided; d_z = mean(difference) / sd(difference, ddof "
        "1)",
    }


def _learning(trials_by_person: dict[str, list[TrialRow]]) -> Learning:
    from scipy import stats

    slopes, ratios = [], []
    for trials in trials_by_person.values():
        t = np.array([r["trial"] for r in trials], dtype=float)
        e = np.array([r["error_rms_relative"] for r in trials])
        if len(t) >= 2 and np.all(e > 0) and np.ptp(t) > 0:
            slopes.append(float(stats.linregress(t, np.log(e)).slope))
        ratios.append(person_numbers(trials)["last_over_first"])
    slope = mean_ci(slopes)
    slope["method"] = (
        "per participant, scipy.stats.linregress of log(error) on counted trial number; mean "
        "across participants with a 95 % t interval"
    )
    ratio = median_ci(ratios)
    ratio["method"] = "median of per-participant ratios; 95 % percentile bootstrap"
    return {"log_error_slope_per_trial": slope, "last5_over_first5": ratio}


def _questionnaire_stats(answers: list[dict]) -> QuestionnaireStats:
    """NASA-TLX (raw) and SUS per interface across participants, and direct against spiral,
    paired."""
    return {
        "n_rows": len(answers),
        "method": "raw NASA-TLX: mean of six 0-100 scales (Hart 2006); SUS: Brooke 1996; mean "
        "across participants with a 95 % t interval; paired tests over participants with both "
        "interfaces (scipy.stats.wilcoxon, scipy.stats.ttest_rel)",
        "tlx_raw": _questionnaire_measure(answers, "tlx_raw"),
        "sus_score": _questionnaire_measure(answers, "sus_score"),
    }


def _questionnaire_measure(
    answers: list[dict], measure: str
) -> dict[str, MeanCI | PairedQuestionnaire]:
    """One questionnaire score per interface (keyed by its name), and ``direct_vs_spiral``."""
    by = {(r["participant"], r["interface"]): float(r[measure]) for r in answers}
    interfaces = sorted({i for _, i in by})
    entry: dict[str, MeanCI | PairedQuestionnaire] = {
        name: mean_ci([v for (_, i), v in by.items() if i == name]) for name in interfaces
    }
    both = sorted(p for p, i in by if i == "direct" and (p, "spiral") in by)
    if len(both) >= 2:
        a, b = (
            np.array([by[(p, "direct")] for p in both]),
            np.array([by[(p, "spiral")] for p in both]),
        )
        entry["direct_vs_spiral"] = {"n": len(both), **_paired_tests(a, b)}
    return entry


def report_stats(rows: list[TrialRow], answers: list[dict] | None = None) -> ReportStats:
    """The report's statistics (see the module), from the trial rows (and questionnaire answers) of
    every participant.

    Parameters
    ----------
    rows : list of dict
        Trial rows as trials.parquet holds them (participant, interface, trial, error_rms_relative,
        status, practice).
    answers : list of dict, optional
        Questionnaire rows (participant, interface, tlx_*, sus_*).

    Returns
    -------
    dict
        JSON types: per participant and interface the first and last five trials' mean error; direct
        against spiral (Wilcoxon with r, paired t with d_z, the median ratio with a bootstrap CI);
        learning slopes; TLX and SUS; each with its method and n.
    """
    people = by_person(rows)
    interfaces = sorted({i for ifs in people.values() for i in ifs})
    out: ReportStats = {
        "participants": sorted(people),
        "interfaces": interfaces,
        "unit": "participant",
        "practice_trials_excluded": sum(bool(r.get("practice")) for r in rows),
        "failed_trials_excluded": sum(r.get("status") == "failed" for r in rows),
        "per_participant": {
            pid: {name: person_numbers(trials) for name, trials in ifs.items()}
            for pid, ifs in sorted(people.items())
        },
        "learning": {
            name: _learning({pid: ifs[name] for pid, ifs in people.items() if name in ifs})
            for name in interfaces
        },
    }
    if "direct" in interfaces and "spiral" in interfaces:
        out["direct_vs_spiral"] = _paired(people, "direct", "spiral")
    if answers:
        out["questionnaires"] = _questionnaire_stats(answers)
    return out


def _figure(people: dict, interfaces: list[str]) -> bytes:
    """Error per counted trial: the mean across participants with its 95 % t band, per interface."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    for name in interfaces:
        mine = [ifs[name] for ifs in people.values() if name in ifs]
        n = max(r["trial"] for trials in mine for r in trials)
        x, centre, low, high = [], [], [], []
        for trial in range(1, n + 1):
            values = [
                r["error_rms_relative"] * 100
                for trials in mine
                for r in trials
                if r["trial"] == trial
            ]
            if not values:
                continue
            mean = float(np.mean(values))
            x.append(trial)
            centre.append(mean)
            band = mean_ci(values)["ci95"] or [mean, mean]
            low.append(band[0])
            high.append(band[1])
        ax.plot(x, centre, label=f"{name} (n = {len(mine)})")
        ax.fill_between(x, low, high, alpha=0.25)
    ax.set_xlabel("counted trial")
    ax.set_ylabel("error, % of the target's size")
    ax.set_title("Mean across participants, 95 % t interval")
    ax.legend()
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return buffer.getvalue()


def _html(stats: ReportStats, figure: bytes) -> str:
    def cell(v) -> str:
        return html.escape(f"{v:.4g}" if isinstance(v, float) else str(v))

    rows = "".join(
        f"<tr><td>{cell(pid)}</td><td>{cell(name)}</td><td>{cell(n['first5_mean'])}</td>"
        f"<td>{cell(n['last5_mean'])}</td><td>{cell(n['trials'])}</td></tr>"
        for pid, ifs in stats["per_participant"].items()
        for name, n in ifs.items()
    )
    comparison = stats.get("direct_vs_spiral")
    tests = "<p>Fewer than two participants with both interfaces: no paired test.</p>"
    if comparison:
        w, t, ratio = comparison.get("wilcoxon"), comparison["t_test"], comparison["ratio"]
        tests = (
            f"<p>Direct against spiral, last five counted trials, n = {comparison['n']} "
            "participants.</p><ul>"
            + (
                f"<li>Wilcoxon signed-rank: W = {cell(w['statistic'])}, p = {cell(w['p'])}, "
                f"rank-biserial r = {cell(w['rank_biserial_r'])}</li>"
                if w
                else ""
            )
            + (
                f"<li>Paired t-test: t({t['df']}) = {cell(t['statistic'])}, p = {cell(t['p'])}, "
                f"Cohen's d<sub>z</sub> = {cell(t['cohens_dz'])}</li>"
                if t
                else "<li>Paired t-test: every difference is the same; no test</li>"
            )
            + f"<li>Median ratio direct/spiral {cell(ratio['median'])}, 95 % bootstrap CI "
            f"{cell(ratio['ci95'])}</li></ul>"
        )
    learning = "".join(
        f"<li>{cell(name)}: slope of log error {cell(v['log_error_slope_per_trial']['mean'])} per "
        f"trial (95 % CI {cell(v['log_error_slope_per_trial']['ci95'])}), last 5 / first 5 "
        f"{cell(v['last5_over_first5']['median'])}</li>"
        for name, v in stats["learning"].items()
    )
    image = base64.b64encode(figure).decode()
    forms = stats.get("questionnaires")
    questionnaires = "<p>No questionnaires in these folders.</p>"
    if forms:
        questionnaires = (
            "<ul>"
            + "".join(
                f"<li>{cell(label)}, {cell(name)}: {cell(v['mean'])} (95 % CI {cell(v['ci95'])}, n "
                f"= {v['n']})</li>"
                for label, scores in (
                    ("raw NASA-TLX", forms["tlx_raw"]),
                    ("SUS", forms["sus_score"]),
                )
                for name, v in scores.items()
                if "mean" in v  # not direct_vs_spiral
            )
            + "</ul>"
        )
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Study report</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}
td,th{{padding:.2em .8em}}</style></head>
<body><h1>Study report</h1>
<p>Participants: {cell(", ".join(stats["participants"]))}.
Practice trials excluded: {stats["practice_trials_excluded"]};
failed trials excluded: {stats["failed_trials_excluded"]}. Every spread is across participants.</p>
<h2>Error per trial</h2><img alt="error per counted trial" src="data:image/png;base64,{image}">
<h2>Comparison</h2>{tests}
<h2>Learning</h2><ul>{learning}</ul>
<h2>Workload and usability</h2>{questionnaires}
<h2>Per participant</h2><table>
<tr><th>participant</th><th>interface</th><th>first 5</th><th>last 5</th>
<th>counted trials</th></tr>{rows}</table>
<p>Methods and every number: stats.json beside this page.</p></body></html>
"""


class StudyReport(ReportStats):
    """What ``study report`` returns: stats.json's record and the files written."""

    files: dict[str, str]


def study_report(folders: list[Path], out: Path) -> StudyReport:
    """Write a study's report: tidy tables, stats.json and a self-contained report.html.

    Parameters
    ----------
    folders : list of Path
        Every participant's study folder (or its interface folders).
    out : Path
        The report folder.

    Returns
    -------
    StudyReport
        What stats.json holds (see ``report_stats``), and the files written.
    """
    from pipeline._questionnaires import read_stored, store
    from pipeline._study import write_trials

    rows = collect_rows(folders)
    answers = [a for folder in folders for a in read_stored(folder)]
    out.mkdir(parents=True, exist_ok=True)
    write_trials(out, rows)
    if answers:
        store(out, answers)
    stats = report_stats(rows, answers)
    write_json(out / "stats.json", stats)
    page = _html(stats, _figure(by_person(rows), stats["interfaces"]))
    write_atomic(out / "report.html", lambda handle: handle.write(page.encode()))
    names: tuple[str, ...] = ("trials.parquet", "trials.csv", "stats.json", "report.html")
    names += ("questionnaires.parquet", "questionnaires.csv") if answers else ()
    return {**stats, "files": {name: str(out / name) for name in names}}
