"""Per-person statistics of study trials: every spread across people of their own means.

A study's unit is the participant (or the model operator standing in for
one), never the trial: trials of one person are not independent, so
pooling them understates every spread. Here each person's trials are first
reduced to that person's own numbers (a block's mean, first and last five,
a ratio); the spread, the interval and the centre are then taken across
people:

* block means: the mean across people of their own block means, with the
  sd across people and a 95 % t interval (``scipy.stats.t``);
* ratios (direct over spiral on the last five trials, last five over first
  five): the median of the per-person ratios, with a 95 % percentile
  bootstrap interval (``scipy.stats.bootstrap``, 9999 resamples, seeded).

Trials that failed, were not run, or are practice count for no mean.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NotRequired, TypedDict, final

import numpy as np

if TYPE_CHECKING:
    from pipeline._study import TrialRow

BLOCK = 5
BOOTSTRAP_RESAMPLES = 9999


@final
class MeanCI(TypedDict):
    """A mean across people: sd (ddof 1), n and a 95 % t interval (None for one person)."""

    mean: float | None
    sd: float | None
    n: int
    ci95: list[float] | None
    method: NotRequired[str]


class MedianCI(TypedDict):
    """A median across people, its n, the values and a 95 % percentile bootstrap interval."""

    median: float
    n: int
    ci95: list[float] | None
    values: list[float]
    method: NotRequired[str]


class PersonNumbers(TypedDict):
    """One person's own numbers on one interface."""

    trials: int
    first5_mean: float
    last5_mean: float
    last_over_first: float
    best: float
    oracle_error_rms_relative: float | None


class Block(TypedDict):
    """One block of five trials: the mean across people of their own block means."""

    trials: list[int]  # the block's first and last trial number
    mean: float
    sd: float
    n: int
    ci95: list[float] | None
    trial_count: int


class InterfaceSummary(TypedDict):
    """One interface across people (``summary.json``'s ``interfaces`` entries)."""

    participants: int
    blocks: list[Block]
    first5_mean: float
    last5_mean: float
    first5: MeanCI
    last5: MeanCI
    last_over_first: MedianCI
    oracle_error_rms_relative: MeanCI | None
    failed_trials: int


class StudySummary(TypedDict):
    """A study's numbers across its people (``summary.json``)."""

    participants: list[str]
    interfaces: dict[str, InterfaceSummary]
    per_participant: dict[str, dict[str, PersonNumbers]]
    method: dict[str, str]
    direct_over_spiral_last5: NotRequired[float]
    direct_over_spiral: NotRequired[MedianCI]
    fair: NotRequired[bool]
    direct_oracle_worst: NotRequired[float]


def scored(rows: Sequence[TrialRow]) -> list[TrialRow]:
    """The rows that count: scored, not failed, not practice."""
    return [
        r
        for r in rows
        if r.get("status", "ok") == "ok"
        and not r.get("practice")
        and np.isfinite(r["error_rms_relative"])
    ]


def mean_ci(values: Sequence[float], level: float = 0.95) -> MeanCI:
    """Mean, sd (ddof 1), n and a t interval of the mean across people; no interval for one
    person."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    if not len(x):
        return {"mean": None, "sd": None, "n": 0, "ci95": None}
    out: MeanCI = {
        "mean": float(x.mean()),
        "sd": float(x.std(ddof=1)) if len(x) > 1 else 0.0,
        "n": len(x),
        "ci95": None,
    }
    if len(x) > 1:
        sem = float(stats.sem(x))
        low, high = (
            stats.t.interval(level, len(x) - 1, loc=x.mean(), scale=sem)
            if sem > 0
            else (x.mean(), x.mean())
        )
        out["ci95"] = [float(low), float(high)]
    return out


def median_ci(values: Sequence[float], level: float = 0.95, seed: int = 0) -> MedianCI:
    """Median, n and a percentile bootstrap interval of the median across people (none for one
    person)."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    out: MedianCI = {
        "median": float(np.median(x)),
        "n": len(x),
        "ci95": None,
        "values": x.tolist(),
    }
    if len(x) > 1 and np.ptp(x) > 0:
        result = stats.bootstrap(
            (x,),
            np.median,
            confidence_level=level,
            n_resamples=BOOTSTRAP_RESAMPLES,
            method="percentile",
            random_state=np.random.default_rng(seed),
        )
        out["ci95"] = [
            float(result.confidence_interval.low),
            float(result.confidence_interval.high),
        ]
    elif len(x) > 1:
        out["ci95"] = [out["median"], out["median"]]
    return out


def by_person(rows: Sequence[TrialRow]) -> dict[str, dict[str, list[TrialRow]]]:
    """participant -> interface -> that person's counted trials, in trial order, numbered from the
    first counted one (a plan's practice trials come first and shift no block of five)."""
    practice = Counter((r["participant"], r["interface"]) for r in rows if r.get("practice"))
    people: dict[str, dict[str, list[TrialRow]]] = {}
    for r in scored(rows):
        shift = practice[(r["participant"], r["interface"])]
        row: TrialRow = {**r, "trial": r["trial"] - shift} if shift else r
        people.setdefault(r["participant"], {}).setdefault(r["interface"], []).append(row)
    for interfaces in people.values():
        for trials in interfaces.values():
            trials.sort(key=lambda r: r["trial"])
    return people


def person_numbers(trials: Sequence[TrialRow]) -> PersonNumbers:
    """One person's own numbers on one interface: first and last five, their ratio, the oracle."""
    errors = np.array([r["error_rms_relative"] for r in trials])
    oracle = [r.get("oracle_error_rms_relative") for r in trials]
    oracle_values = [o for o in oracle if o is not None and np.isfinite(o)]
    first, last = float(errors[:BLOCK].mean()), float(errors[-BLOCK:].mean())
    return {
        "trials": len(errors),
        "first5_mean": first,
        "last5_mean": last,
        "last_over_first": last / max(first, 1e-12),
        "best": float(errors.min()),
        "oracle_error_rms_relative": float(np.mean(oracle_values)) if oracle_values else None,
    }


def blocks(people: dict[str, list[TrialRow]]) -> list[Block]:
    """Per block of five trials: each person's own block mean, then their mean, sd and CI across
    people."""
    n = max(r["trial"] for trials in people.values() for r in trials)
    out: list[Block] = []
    for start in range(1, n + 1, BLOCK):
        inside = [
            [r for r in trials if start <= r["trial"] < start + BLOCK] for trials in people.values()
        ]
        means = [float(np.mean([r["error_rms_relative"] for r in mine])) for mine in inside if mine]
        across = mean_ci(means)
        mean, sd = across["mean"], across["sd"]
        assert mean is not None and sd is not None  # a block exists because someone had a trial
        out.append(
            {
                "trials": [start, min(start + BLOCK - 1, n)],
                "mean": mean,
                "sd": sd,
                "n": across["n"],
                "ci95": across["ci95"],
                "trial_count": sum(map(len, inside)),
            }
        )
    return out


def paired_ratio(
    people: dict[str, dict[str, list[TrialRow]]],
    numerator: str,
    denominator: str,
    measure: Callable[[PersonNumbers], float],
) -> MedianCI | None:
    """The median across people of each person's own ratio numerator/denominator, with its bootstrap
    CI."""
    ratios = [
        measure(person_numbers(ifs[numerator]))
        / max(measure(person_numbers(ifs[denominator])), 1e-12)
        for ifs in people.values()
        if numerator in ifs and denominator in ifs
    ]
    return median_ci(ratios) if ratios else None


def summarize_rows(rows: Sequence[TrialRow]) -> StudySummary:
    """Every person's trials: per interface the blocks, each person's own numbers, ratios across
    people."""
    people = by_person(rows)
    interfaces = sorted({i for ifs in people.values() for i in ifs})
    out: StudySummary = {
        "participants": sorted(people),
        "interfaces": {},
        "per_participant": {},
        "method": {
            "unit": "participant: each spread is across participants of their own means",
            "blocks": "mean of the participants' own block means; sd across participants (ddof 1); "
            "95 % t interval",
            "ratios": "median of per-participant ratios; 95 % percentile bootstrap "
            f"({BOOTSTRAP_RESAMPLES} resamples, seed 0)",
        },
    }
    for pid, ifs in people.items():
        out["per_participant"][pid] = {name: person_numbers(trials) for name, trials in ifs.items()}
    for name in interfaces:
        mine = {pid: ifs[name] for pid, ifs in people.items() if name in ifs}
        numbers = [person_numbers(trials) for trials in mine.values()]
        rows_here = [r for r in rows if r["interface"] == name]
        oracles = [
            n["oracle_error_rms_relative"]
            for n in numbers
            if n["oracle_error_rms_relative"] is not None
        ]
        block_list = blocks(mine)
        out["interfaces"][name] = {
            "participants": len(mine),
            "blocks": block_list,
            "first5_mean": block_list[0]["mean"],
            "last5_mean": block_list[-1]["mean"],
            "first5": mean_ci([n["first5_mean"] for n in numbers]),
            "last5": mean_ci([n["last5_mean"] for n in numbers]),
            "last_over_first": median_ci([n["last_over_first"] for n in numbers]),
            "oracle_error_rms_relative": mean_ci(oracles) if oracles else None,
            "failed_trials": sum(r.get("status") == "failed" for r in rows_here),
        }
    ratio = paired_ratio(people, "direct", "spiral", lambda n: n["last5_mean"])
    if ratio is not None:
        out["direct_over_spiral_last5"] = ratio["median"]
        out["direct_over_spiral"] = ratio
    if "direct" in out["interfaces"] and out["interfaces"]["direct"]["oracle_error_rms_relative"]:
        from playback import FAIR_ORACLE

        worst = max(
            n["direct"]["oracle_error_rms_relative"] or 0.0
            for n in out["per_participant"].values()
            if "direct" in n
        )
        out["fair"] = worst <= FAIR_ORACLE
        out["direct_oracle_worst"] = worst
    return out
