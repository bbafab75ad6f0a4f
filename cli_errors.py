"""How every ``chatstitch`` command reports a deliberate failure: one line, the right exit code."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TypeVar

import typer

from chatstitch.errors import ChatStitchError

F = TypeVar("F", bound=Callable)


def user_errors(command: F) -> F:
    """Turn the project's errors into ``error: ...`` on stderr and exit code 2 (input) or 1."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except ChatStitchError as error:
            typer.echo(f"error: {error}", err=True)
            raise typer.Exit(error.exit_code) from None
        except KeyboardInterrupt:
            typer.echo("interrupted; nothing was written", err=True)
            raise typer.Exit(130) from None

    return wrapper  # type: ignore[return-value]
