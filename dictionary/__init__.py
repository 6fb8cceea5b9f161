"""The movement database: stored spirals, sparse selection and refinement."""

from __future__ import annotations

from typing import TYPE_CHECKING

from dictionary.lazy import lazy_attributes

# Names are imported on first use: 'pipeline --help' need not load the solver, the simulator or the
# viewer's SDK.
_WHERE = {
    "DatabaseError": "dictionary._errors",
    "InputError": "dictionary._errors",
    "printable": "dictionary._errors",
    "SelectionFile": "dictionary._selection_file",
    "SELECTION_SCHEMA": "dictionary._selection_file",
    "as_flags": "dictionary._errors",
    "LassoProblem": "dictionary._select",
    "MovementDatabase": "dictionary._database",
    "OnlineDictionaryLearning": "dictionary._refine",
    "PAPER_LAMBDA": "dictionary._select_options",
    "PAPER_RULES": "dictionary._select_options",
    "default_family": "dictionary._spirals",
    "SELECT_OPTIONS": "dictionary._select_options",
    "SCHEMA_VERSION": "dictionary._database",
    "Selection": "dictionary._select",
    "Selector": "dictionary._select",
    "SparseSelector": "dictionary._estimator",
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
    "SubsetFit": "dictionary._subsets",
    "best_subset": "dictionary._bnb",
    "certified_best": "dictionary._bnb",
    "search_numpy_s": "dictionary._bnb",
    "walk_numpy_s": "dictionary._path",
    "exact_best": "dictionary._subsets",
    "greedy_support": "dictionary._subsets",
    "swap_search": "dictionary._subsets",
    "dp_warp": "dictionary._warp",
    "POOR_FIT": "dictionary._select",
    "NO_FIT": "dictionary._select",
}

if TYPE_CHECKING:  # the same names, for type checkers (lazy imports hide them)
    from dictionary._bnb import best_subset, certified_best, search_numpy_s
    from dictionary._database import SCHEMA_VERSION, MovementDatabase, load_database
    from dictionary._errors import DatabaseError, InputError, as_flags, printable
    from dictionary._estimator import SparseSelector
    from dictionary._greedy import greedy_residuals
    from dictionary._path import walk_numpy_s
    from dictionary._refine import OnlineDictionaryLearning, total_objective
    from dictionary._select import (
        NO_FIT,
        POOR_FIT,
        LassoProblem,
        Selection,
        Selector,
        kkt_violation,
        lasso_objective,
    )
    from dictionary._select_options import PAPER_LAMBDA, PAPER_RULES, SELECT_OPTIONS
    from dictionary._selection_file import SELECTION_SCHEMA, SelectionFile
    from dictionary._spirals import (
        SpiralFamily,
        default_family,
        family_conditioning,
        generate_family,
        minimum_jerk,
    )
    from dictionary._subsets import SubsetFit, exact_best, greedy_support, swap_search
    from dictionary._warp import dp_warp
    from dictionary.families import (
        FAMILIES,
        Family,
        family_from_dict,
        register_family,
        registered_families,
    )
    from dictionary.families.figure_eight import FigureEights
    from dictionary.families.spiral import Spirals
    from dictionary.files import file_sha256, read_toml, write_atomic


__getattr__, __dir__ = lazy_attributes(globals(), _WHERE)

__all__ = [
    "PAPER_LAMBDA",
    "PAPER_RULES",
    "default_family",
    "SELECT_OPTIONS",
    "SCHEMA_VERSION",
    "DatabaseError",
    "InputError",
    "printable",
    "SelectionFile",
    "SELECTION_SCHEMA",
    "as_flags",
    "LassoProblem",
    "MovementDatabase",
    "OnlineDictionaryLearning",
    "Selection",
    "Selector",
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
    "SubsetFit",
    "best_subset",
    "certified_best",
    "search_numpy_s",
    "walk_numpy_s",
    "exact_best",
    "greedy_support",
    "swap_search",
    "dp_warp",
    "POOR_FIT",
    "NO_FIT",
]
