"""The movement database: stored spirals, sparse selection and refinement."""

from dictionary._database import (
    SCHEMA_VERSION,
    MovementDatabase,
    file_sha256,
    load_database,
    write_atomic,
)
from dictionary._errors import DatabaseError
from dictionary._greedy import greedy_residuals
from dictionary._refine import OnlineDictionaryLearning, RefineResult, total_objective
from dictionary._select import (
    PAPER_LAMBDA,
    LassoProblem,
    Selection,
    SparseSelector,
    kkt_violation,
    lasso_objective,
)
from dictionary._spirals import SpiralFamily, family_conditioning, generate_family, minimum_jerk

__all__ = [
    "PAPER_LAMBDA",
    "SCHEMA_VERSION",
    "DatabaseError",
    "LassoProblem",
    "MovementDatabase",
    "OnlineDictionaryLearning",
    "RefineResult",
    "Selection",
    "SparseSelector",
    "SpiralFamily",
    "family_conditioning",
    "file_sha256",
    "generate_family",
    "greedy_residuals",
    "kkt_violation",
    "lasso_objective",
    "load_database",
    "minimum_jerk",
    "total_objective",
    "write_atomic",
]
