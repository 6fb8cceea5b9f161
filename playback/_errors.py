"""The error playback raises for bad input: the CLI turns it into one line and exit code 2."""

from dictionary import InputError


class PlaybackError(InputError):
    """A robot description, selection or stick file that cannot be used, with what to do about it.

    Parameters
    ----------
    problem, path, line, field, hint
        As ``dictionary.InputError``.
    """
