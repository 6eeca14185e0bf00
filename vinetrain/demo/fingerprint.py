"""What a demo stage's fingerprint holds besides its settings and inputs: the vinetrain installed and the code the
stage runs, so that neither an upgrade nor an edit of the code lets the demo reuse a stage made by other code.

The version is the installed distribution's, read from its package metadata (what pip installed, not the
`__version__` written in the source); a source tree run without installing it has no metadata and counts as
`<__version__>+source`, which the code hash below then tells apart from one state of the tree to the next.

The code follows one rule, read from the source files and never from what a process happens to have imported: a
stage's code is its stage function (the function that defines its work: its text, and that of the functions of the
same module it names), the vinetrain modules of the objects it names from that module's globals, and every
vinetrain module its imports reach, module-level and deferred imports alike, followed through those modules' own
imports, with the __init__ of each package on the way. A change to any of those files redoes the stage, and, through
the stages' inputs, those that read it; a change elsewhere (another stage's modules, the CLI, the tests) does not.
The rule over-approximates (a module imported but not used on the stage's path counts too) and never misses one:
the stages import no vinetrain module by a computed name.
"""

from __future__ import annotations

import ast
import hashlib
import inspect
import sys
import textwrap
from collections.abc import Callable, Iterable
from importlib import metadata
from pathlib import Path
from types import FunctionType, ModuleType
from typing import Any

import vinetrain

PACKAGE = vinetrain.__name__
ROOT = Path(vinetrain.__file__).parent


def installed_version() -> str:
    """The installed vinetrain's version from its package metadata; `<__version__>+source` when not installed."""
    try:
        return metadata.version(PACKAGE)
    except metadata.PackageNotFoundError:
        return f"{vinetrain.__version__}+source"


def code_hash(work: Callable[..., Any]) -> str:
    """SHA-256 of the code `work` runs by the rule of the module doc: `work` is a stage function, or a function or
    lambda defined inside one (the function it is defined in counts then)."""
    functions = _named_functions(_defining_function(work))
    modules: set[str] = set()
    for function in functions:
        modules |= _names_used(function) | _imports(_parse(_source(function)), function.__module__)
    digest = hashlib.sha256()
    for function in sorted(functions, key=lambda f: f.__qualname__):
        digest.update(f"{function.__module__}.{function.__qualname__}\0{_source(function)}\0".encode())
    for name in sorted(_reached(modules)):
        path = _module_file(name)
        assert path is not None  # _reached keeps only the modules it found a file for
        digest.update(f"{name}\0".encode() + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _defining_function(work: Callable[..., Any]) -> Callable[..., Any]:
    """The module-level function `work` is defined in (itself when it is one)."""
    found: object = sys.modules.get(work.__module__)
    for part in work.__qualname__.split(".<locals>", 1)[0].split("."):
        found = getattr(found, part, None)
    return found if isinstance(found, FunctionType) else work


def _named_functions(function: Callable[..., Any]) -> list[Callable[..., Any]]:
    """`function` and the functions of its own module that it names, and those that they name, once each."""
    found: dict[str, Callable[..., Any]] = {}
    todo = [function]
    while todo:
        current = todo.pop()
        if current.__qualname__ in found:
            continue
        found[current.__qualname__] = current
        namespace = getattr(current, "__globals__", {})
        todo += [value for value in (namespace.get(name) for name in _names(current))
                 if isinstance(value, FunctionType) and value.__module__ == function.__module__]
    return list(found.values())


def _names_used(function: Callable[..., Any]) -> set[str]:
    """The vinetrain modules of what `function` names from its module's globals (a class or function imported at
    the top of the stage's module, or a module)."""
    namespace = getattr(function, "__globals__", {})
    modules = set()
    for name in _names(function):
        value = namespace.get(name)
        module = value.__name__ if isinstance(value, ModuleType) else getattr(value, "__module__", None)
        if isinstance(module, str) and _is_ours(module) and module != function.__module__:
            modules.add(module)
    return modules


def _names(function: Callable[..., Any]) -> set[str]:
    return {node.id for node in ast.walk(_parse(_source(function))) if isinstance(node, ast.Name)}


def _source(function: Callable[..., Any]) -> str:
    return textwrap.dedent(inspect.getsource(function))


def _parse(source: str) -> ast.Module:
    """The syntax tree of `source`; an empty one for a lambda's lines, which parse only with their context (its
    text still counts, and the function it is defined in holds its imports)."""
    try:
        return ast.parse(source)
    except SyntaxError:
        return ast.Module(body=[], type_ignores=[])


def _imports(tree: ast.Module, module: str) -> set[str]:
    """The vinetrain modules that the import statements anywhere in `tree` (of module `module`) name."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if _is_ours(alias.name)}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = module.split(".")[: -node.level]
                base = ".".join([*parent, *([base] if base else [])])
            if _is_ours(base):
                found.add(base)
                # `from vinetrain.core import paper` imports the module vinetrain.core.paper.
                found |= {f"{base}.{alias.name}" for alias in node.names
                          if _module_file(f"{base}.{alias.name}") is not None}
    return found


def _reached(modules: Iterable[str]) -> set[str]:
    """`modules`, their packages, and every vinetrain module their imports reach, those with a source file."""
    reached: set[str] = set()
    todo = list(modules)
    while todo:
        name = todo.pop()
        path = _module_file(name) if name not in reached else None
        if path is None:
            continue
        reached.add(name)
        todo += [".".join(name.split(".")[:k]) for k in range(1, name.count(".") + 1)]
        todo += _imports(ast.parse(path.read_text(encoding="utf-8")), name)
    return reached


def _is_ours(module: str) -> bool:
    return module == PACKAGE or module.startswith(PACKAGE + ".")


def _module_file(name: str) -> Path | None:
    if not _is_ours(name):
        return None
    path = ROOT.joinpath(*name.split(".")[1:])
    for candidate in (path / "__init__.py", path.with_suffix(".py")):
        if candidate.is_file():
            return candidate
    return None
