"""The movement database: stored spirals, sparse selection and refinement."""

from __future__ import annotations

from dictionary.lazy import lazy_attributes

# Names are imported on first use: 'pipeline --help' need not load the solver, the
# simulator or the viewer's SDK.
_WHERE = {
    "DatabaseError": "dictionary._errors",
    "InputError": "dictionary._errors",
    "printable": "dictionary._errors",
    "LassoProblem": "dictionary._select",
    "MovementDatabase": "dictionary._database",
    "OnlineDictionaryLearning": "dictionary._refine",
    "PAPER_LAMBDA": "dictionary._select_options",
    "SELECT_OPTIONS": "dictionary._select_options",
    "SCHEMA_VERSION": "dictionary._database",
    "Selection": "dictionary._select",
    "SparseSelector": "dictionary._select",
    "SpiralFamily": "dictionary._spirals",
    "FAMILIES": "dictionary.families",
    "Family": "dictionary.families",
    "FigureEights": "dictionary.families.figure_eight",
    "Spirals": "dictionary.families.spiral",
    "registered_families": "dictionary.families",
    "family_from_dict": "dictionary.families",
    "register_family": "dictionary.families",
    "family_conditioning": "dictionary._spirals",
    "file_sha256": "dictionary.files",
    "generate_family": "dictionary._spirals",
    "greedy_residuals": "dictionary._greedy",
    "kkt_violation": "dictionary._select",
    "lasso_objective": "dictionary._select",
    "load_database": "dictionary._database",
    "minimum_jerk": "dictionary._spirals",
    "read_toml": "dictionary.files",
    "total_objective": "dictionary._refine",
    "write_atomic": "dictionary.files",
}


__getattr__, __dir__ = lazy_attributes(globals(), _WHERE)

__all__ = [
    "PAPER_LAMBDA",
    "SELECT_OPTIONS",
    "SCHEMA_VERSION",
    "DatabaseError",
    "InputError",
    "printable",
    "LassoProblem",
    "MovementDatabase",
    "OnlineDictionaryLearning",
    "Selection",
    "SparseSelector",
    "SpiralFamily",
    "FAMILIES",
    "Family",
    "FigureEights",
    "Spirals",
    "family_from_dict",
    "registered_families",
    "register_family",
    "family_conditioning",
    "file_sha256",
    "generate_family",
    "greedy_residuals",
    "kkt_violation",
    "lasso_objective",
    "load_database",
    "minimum_jerk",
    "read_toml",
    "total_objective",
    "write_atomic",
]
