"""The project's exception types.

Every failure a user can cause or must act on is a ``ChatStitchError`` whose message is one line:
what is wrong, where, and what to do. The CLI prints that line and exits with code 2 for input
errors (``InputError``) and 1 for the rest, never with a traceback.
"""


class ChatStitchError(Exception):
    """Base of every error this project raises on purpose."""

    exit_code = 1


class InputError(ChatStitchError, ValueError):
    """Bad input from the user: a rig file, an image, a number out of range."""

    exit_code = 2


class StitchingError(ChatStitchError):
    """A stitch that could not produce a panorama (too little overlap, no matches, canvas too large)."""
