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

from dictionary import write_atomic
from pipeline._errors import BatchError

PLAN_SCHEMA = 1
INTERFACES = ("spiral", "direct")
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
    """What every participant of a study does; see the module's documentation for the file."""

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
        raise BatchError(f"participant {pid!r} is not in the plan (it holds {known})", field="--participant")

    def to_dict(self) -> dict:
        out = asdict(self)
        return {"schema": PLAN_SCHEMA, **out}

    def save(self, path: Path) -> None:
        write_atomic(path, lambda handle: handle.write((json.dumps(self.to_dict(), indent=1) + "\n").encode()))

    @classmethod
    def load(cls, path: Path) -> StudyPlan:
        """Read a plan file, every field checked; a bad one is one line naming the field."""
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise BatchError(f"{path}: not a study plan ({exc})", hint="write one with 'pipeline study plan'") from None
        try:
            return _parse(data)
        except (KeyError, TypeError, ValueError) as exc:
            raise BatchError(f"{path}: not a study plan ({exc})", hint="write one with 'pipeline study plan'") from None


def _parse(data: dict) -> StudyPlan:
    if data.get("schema") != PLAN_SCHEMA:
        raise ValueError(f"schema is {data.get('schema')!r}, this toolkit reads {PLAN_SCHEMA}")
    interfaces = tuple(str(i) for i in data["interfaces"])
    people = []
    for p in data["participants"]:
        blocks = tuple(Block(str(b["interface"]), str(b["target"])) for b in p["blocks"])
        if sorted(b.interface for b in blocks) != sorted(interfaces):
            raise ValueError(f"participant {p['id']}: blocks must cover {', '.join(interfaces)} once each")
        people.append(Participant(str(p["id"]), tuple(str(o) for o in p["order"]), blocks))
    trials, practice = int(data["trials"]), int(data["practice"])
    if trials < 1 or practice < 0:
        raise ValueError("trials must be at least 1 and practice at least 0")
    return StudyPlan(str(data["selection"]), trials, practice, interfaces, int(data["seed"]), tuple(people))


def make_plan(selection: Path, participants: int, trials: int = 30, practice: int = 3,
              interfaces: tuple[str, ...] = INTERFACES, seed: int = 0) -> StudyPlan:
    """A plan for ``participants`` people: ids P01..., orders from a balanced Latin square, a target each block.

    Parameters
    ----------
    selection : Path
        The SELECTION.json every participant is studied on.
    participants : int
        How many; a multiple of the square's rows (len(interfaces), doubled when odd) balances the order.
    trials, practice : int
        Counted trials per block, and the practice trials before them (recorded, flagged, not counted).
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
        raise BatchError(f"give each interface once, not {','.join(interfaces)!r}", field="--interfaces")
    rows = williams_square(len(interfaces))
    width = max(2, len(str(participants)))
    people = []
    for i in range(participants):
        order = tuple(interfaces[j] for j in rows[i % len(rows)])
        blocks = tuple(Block(name, f"modulated:{seed + SEED_STRIDE * (i + 1) + b}") for b, name in enumerate(order))
        people.append(Participant(f"P{i + 1:0{width}d}", order, blocks))
    return StudyPlan(str(selection), trials, practice, tuple(interfaces), seed, tuple(people))
