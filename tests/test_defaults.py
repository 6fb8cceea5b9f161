"""Each default the CLI shows is the library's: a Python caller and a shell user get the same
run."""

import dataclasses
import inspect

import pytest
import typer


def _cli_defaults(*path: str) -> dict:
    from pipeline.cli import app

    command = typer.main.get_command(app)
    for name in path:
        command = command.commands[name]  # type: ignore[attr-defined]
    return {p.name: p.default for p in command.params}


def _signature_defaults(function) -> dict:
    return {
        name: p.default
        for name, p in inspect.signature(function).parameters.items()
        if p.default is not inspect.Parameter.empty
    }


def _field_defaults(cls) -> dict:
    return {
        f.name: f.default for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING
    }


def _value(default):
    return getattr(default, "value", default)  # an enum choice: its value


def _pairs():
    from dictionary import SparseSelector
    from ingest import IngestOptions
    from pipeline import build_database
    from pipeline._batch import run_batch
    from pipeline._demo import run_demo
    from pipeline._figures import make_figures
    from pipeline._plan import make_plan, power_from_model
    from pipeline._play import play_selection
    from pipeline._refine import RefineSettings
    from pipeline._study import StudySettings
    from playback import DirectInterface

    plan = _signature_defaults(make_plan)
    return [
        (
            ("play",),
            {
                "interface": "interface",
                "speed_option": "speed_m_s",
                "compression": "compression",
                "timing": "timing",
            },
            _signature_defaults(play_selection),
        ),
        (("play",), {"speed_option": "speed_m_s"}, _signature_defaults(DirectInterface)),
        (
            ("study", "run"),
            {"trials_option": "trials", "participant_option": "participant"},
            _field_defaults(StudySettings),
        ),
        (
            ("study", "plan"),
            {"trials_option": "trials", "practice_option": "practice", "seed_option": "seed"},
            plan,
        ),
        (
            ("study", "plan"),
            {"interfaces_option": "interfaces"},
            {"interfaces": ",".join(plan["interfaces"])},
        ),
        (("study", "plan"), {"pilot_seeds_option": "seeds"}, _signature_defaults(power_from_model)),
        (("batch",), {"workers_option": "workers"}, _signature_defaults(run_batch)),
        (
            ("figures",),
            {
                "operators_option": "operators",
                "trials_option": "trials",
                "workers_option": "workers",
            },
            _signature_defaults(make_figures),
        ),
        (("demo",), {"sample": "sample"}, _signature_defaults(run_demo)),
        (
            ("database", "build"),
            {"samples_option": "samples"},
            _signature_defaults(build_database),
        ),
        (
            ("refine",),
            {
                "lambda_option": "lam",
                "passes_option": "passes",
                "anchor_option": "anchor",
                "seed_option": "seed",
            },
            _field_defaults(RefineSettings),
        ),
        (
            ("select",),
            {
                "lambda_option": "lam",
                "k_option": "k",
                "topk_option": "topk",
                "warp_option": "warp",
                "warp_slope_option": "warp_slope",
                "max_bases_option": "max_bases",
                "method_option": "method",
            },
            SparseSelector().get_params(),
        ),
        (
            ("ingest",),
            {
                "marker_option": "marker",
                "max_gap_option": "max_gap_s",
                "cutoff_option": "cutoff_hz",
                "scale_option": "scale",
                "align_option": "align",
                "raw_option": "raw",
            },
            _field_defaults(IngestOptions),
        ),
    ]


@pytest.mark.parametrize("index", range(13))
def test_the_cli_and_the_library_default_to_the_same_values(index):
    path, names, library = _pairs()[index]
    shown = _cli_defaults(*path)
    for cli_name, library_name in names.items():
        cli, lib = _value(shown[cli_name]), library[library_name]
        # an option that also takes a word: "1.0"
        if isinstance(lib, float) and isinstance(cli, str):
            cli = float(cli)
        assert cli == lib, (path, cli_name, cli, lib)
