"""The options of every command but ingest and select (whose tables live with their rooms),
declared once: the CLI's parameters and checks, and the library's defaults. Light to import, as the
other option tables are."""

from __future__ import annotations

from dictionary import PAPER_LAMBDA
from dictionary.options import Option, OptionSchema

DATABASE_OPTIONS = OptionSchema(
    (
        Option(
            "samples",
            int,
            200,
            "Samples per spiral.",
            short="-m",
            minimum=10,
            maximum=100_000,
        ),
    )
)

REFINE_OPTIONS = OptionSchema(
    (
        Option(
            "lambda",
            float,
            PAPER_LAMBDA,
            "The lasso's lambda for the codes.",
            attr="lam",
            unit="m",
            minimum=0.0,
        ),
        Option("passes", int, 10, "Passes over the demonstrations.", minimum=1, maximum=10_000),
        Option(
            "anchor",
            float,
            1.0,
            "How strongly atoms stay at their stored values (the starting atoms' weight).",
            minimum=0.0,
        ),
        Option("seed", int, 0, "Order of the demonstrations.", minimum=0),
    )
)

BATCH_RUN_OPTIONS = OptionSchema(
    (Option("workers", int, 1, "Local worker processes.", minimum=1, maximum=1024),)
)

GAMEPAD_OPTIONS = OptionSchema(
    (
        Option(
            "watch",
            float,
            0.0,
            "Show the first pad's axes and buttons live for this many seconds (0: just list).",
            unit="s",
            minimum=0.0,
        ),
    )
)

PLAN_OPTIONS = OptionSchema(
    (
        Option("trials", int, 30, "Counted trials per block.", minimum=1, maximum=100_000),
        Option(
            "practice",
            int,
            3,
            "Practice trials before each block's counted ones (recorded, flagged, not counted).",
            minimum=0,
            maximum=1000,
        ),
        Option(
            "interfaces",
            str,
            "spiral,direct",
            "The interfaces compared, comma-separated; their order per participant is a balanced "
            "Latin square.",
        ),
        Option("seed", int, 0, "Seeds every block's target.", minimum=0),
        Option(
            "pilot_seeds",
            int,
            4,
            "With --power: model operators in the pilot (2 or more).",
            minimum=1,
            maximum=1000,
        ),
    )
)

PLAY_OPTIONS = OptionSchema(
    (
        Option(
            "gain",
            float,
            None,
            "Full deflection changes a weight by gain * |weight| (default: the mapping's).",
            minimum=0.0,
            maximum=100.0,
            nullable=True,
        ),
        Option(
            "duration",
            float,
            None,
            "Stop a live session after this many seconds.",
            attr="duration_s",
            unit="s",
            minimum=0.0,
            above=True,
            nullable=True,
        ),
        Option(
            "speed",
            float,
            0.1,
            "Direct interface: hand speed at full deflection.",
            attr="speed_m_s",
            unit="m/s",
            minimum=0.0,
            above=True,
            maximum=10.0,
        ),
    )
)

STUDY_OPTIONS = OptionSchema(
    (
        Option("trials", int, 30, "Trials per interface.", minimum=1, maximum=100_000),
        Option("participant", str, "P01", "Participant id, e.g. P03."),
        Option(
            "speed",
            float,
            "auto",
            "Direct interface: hand speed per axis at full deflection; 'auto' derives it from the "
            "robot's joint velocity limits.",
            attr="speed_m_s",
            unit="m/s",
            minimum=1e-6,
            maximum=10.0,
            words=("auto",),
        ),
        Option(
            "time_scale",
            float,
            "auto",
            "Direct interface: the cursor takes the target's duration times this; 'auto' stretches "
            "it just enough for the speed to follow the target.",
            minimum=0.1,
            maximum=100.0,
            words=("auto",),
        ),
    )
)

FIGURES_OPTIONS = OptionSchema(
    (
        Option(
            "operators",
            int,
            10,
            "Model operators (seeds 0..N-1) for Fig. 6 and 7.",
            minimum=1,
            maximum=1000,
        ),
        Option("trials", int, 30, "Trials per study.", minimum=1, maximum=100_000),
        Option("workers", int, 2, "Studies run at once (processes).", minimum=1, maximum=256),
    )
)


# every table of this module, for the CLI's messages (a name that is in several means one flag)
COMMAND_OPTIONS = (
    *DATABASE_OPTIONS,
    *REFINE_OPTIONS,
    *BATCH_RUN_OPTIONS,
    *GAMEPAD_OPTIONS,
    *PLAN_OPTIONS,
    *PLAY_OPTIONS,
    *STUDY_OPTIONS,
    *FIGURES_OPTIONS,
)


def auto_as_none(value: object) -> float | None:
    """A number from a table option that also takes 'auto' (derive it: None to the library)."""
    return None if value is None or value == "auto" else float(value)  # type: ignore[arg-type]
