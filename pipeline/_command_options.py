"""The options of play, study run and figures, declared once (the CLI's parameters and checks, and
the library's defaults): light to import, as the other option tables are."""

from __future__ import annotations

from dictionary.options import Option, OptionSchema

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


def auto_as_none(value: object) -> float | None:
    """A number from a table option that also takes 'auto' (derive it: None to the library)."""
    return None if value is None or value == "auto" else float(value)  # type: ignore[arg-type]
