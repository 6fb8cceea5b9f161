"""The pipeline's own input error (the stages have theirs: IngestError, DatabaseError, PlaybackError)."""


class BatchError(ValueError):
    """The batch cannot run: a bad dataset, manifest or configuration."""
