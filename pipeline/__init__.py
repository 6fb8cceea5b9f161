"""The pipeline: the CLI, database building, batch runs and the end-to-end demo; the only room that knows all three."""

from pipeline._database import build_database, default_database_path, resolve_database
from pipeline._demo import run_demo
from pipeline._play import play_selection, scene_from_selection
from pipeline._select import read_selection, select_demonstration, selection_record

__all__ = [
    "build_database",
    "default_database_path",
    "play_selection",
    "read_selection",
    "resolve_database",
    "run_demo",
    "scene_from_selection",
    "select_demonstration",
    "selection_record",
]
