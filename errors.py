"""The project's exception types.

Every failure a user can cause or must act on is a ``ChatStitchError`` whose message is one line:
what is wrong, where, and what to do. The CLI prints that line and exits with code 2 for input
errors (``InputError``) and 1 for the rest, never with a traceback.
"""

from typing import Any

from pydantic import ValidationError


class ChatStitchError(Exception):
    """Base of every error this project raises on purpose."""

    exit_code = 1


class InputError(ChatStitchError, ValueError):
    """Bad input from the user: a rig file, an image, a number out of range."""

    exit_code = 2


class StitchingError(ChatStitchError):
    """A stitch that could not produce a panorama (too little overlap, no matches, canvas too large)."""


def _short(value: Any) -> str:
    """A short rendering of a user value for an error message."""
    if isinstance(value, float):
        return f"{value:g}"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _worth_showing(value: Any) -> bool:
    """Scalars and short lists help the user; whole objects or long lists only repeat the input."""
    return not isinstance(value, dict) and len(repr(value)) <= 60


def _location(loc: tuple) -> str:
    out = ""
    for piece in loc:
        out += f"[{piece}]" if isinstance(piece, int) else (f".{piece}" if out else str(piece))
    return out


def validation_message(exc: ValidationError, what: str) -> str:
    """One line from a pydantic ``ValidationError``: ``what: field = value: reason; ...``.

    Fields are written as in the input (``cameras[1].K``); the offending value is shown when
    short, so the user sees what was wrong, not only where.
    """
    parts = []
    for err in exc.errors():
        loc = _location(tuple(err.get("loc", ())))
        msg = str(err.get("msg", "invalid")).removeprefix("Value error, ")
        if err.get("type") in ("value_error", "assertion_error") and not loc:
            parts.append(msg)  # a model-level check that already names its fields
        elif "input" in err and _worth_showing(err["input"]) and err.get("type") != "missing":
            parts.append(f"{loc or 'value'} = {_short(err['input'])}: {msg}")
        else:
            parts.append(f"{loc or 'value'}: {msg}")
    return f"{what}: " + "; ".join(parts)
