"""What every command shares: one error-and-warning policy, options generated from the job dataclasses, and the
registration of the per-stage command modules.

Settings. A command with settings builds one dataclass of them (`settings_options`): from its defaults, a YAML
file (`--config`), `--set KEY=VALUE` and one flag per field, all through the type and range checks of
vinetrain.core.config.

Options. `--model`, `--device`, `--overwrite` and `--out` are declared here once (`model_option`, ...), so they
read alike on every command; `--device` and `--overwrite` become the stage's RunOptions. The model is `--model`
everywhere; the commands that took it as their first argument still do (hidden, `old_positional`), for scripts.

Errors. The library raises VinetrainError for bad input; every command shows it as one line `error: ...` on
stderr with exit status 2, and so are usage errors (a bad option value). Warnings of the library
(VinetrainWarning) are shown as `warning: ...`, without Python's file and line. A module of the training extra
missing from a runtime install is named with the extra to install. Anything else is a bug and keeps its
traceback.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import functools
import importlib
import inspect
import sys
import types
import typing
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import typer
from typer import Abort
from typer.core import TyperCommand, TyperGroup

from vinetrain.core.config import SettingsInput, bundled_configs, field_help, parse_assignments
from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.run import RunOptions
from vinetrain.core.scope import command_scope

F = TypeVar("F", bound=Callable[..., Any])
# Typer vendors Click and exports BadParameter but not its base UsageError, which missing and unknown options
# raise too.
UsageError = next(base for base in typer.BadParameter.__mro__ if base.__name__ == "UsageError")

# command name -> the settings dataclass it builds (for the settings reference in docs/)
COMMAND_SETTINGS: dict[str, type] = {}

# One module per pipeline stage; each defines `register(app)`.
STAGE_MODULES = ("synth", "data", "train", "predict", "export", "bench", "control", "sim", "vegindex", "ros", "demo")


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


# Modules of the `train` extra -> the distribution that brings each: a runtime install (`pip install vinetrain`)
# lacks them, and a command that needs one says which extra to install instead of a traceback.
TRAIN_EXTRA_MODULES = {"torch": "torch", "torchvision": "torchvision", "sklearn": "scikit-learn", "onnx": "onnx",
                       "onnxconverter_common": "onnxconverter-common", "onnxslim": "onnxslim",
                       "torch_pruning": "torch-pruning", "matplotlib": "matplotlib"}


def missing_extra_message(exc: ModuleNotFoundError) -> str | None:
    distribution = TRAIN_EXTRA_MODULES.get((exc.name or "").partition(".")[0])
    if distribution is None:
        return None
    return (f"this command needs {distribution}, which is not installed: it comes with the training side, "
            "`pip install 'vinetrain[train]'` (a runtime install runs ONNX models only)")


# A full disk or quota is the environment's fault, never a bug, even where the OS error names no file.
_ENVIRONMENT_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)


def handled(func: F, name: str | None = None) -> F:
    """The shared policy: VinetrainError and OS errors on files as `error: ...` (exit 2), warnings as lines;
    the command runs in its own scope (`name`: what core.scope knows it as)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with _warnings_as_lines(), command_scope(name or func.__name__):
            try:
                return func(*args, **kwargs)
            except VinetrainError as exc:
                raise fail(str(exc)) from exc
            except ModuleNotFoundError as exc:
                message = missing_extra_message(exc)
                if message is None:
                    raise
                raise fail(message) from exc
            except OSError as exc:  # e.g. no space left, a read-only output folder
                if exc.filename is None and exc.errno not in _ENVIRONMENT_ERRNOS:
                    raise
                where = exc.filename if exc.filename is not None else "writing an output"
                raise fail(f"{where}: {exc.strerror or exc}") from exc

    return wrapper  # type: ignore[return-value]


class _Command(TyperCommand):
    """A hidden argument (an old spelling kept for scripts, `old_positional`) stays out of the usage line too."""

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if not getattr(param, "hidden", False):
                pieces.extend(param.get_usage_pieces(ctx))
        return pieces


def command(app: typer.Typer, name: str, func: Callable[..., Any], **kwargs: Any) -> None:
    """Register `func` as command `name` under the shared error policy."""
    if hasattr(func, "settings_class"):
        COMMAND_SETTINGS[name] = func.settings_class
    app.command(name, cls=_Command, **kwargs)(handled(func, name))


def register_all(app: typer.Typer) -> None:
    for name in STAGE_MODULES:
        importlib.import_module(f"vinetrain.cli.{name}").register(app)


# --- the options every command spells alike: each declared here once ------------------------------------------

def device_option(what: str = "the network") -> Any:
    return typer.Option(RunOptions.device, "--device", help=f"Where {what} runs: auto (a CUDA GPU when PyTorch or ONNX "
                        "Runtime has one, else the CPU), cpu, cuda or cuda:N.")


def overwrite_option() -> Any:
    return typer.Option(RunOptions.overwrite, "--overwrite/--no-overwrite", help="Replace outputs that exist "
                        "(refused otherwise, before any work); inputs are never replaced.")


def out_option(help: str, *, required: bool = True, default: Path | None = None) -> Any:
    return typer.Option(... if required else default, "--out", "-o", help=help)


MODEL_HELP = "Checkpoint (.pt from `vinetrain train`) or ONNX file (from `vinetrain export`)"


def model_option(purpose: str = "", *, required: bool = False) -> Any:
    """`--model`, the one way every command is given its model (`purpose`: what it does with it, e.g. 'that
    segments --rgb'). Not required by Click where an old positional spelling may give it instead
    (`given_model`)."""
    return typer.Option(... if required else None, "--model", "-m",
                        help=f"{MODEL_HELP}{' ' + purpose if purpose else ''}.")


def old_positional() -> Any:
    """A positional argument kept, hidden, from a command's spelling before the option that replaced it (the
    model before --model, synth's OUT before --out), so that scripts written for it still run."""
    return typer.Argument(None, hidden=True, show_default=False, metavar="")


def given(flag: str, option: Path | None, positional: Path | None, what: str) -> Path:
    """The value of `flag` on a command that also takes it, for old scripts, as a positional: one of them."""
    if option is not None and positional is not None and option != positional:
        raise VinetrainError(f"{flag} {option} and the positional {positional}: give it once, as {flag}")
    value = option if option is not None else positional
    if value is None:
        raise VinetrainError(f"{flag}: {what} is required")
    return value


def given_model(option: Path | None, positional: Path | None) -> Path:
    return given("--model", option, positional, "a model (a checkpoint or an ONNX file)")


def model_then_input(option: Path | None, first: Path | None, second: Path | None, name: str) -> tuple[Path, Path]:
    """The model and the input of a command whose old spelling was `CMD MODEL INPUT`: with two positionals the
    first is the model, with one it is the input (`CMD --model M INPUT`)."""
    if second is not None:
        return given_model(option, first), second
    if first is None:
        raise VinetrainError(f"missing argument {name}")
    return given_model(option, None), first


# --- a command's settings object: --config FILE, --set KEY=VALUE and one flag per field --------------------------

def _option_type(annotation: Any) -> tuple[Any, str]:
    """The Typer type of a field and a hint on its values. A list's flag takes "a,b", which from_mapping splits as
    it does a config file's or --set's "a,b" (or reads [a, b])."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        return _option_type(next(a for a in args if a is not type(None)))
    if origin is typing.Literal:
        return str, f" One of: {', '.join(map(str, args))}."
    if origin in (list, tuple):
        return str, " Comma-separated."
    return annotation, ""


# The default of a command's `settings` parameter, never used: settings_options always passes the SettingsInput
# (and hides the parameter from Typer). A command declares `settings: SettingsInput = common.SETTINGS`.
SETTINGS = typing.cast(SettingsInput, None)


def settings_options(cls: type, *, exclude: tuple[str, ...] = (), rename: dict[str, str] | None = None,
                     panel: str = "Settings") -> Callable[[F], F]:
    """Give a command its settings object: `--config FILE`, `--set KEY=VALUE` and one `--option` per field of
    dataclass `cls` (help and default come from the field, so they are written once). The command receives a
    `settings` SettingsInput; its `build()` validates every value, from the file or the command line, alike.
    Precedence: the defaults, then the file, then --set, then the flags.
    """
    rename = rename or {}
    hints = typing.get_type_hints(cls)

    def decorate(func: F) -> F:
        signature = inspect.signature(func)
        own = [p for p in signature.parameters.values() if p.name != "settings"]
        generated = []
        for field in dataclasses.fields(cls):
            if field.name in exclude:
                continue
            kind, hint = _option_type(hints[field.name])
            default = field.default_factory() if callable(field.default_factory) else field.default
            shown = ",".join(map(str, default)) if isinstance(default, list | tuple) else \
                ("unset" if default is None else default)
            flag = rename.get(field.name, "--" + field.name.replace("_", "-"))
            flags = (f"{flag}/--no-{flag[2:]}",) if kind is bool else (flag,)
            option = typer.Option(None, *flags, help=f"{field_help(field)}{hint} (default: {shown})",
                                  rich_help_panel=panel, show_default=False)
            generated.append(inspect.Parameter(field.name, inspect.Parameter.KEYWORD_ONLY, default=option,
                                               annotation=kind | None))
        example = dataclasses.fields(cls)[0]
        bundled = ", ".join(name.removesuffix(".yaml") for name in bundled_configs())
        generated += [
            inspect.Parameter("config_file", inspect.Parameter.KEYWORD_ONLY, annotation=str | None,
                              default=typer.Option(None, "--config", rich_help_panel=panel, show_default=False,
                                                   help="YAML file of these settings, or a bundled config by name "
                                                   f"({bundled}); --set and the flags override "
                                                   "it.")),
            inspect.Parameter("assignments", inspect.Parameter.KEYWORD_ONLY, annotation=list[str] | None,
                              default=typer.Option(None, "--set", metavar="KEY=VALUE", rich_help_panel=panel,
                                                   show_default=False, help="Set any setting above, the value read "
                                                   f"as YAML (e.g. --set {example.name}=...); repeat it for "
                                                   "several.")),
        ]
        names = [p.name for p in generated[:-2]]

        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            path, assignments = kwargs.pop("config_file"), kwargs.pop("assignments")
            overrides = parse_assignments(assignments or [])
            for name in names:
                value = kwargs.pop(name)
                if value is not None:
                    overrides[name] = value
            return func(*args, settings=SettingsInput(cls, path, overrides), **kwargs)

        ordered = sorted(own, key=lambda p: p.kind) + generated
        wrapper.__signature__ = signature.replace(parameters=ordered)  # type: ignore[attr-defined]
        wrapper.__annotations__ = {**{k: v for k, v in func.__annotations__.items() if k != "settings"},
                                   **{p.name: p.annotation for p in generated}}
        wrapper.settings_class = cls  # type: ignore[attr-defined]
        return wrapper  # type: ignore[return-value]

    return decorate


def setting_help(cls: type, name: str) -> str:
    """The help text of setting `name` of dataclass `cls`, for an option declared by hand."""
    return field_help(next(field for field in dataclasses.fields(cls) if field.name == name))


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480): width x height."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError as exc:
        raise VinetrainError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 640x480") from exc
    return width, height
