"""The pipeline: the CLI, database building, batch runs and the end-to-end demo; the only room that
knows all three."""

from __future__ import annotations

from typing import TYPE_CHECKING

from dictionary.lazy import lazy_attributes

__version__ = "0.1.0"

# Names are imported on first use: 'pipeline --help' need not load the solver, the simulator or the
# viewer's SDK.
_WHERE = {
    "RefineSettings": "pipeline._refine",
    "build_database": "pipeline._database",
    "refine_database": "pipeline._refine",
    "RefineReport": "pipeline._refine",
    "run_batch": "pipeline._batch",
    "BatchRow": "pipeline._batch_tables",
    "discover": "pipeline._batch_jobs",
    "summarise": "pipeline._review",
    "ReviewSummary": "pipeline._review",
    "default_database_path": "pipeline._database",
    "play_selection": "pipeline._play",
    "read_selection": "pipeline._select",
    "resolve_database": "pipeline._database",
    "run_demo": "pipeline._demo",
    "DemoResult": "pipeline._demo",
    "samples_dir": "pipeline._demo",
    "SAMPLE_OPTIONS": "pipeline._demo",
    "SelectionFile": "dictionary",
    "scene_from_selection": "pipeline._play",
    "select_demonstration": "pipeline._select",
    "selection_record": "pipeline._select",
    "StudyPlan": "pipeline._plan",
    "make_plan": "pipeline._plan",
    "report_stats": "pipeline._report",
    "study_report": "pipeline._report",
}

if TYPE_CHECKING:  # the same names, for type checkers (lazy imports hide them)
    from dictionary import SelectionFile
    from pipeline._batch import run_batch
    from pipeline._batch_jobs import discover
    from pipeline._batch_tables import BatchRow
    from pipeline._database import build_database, default_database_path, resolve_database
    from pipeline._demo import SAMPLE_OPTIONS, DemoResult, run_demo, samples_dir
    from pipeline._plan import StudyPlan, make_plan
    from pipeline._play import play_selection, scene_from_selection
    from pipeline._refine import RefineReport, RefineSettings, refine_database
    from pipeline._report import report_stats, study_report
    from pipeline._review import ReviewSummary, summarise
    from pipeline._select import read_selection, select_demonstration, selection_record


__getattr__, __dir__ = lazy_attributes(globals(), _WHERE)


def main() -> None:
    """The ``pipeline`` command. ``--version`` answers before the CLI (typer, the option tables) is
    loaded."""
    import sys

    if sys.argv[1:] == ["--version"]:
        print(f"spiralkit {__version__}")
        return
    from pipeline.cli import main as cli_main

    cli_main()


__all__ = [
    "__version__",
    "main",
    "RefineSettings",
    "refine_database",
    "RefineReport",
    "run_batch",
    "BatchRow",
    "discover",
    "summarise",
    "ReviewSummary",
    "build_database",
    "default_database_path",
    "play_selection",
    "read_selection",
    "resolve_database",
    "run_demo",
    "DemoResult",
    "samples_dir",
    "SAMPLE_OPTIONS",
    "SelectionFile",
    "scene_from_selection",
    "select_demonstration",
    "selection_record",
    "StudyPlan",
    "make_plan",
    "report_stats",
    "study_report",
]
