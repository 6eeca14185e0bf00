"""What every command shares: one error-and-warning policy, options generated from the job dataclasses, and the
registration of the per-stage command modules.

Errors. The library raises VinetrainError for bad input; every command shows it as one line `error: ...` on
stderr with exit status 2, and so are usage errors (a bad option value). Warnings of the library
(VinetrainWarning) are shown as `warning: ...`, without Python's file and line. Anything else is a bug and keeps
its traceback.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import importlib
import inspect
import sys
import types
import typing
import warnings
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

import typer
from typer import Abort
from typer._click.exceptions import UsageError  # Typer >= 0.29 vendors Click: its public names lack this one
from typer.core import TyperGroup

from vinetrain.config import field_help
from vinetrain.errors import VinetrainError, VinetrainWarning

F = TypeVar("F", bound=Callable[..., Any])

# One module per pipeline stage; each defines `register(app)`.
STAGE_MODULES = ("synth", "data", "train", "export", "bench", "control", "sim", "vegindex", "ros", "demo")


def fail(message: str, code: int = 2) -> typer.Exit:
    typer.secho(f"error: {message}", err=True, fg=typer.colors.RED)
    return typer.Exit(code=code)


class OneLineErrors(TyperGroup):
    """Usage errors as a single `error:` line naming the command, as for the library's errors."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):  # noqa: ANN001
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except UsageError as exc:
            if exc.ctx is not None and not (args if args is not None else sys.argv[1:]):
                typer.echo(exc.ctx.get_help())  # `vinetrain` alone: the overview, as --help
                sys.exit(0)
            where = exc.ctx.command_path if exc.ctx is not None else "vinetrain"
            typer.secho(f"error: {exc.format_message()} (see `{where} --help`)", err=True, fg=typer.colors.RED)
            sys.exit(2)
        except Abort:
            typer.secho("aborted", err=True)
            sys.exit(130)
        sys.exit(code if isinstance(code, int) else 0)


@contextlib.contextmanager
def _warnings_as_lines() -> Iterator[None]:
    def show(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
        if issubclass(category, VinetrainWarning):
            typer.secho(f"warning: {message}", err=True, fg=typer.colors.YELLOW)
        else:
            original(message, category, filename, lineno, file, line)

    original = warnings.showwarning
    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = original


def handled(func: F) -> F:
    """The shared policy: VinetrainError and OS errors on files as `error: ...` (exit 2), warnings as lines."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with _warnings_as_lines():
            try:
                return func(*args, **kwargs)
            except VinetrainError as exc:
                raise fail(str(exc)) from exc
            except OSError as exc:  # e.g. no space left, a read-only output folder
                if exc.filename is None:
                    raise
                raise fail(f"{exc.filename}: {exc.strerror or exc}") from exc

    return wrapper  # type: ignore[return-value]


def command(app: typer.Typer, name: str, func: Callable[..., Any], **kwargs: Any) -> None:
    """Register `func` as command `name` under the shared error policy."""
    app.command(name, **kwargs)(handled(func))


def register_all(app: typer.Typer) -> None:
    for name in STAGE_MODULES:
        importlib.import_module(f"vinetrain.cli.{name}").register(app)


# --- options generated from a job's dataclass --------------------------------------------------------------

def _option_type(annotation: Any) -> tuple[Any, str]:
    """The Typer type of a field and a hint on its values (choices, lists)."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        return _option_type(next(a for a in args if a is not type(None)))
    if origin is typing.Literal:
        return str, f" One of: {', '.join(map(str, args))}."
    if origin in (list, tuple):
        return str, " Comma-separated."
    return annotation, ""


def config_options(cls: type, *, exclude: tuple[str, ...] = (), rename: dict[str, str] | None = None,
                   panel: str = "Settings") -> Callable[[F], F]:
    """Add one `--option` per field of dataclass `cls` to a command: help and default come from the field, so
    they are written once. The command receives the given ones as `overrides` (a dict, unset options omitted).
    """
    rename = rename or {}
    hints = typing.get_type_hints(cls)

    def decorate(func: F) -> F:
        signature = inspect.signature(func)
        own = [p for p in signature.parameters.values() if p.name != "overrides"]
        generated, list_fields = [], set()
        for field in dataclasses.fields(cls):
            if field.name in exclude:
                continue
            kind, hint = _option_type(hints[field.name])
            if kind is str and hint == " Comma-separated.":
                list_fields.add(field.name)
            default = field.default if field.default is not dataclasses.MISSING else field.default_factory()
            shown = ",".join(default) if isinstance(default, list) else ("unset" if default is None else default)
            flag = rename.get(field.name, "--" + field.name.replace("_", "-"))
            flags = (f"{flag}/--no-{flag[2:]}",) if kind is bool else (flag,)
            option = typer.Option(None, *flags, help=f"{field_help(field)}{hint} (default: {shown})",
                                  rich_help_panel=panel, show_default=False)
            generated.append(inspect.Parameter(field.name, inspect.Parameter.KEYWORD_ONLY, default=option,
                                               annotation=kind | None))
        names = [p.name for p in generated]

        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            overrides = {}
            for name in names:
                value = kwargs.pop(name)
                if value is not None:
                    overrides[name] = [v.strip() for v in value.split(",") if v.strip()] if name in list_fields \
                        else value
            return func(*args, overrides=overrides, **kwargs)

        ordered = sorted(own, key=lambda p: p.kind) + generated
        wrapper.__signature__ = signature.replace(parameters=ordered)  # type: ignore[attr-defined]
        wrapper.__annotations__ = {**{k: v for k, v in func.__annotations__.items() if k != "overrides"},
                                   **{p.name: p.annotation for p in generated}}
        return wrapper  # type: ignore[return-value]

    return decorate


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480): width x height."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError as exc:
        raise VinetrainError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 640x480") from exc
    return width, height


def parse_list(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]
