"""The pipeline's own input error (the stages have theirs: IngestError, DatabaseError,
PlaybackError)."""

from dictionary import InputError


class BatchError(InputError):
    """The batch cannot run: a bad dataset, manifest or configuration."""
