"""A study plan: who gets which interface when, on which target, with how much practice.

``pipeline study plan`` writes it once, before anyone is run; ``pipeline
study --plan PLAN --participant P03`` then runs that participant's blocks in
their order. The file is JSON (``PLAN_SCHEMA``):

    {"schema": 1, "selection": "...", "trials": 30, "practice": 3,
     "interfaces": ["spiral", "direct"], "seed": 0,
     "participants": [{"id": "P01", "order": ["spiral", "direct"],
                       "blocks": [{"interface": "spiral", "target": "modulated:1000"}, ...]}, ...]}

The order of interfaces is a balanced Latin square (Williams 1949): every
interface comes in every position equally often and follows every other
interface equally often, over each run of n participants (2n for an odd
number n of interfaces). For two interfaces that is AB, BA. Each block's
target is a reachable modulation of the kept bases, ``modulated:SEED``, with
its own seed, so no participant meets the same target twice and every
participant's targets differ from every other's; seeds come from the plan's
seed, so the plan is reproducible.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict

from pipeline._command_options import PLAN_OPTIONS
from pipeline._errors import BatchError
from playback import registered_interfaces

if TYPE_CHECKING:
    from pipeline._report import Paired

PLAN_SCHEMA = 1
INTERFACES = tuple(PLAN_OPTIONS.default("interfaces").split(","))  # ("spiral", "direct")
SEED_STRIDE = 1000  # a participant's targets: modulated:(seed + SEED_STRIDE * number + block)


def williams_square(n: int) -> list[list[int]]:
    """The rows of a balanced Latin square over n treatments (2n rows when n is odd)."""
    if n < 1:
        raise ValueError("a Latin square needs at least one treatment")
    first, low, high = [0], 1, n - 1
    while len(first) < n:  # 0, 1, n-1, 2, n-2, ...
        first.append(low)
        low += 1
        if len(first) < n:
            first.append(high)
            high -= 1
    rows = [[(v + shift) % n for v in first] for shift in range(n)]
    return rows if n % 2 == 0 else rows + [row[::-1] for row in rows]


@dataclass(frozen=True)
class Block:
    interface: str
    target: str


@dataclass(frozen=True)
class Participant:
    id: str
    order: tuple[str, ...]
    blocks: tuple[Block, ...]


@dataclass(frozen=True)
class StudyPlan:
    """What every participant of a study does; see the module's documentation for the file.

    Attributes
    ----------
    selection : str
        The SELECTION.json every block plays.
    trials : int
        Counted trials per block.
    practice : int
        Practice trials opening each block, recorded and flagged, counted in no statistic.
    interfaces : tuple of str
        The interfaces, in the order the Latin square is built from.
    seed : int
        Where every block's target seed is drawn from.
    participants : tuple of Participant
        Each with an id (P01, ...) and its blocks: an interface and a target (``modulated:SEED``),
        in order.
    """

    selection: str
    trials: int
    practice: int
    interfaces: tuple[str, ...]
    seed: int
    participants: tuple[Participant, ...]

    def participant(self, pid: str) -> Participant:
        for p in self.participants:
            if p.id == pid:
                return p
        known = ", ".join(p.id for p in self.participants)
        raise BatchError(
            f"participant {pid!r} is not in the plan (it holds {known})", field="--participant"
        )

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        return {"schema": PLAN_SCHEMA, **out}

    def save(self, path: Path, power: PowerAnalysis | None = None) -> None:
        """The plan file, atomically; with ``power``, the pilot's answer under that key."""
        from pipeline._select import write_json

        write_json(path, self.to_dict() | ({"power": power} if power is not None else {}))

    @classmethod
    def load(cls, path: Path) -> StudyPlan:
        """Read a plan file, every field checked; a bad one is one line naming the field."""
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise BatchError(
                f"{path}: not a study plan ({exc})", hint="write one with 'pipeline study plan'"
            ) from None
        try:
            return _parse(data)
        except (KeyError, TypeError, ValueError) as exc:
            raise BatchError(
                f"{path}: not a study plan ({exc})", hint="write one with 'pipeline study plan'"
            ) from None


def _parse(data: dict) -> StudyPlan:
    if data.get("schema") != PLAN_SCHEMA:
        raise ValueError(f"schema is {data.get('schema')!r}, this toolkit reads {PLAN_SCHEMA}")
    interfaces = tuple(str(i) for i in data["interfaces"])
    people = []
    for p in data["participants"]:
        blocks = tuple(Block(str(b["interface"]), str(b["target"])) for b in p["blocks"])
        if sorted(b.interface for b in blocks) != sorted(interfaces):
            raise ValueError(
                f"participant {p['id']}: blocks must cover {', '.join(interfaces)} once each"
            )
        people.append(Participant(str(p["id"]), tuple(str(o) for o in p["order"]), blocks))
    trials, practice = int(data["trials"]), int(data["practice"])
    if trials < 1 or practice < 0:
        raise ValueError("trials must be at least 1 and practice at least 0")
    return StudyPlan(
        str(data["selection"]), trials, practice, interfaces, int(data["seed"]), tuple(people)
    )


def make_plan(
    selection: Path,
    participants: int,
    trials: int = PLAN_OPTIONS.default("trials"),
    practice: int = PLAN_OPTIONS.default("practice"),
    interfaces: tuple[str, ...] = INTERFACES,
    seed: int = PLAN_OPTIONS.default("seed"),
) -> StudyPlan:
    """A plan for ``participants`` people: ids P01..., orders from a balanced Latin square, a target
    each block.

    Parameters
    ----------
    selection : Path
        The SELECTION.json every participant is studied on.
    participants : int
        How many; a multiple of the square's rows (len(interfaces), doubled when odd) balances the
        order.
    trials, practice : int
        Counted trials per block, and the practice trials before them (recorded, flagged, not
        counted).
    interfaces : tuple of str
        The interfaces compared, each a block.
    seed : int
        Seeds the targets: block b of participant number i gets ``modulated:(seed + 1000 i + b)``.
    """
    if participants < 1:
        raise BatchError(f"must be at least 1, not {participants}", field="--participants")
    if trials < 1:
        raise BatchError(f"must be at least 1, not {trials}", field="--trials")
    if practice < 0:
        raise BatchError(f"must be 0 or more, not {practice}", field="--practice")
    if len(set(interfaces)) != len(interfaces) or not interfaces:
        raise BatchError(
            f"give each interface once, not {','.join(interfaces)!r}", field="--interfaces"
        )
    known = registered_interfaces()
    unknown = [name for name in interfaces if name not in known]
    if unknown:
        raise BatchError(
            f"no interface {unknown[0]!r}",
            field="--interfaces",
            hint=f"choose among {', '.join(known)}",
        )
    rows = williams_square(len(interfaces))
    width = max(2, len(str(participants)))
    people = []
    for i in range(participants):
        order = tuple(interfaces[j] for j in rows[i % len(rows)])
        blocks = tuple(
            Block(name, f"modulated:{seed + SEED_STRIDE * (i + 1) + b}")
            for b, name in enumerate(order)
        )
        people.append(Participant(f"P{i + 1:0{width}d}", order, blocks))
    return StudyPlan(str(selection), trials, practice, tuple(interfaces), seed, tuple(people))


POWER = 0.8
ALPHA = 0.05


def paired_t_power(dz: float, n: int, alpha: float = ALPHA) -> float:
    """Power of a two-sided paired t-test with n pairs at effect size d_z (the noncentral t)."""
    from scipy import stats

    df = n - 1
    critical = stats.t.ppf(1 - alpha / 2, df)
    shift = dz * n**0.5
    return float(stats.nct.sf(critical, df, shift) + stats.nct.cdf(-critical, df, shift))


def participants_for_power(
    dz: float, power: float = POWER, alpha: float = ALPHA, limit: int = 10_000
) -> int | None:
    """The fewest pairs (at least 2) for which the paired t-test reaches ``power``; None past
    ``limit``."""
    if not dz or not abs(dz) < float("inf"):
        return None if not dz else 2
    for n in range(2, limit + 1):
        if paired_t_power(abs(dz), n, alpha) >= power:
            return n
    return None


class PowerAnalysis(TypedDict):
    """How many participants a plan's direct-against-spiral comparison needs, from a model pilot."""

    pilot_folder: str
    pilot_seeds: int
    cohens_dz: float | None
    alpha: float
    power: float
    participants_needed: int | None
    test: str
    assumption: str
    pilot: Paired


def power_from_model(
    plan: StudyPlan,
    out: Path,
    *,
    seeds: int = PLAN_OPTIONS.default("pilot_seeds"),
    database: Path | None = None,
    status=lambda line: None,
) -> PowerAnalysis:
    """Run the model operator as a pilot on the plan's first ``seeds`` participants' blocks (seed =
    their number), and say how many participants the direct-against-spiral comparison needs for 80 %
    power.

    The model's spread between seeds stands in for the spread between people: an assumption, said in
    the result, not a measurement of people.
    """
    from pipeline._report import _paired
    from pipeline._stats import by_person
    from pipeline._study import StudySettings, TrialRow, run_study

    rows: list[TrialRow] = []
    for number, person in enumerate(plan.participants[:seeds], start=1):
        for block in person.blocks:
            settings = StudySettings(
                selection=plan.selection,
                interface=block.interface,
                operator=f"model:{number}",
                target=block.target,
                trials=plan.trials + plan.practice,
                participant=person.id,
                practice=plan.practice,
            )
            status(f"pilot {person.id}: {block.interface} on {block.target}")
            rows += run_study(
                settings, out / person.id / block.interface, database=database, rrd=False
            ).trials
    comparison = (
        _paired(by_person(rows), "direct", "spiral")
        if set(plan.interfaces) >= {"direct", "spiral"}
        else None
    )
    if comparison is None:
        raise BatchError(
            "the power analysis compares direct and spiral: plan both, with two pilot seeds "
            "or more",
            field="--interfaces",
        )
    dz = comparison["t_test"]["cohens_dz"] if comparison["t_test"] else None
    return {
        "pilot_folder": str(out),
        "pilot_seeds": min(seeds, len(plan.participants)),
        "cohens_dz": dz,
        "alpha": ALPHA,
        "power": POWER,
        "participants_needed": participants_for_power(dz or 0.0),
        "test": "paired t-test, two-sided, on each participant's mean error of the last five "
        "counted trials",
        "assumption": "the model operator's spread between seeds stands in for the spread between "
        "people; people vary more, so treat the number as a lower bound",
        "pilot": comparison,
    }
