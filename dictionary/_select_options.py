"""The select options, declared once: light to import, so the CLI builds its parameters without the solver."""

from __future__ import annotations

from dictionary.options import Option, OptionSchema

PAPER_LAMBDA = 0.001
METHODS = ("clarabel", "cvxpy")
TOPK = ("magnitude", "refit")

# The select options, declared once (the CLI, batch configs and manifests check against this table).
SELECT_OPTIONS = OptionSchema((
    Option("lambda", float, PAPER_LAMBDA, "The paper's lambda, with y and D in metres.", attr="lam", minimum=0.0),
    Option("k", int, 4, "Bases to keep (the gamepad has four axes).", minimum=1, maximum=1000, short="-k"),
    Option("topk", str, "magnitude", "'magnitude' keeps the k largest |x*| (the paper); 'refit' refits their "
           "weights by least squares.", choices=TOPK),
    Option("method", str, "clarabel", "'clarabel' (working set, fast) or 'cvxpy' (compiled form).", choices=METHODS),
))
