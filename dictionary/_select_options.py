"""The select options, declared once: light to import, so the CLI builds its parameters without the
solver."""

from __future__ import annotations

from dictionary.options import Option, OptionSchema

PAPER_LAMBDA = 0.001
METHODS = ("clarabel", "cvxpy")
TOPK = ("magnitude", "refit", "best", "path")
WARPS = ("none", "dp")

# The paper's rules, where the defaults differ from them: the four largest |x*| with their lasso
# weights, on the demonstration's own timing (the paper's lambda and k are the defaults too).
# `--paper` applies these.
PAPER_RULES = {"topk": "magnitude", "warp": "none"}

# The select options, declared once (the CLI, batch configs and manifests check against this table).
SELECT_OPTIONS = OptionSchema(
    (
        Option(
            "lambda",
            float,
            PAPER_LAMBDA,
            "The paper's lambda, with y and D in metres.",
            attr="lam",
            minimum=0.0,
        ),
        Option(
            "k",
            int,
            4,
            "Bases to keep (the gamepad has four axes).",
            minimum=1,
            maximum=1000,
            short="-k",
        ),
        Option(
            "topk",
            str,
            "best",
            "'best' keeps the k bases with the least refit error (proven by branch and bound); "
            "'magnitude' the k largest |x*| (the paper's rule); 'refit' those, refit by least "
            "squares; 'path' the first k bases on the lasso path, refit.",
            choices=TOPK,
        ),
        Option(
            "max_bases",
            int,
            None,
            "Raise lambda until fewer than N bases are non-zero (the paper's intent: "
            "fewer than ten); the lambda used is reported.",
            minimum=1,
            maximum=100000,
            nullable=True,
        ),
        Option(
            "warp",
            str,
            "dp",
            "'dp': estimate a monotone time warp of the demonstration with the code (dynamic "
            "programming, slopes bounded by --warp-slope); 'none': the demonstration's timing.",
            choices=WARPS,
        ),
        Option(
            "warp_slope",
            float,
            2.0,
            "The warp's largest speed-up or slow-down.",
            minimum=1.0,
            above=True,
            maximum=10.0,
        ),
        Option(
            "method",
            str,
            "clarabel",
            "'clarabel' (working set, fast) or 'cvxpy' (compiled form).",
            choices=METHODS,
        ),
    )
)
