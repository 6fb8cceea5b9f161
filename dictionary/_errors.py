"""The error the dictionary raises for bad input: the CLI turns it into one line and exit code 2."""


class DatabaseError(ValueError):
    """A database file, family or selection request that cannot be used, with what to do about it."""
