"""What every command shares: error handling, and registration of the per-stage command modules."""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from typing import Any, TypeVar

import typer

from vinetrain.errors import VinetrainError

F = TypeVar("F", bound=Callable[..., Any])

# One module per pipeline stage; each defines `register(app)`. A module that does not exist yet is skipped.
STAGE_MODULES = ("synth", "data", "train", "demo")


def reports_errors(func: F) -> F:
    """Turn a VinetrainError into `error: <message>` on stderr and exit status 2, without a traceback."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except VinetrainError as exc:
            typer.secho(f"error: {exc}", err=True, fg=typer.colors.RED)
            raise typer.Exit(code=2) from exc

    return wrapper  # type: ignore[return-value]


def register_all(app: typer.Typer) -> None:
    for name in STAGE_MODULES:
        try:
            module = importlib.import_module(f"vinetrain.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"vinetrain.cli.{name}":
                continue
            raise
        module.register(app)


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480): width x height."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError as exc:
        raise VinetrainError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 640x480") from exc
    if width < 16 or height < 16:
        raise VinetrainError(f"--size {text!r}: width and height must be at least 16 pixels")
    return width, height


def parse_list(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]
