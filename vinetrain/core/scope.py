"""The command running now and the setting files it has read, for the one output check (vinetrain.core.io).

A config file, a recipe or a replayed CSV is read deep inside a command, where the output check cannot see it;
each reader notes it here, and `check_outputs` takes every noted file as an input, so that no output replaces or
deletes one. The CLI opens one scope per command; outside a scope (the Python API) nothing is noted and the
inputs a caller passes are the only ones.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator
from pathlib import Path

_COMMAND: contextvars.ContextVar[str | None] = contextvars.ContextVar("vinetrain_command", default=None)
_READ: contextvars.ContextVar[list[Path] | None] = contextvars.ContextVar("vinetrain_read", default=None)


@contextlib.contextmanager
def command_scope(name: str) -> Iterator[None]:
    """Within: `name` is the running command, and the files noted by `note_input` are its inputs."""
    command, read = _COMMAND.set(name), _READ.set([])
    try:
        yield
    finally:
        _READ.reset(read)
        _COMMAND.reset(command)


def current_command() -> str | None:
    return _COMMAND.get()


def note_input(path: str | Path) -> None:
    read = _READ.get()
    if read is not None:
        read.append(Path(path))


def inputs_read() -> list[Path]:
    return list(_READ.get() or ())
