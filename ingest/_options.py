"""The ingest options, declared once: the CLI, batch configs, manifests and IngestOptions all check
against this."""

from __future__ import annotations

from dictionary.options import Option, OptionSchema
from ingest._units import UNIT_TO_M


def _formats() -> tuple[str, ...]:
    from ingest.formats import format_names

    return format_names()


def _check_axes(spec: object) -> object:
    from ingest._clean import parse_axes  # numpy: loaded when an option is checked, not for --help

    return parse_axes(str(spec))


INGEST_OPTIONS = OptionSchema(
    (
        Option(
            "format",
            str,
            "auto",
            "Recording format, or 'auto' (from the file's first bytes).",
            choices=_formats,
        ),
        Option(
            "topic", str, None, "MCAP topic(s) with the markers, comma-separated.", nullable=True
        ),
        Option("marker", str, "centroid", "Hand marker label(s), comma-separated, or 'centroid'."),
        Option(
            "units",
            str,
            None,
            "Override the file's units.",
            choices=tuple(UNIT_TO_M),
            nullable=True,
        ),
        Option(
            "axes",
            str,
            "x,y,z",
            "Lab axis (signed) for each robot axis, e.g. -z,-x,y.",
            validate=_check_axes,
        ),
        Option(
            "scale",
            float,
            1.0,
            "Scale after conversion to metres, or 'auto' (the database's median extent).",
            minimum=0.0,
            above=True,
            words=("auto",),
        ),
        Option(
            "max_gap",
            float,
            0.25,
            "Longest occlusion to fill.",
            attr="max_gap_s",
            unit="s",
            minimum=0.0,
            maximum=60.0,
        ),
        Option(
            "long_gaps",
            str,
            "refuse",
            "Longer gaps: 'refuse' the file or 'cut' to the longest clean stretch.",
            choices=("refuse", "cut"),
        ),
        Option(
            "rigid", bool, True, "Rebuild a missing LED from the others on the same rigid hand."
        ),
        Option(
            "max_speed",
            float,
            10.0,
            "Outlier limit (0: off).",
            attr="max_speed_m_s",
            unit="m/s",
            minimum=0.0,
        ),
        Option(
            "cutoff",
            float,
            8.0,
            "Low-pass cut-off (0: off).",
            attr="cutoff_hz",
            unit="Hz",
            minimum=0.0,
        ),
        Option(
            "start",
            float,
            None,
            "Movement start (overrides detection).",
            attr="start_s",
            unit="s",
            nullable=True,
        ),
        Option(
            "end",
            float,
            None,
            "Movement end (overrides detection).",
            attr="end_s",
            unit="s",
            nullable=True,
        ),
        Option(
            "align",
            str,
            "database",
            "'database': refine start and stop against the stored movements; "
            "'none': speed thresholds only.",
            choices=("database", "none"),
        ),
        Option(
            "align_window",
            float,
            0.2,
            "How far alignment may move start or stop.",
            attr="align_window_s",
            unit="s",
            minimum=0.0,
            maximum=2.0,
        ),
        Option(
            "origin",
            str,
            "start",
            "'start' (as stored movements) or 'centroid'.",
            choices=("start", "centroid"),
        ),
        Option(
            "timing",
            str,
            "time",
            "Resample evenly in 'time' or along the 'arclength'.",
            choices=("time", "arclength"),
        ),
        Option(
            "raw",
            str,
            "context",
            "Raw markers kept in the file: 'context' (the movement +- --raw-context), "
            "'all' or 'none'.",
            choices=("context", "all", "none"),
        ),
        Option(
            "raw_context",
            float,
            2.0,
            "Raw markers kept either side of the movement.",
            attr="raw_context_s",
            unit="s",
            minimum=0.0,
            maximum=3600.0,
        ),
    )
)
