"""Job settings as dataclasses, loaded from YAML with command-line overrides.

Each job declares its own dataclass next to the code that uses it, with every field made by `setting(default,
help)`: the default and the help text are written once, and the CLI generates one option per field from them
(vinetrain.cli.common.settings_options), beside `--config FILE` and `--set KEY=VALUE`. Each dataclass checks its
ranges on construction (`at_least`, `in_range`), naming the parameter, the value and the allowed range. This
module fills one from a YAML file and a dict of overrides, refusing unknown keys and wrongly typed values with a
message that names the file and the key.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import json
import re
import types
import typing
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml

from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.scope import note_input

C = TypeVar("C")
HELP = "help"  # dataclass field metadata key of a setting's one-line description


def setting(default: Any = dataclasses.MISSING, help: str = "", *, factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with its help text (shown by `--help` and the config reference)."""
    return dataclasses.field(default=default, default_factory=factory, metadata={HELP: help})


def field_help(field: dataclasses.Field) -> str:
    return field.metadata.get(HELP, "")


def at_least(source: str, name: str, value: float, minimum: float) -> None:
    if value < minimum:
        raise VinetrainError(f"{source}: {name} = {value!r} is out of range (at least {minimum})")


def in_range(source: str, name: str, value: float, low: float, high: float, *, low_open: bool = False,
             high_open: bool = False) -> None:
    """Refuse `value` outside [low, high]; `low_open` / `high_open` exclude the end points."""
    too_low = value <= low if low_open else value < low
    too_high = value >= high if high_open else value > high
    if too_low or too_high or value != value:  # value != value: NaN
        interval = f"{'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
        raise VinetrainError(f"{source}: {name} = {value!r} is out of range {interval}")


def one_of(source: str, name: str, value: Any, choices: Sequence[Any]) -> None:
    if value not in choices:
        raise VinetrainError(f"{source}: {name} = {value!r} is not one of {', '.join(map(str, choices))}")


def check_choices(source: str, settings: object) -> None:
    """Check a settings object's values against what its fields declare: a `Literal` field (optional or not, or a
    list of them) takes only its choices, and a list field a list, not a string (whose items would be its
    characters). The annotation is the one statement of the choices: a class calls this in its __post_init__, so
    that an object built in Python meets the checks a config file's values meet in `from_mapping`."""
    hints = typing.get_type_hints(type(settings))
    for field in dataclasses.fields(settings):  # type: ignore[arg-type]  # any settings dataclass
        _check_declared(source, field.name, getattr(settings, field.name), hints[field.name])


def _check_declared(source: str, name: str, value: Any, annotation: Any) -> None:
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in args if a is not type(None)]
        if len(options) == 1 and value is not None:
            _check_declared(source, name, value, options[0])
    elif origin is typing.Literal:
        one_of(source, name, value, args)
    elif origin in (list, tuple) and args:
        if not isinstance(value, list | tuple):
            raise VinetrainError(f"{source}: {name}: expected a list, got {value!r}")
        for i, item in enumerate(value):
            _check_declared(source, f"{name}[{i}]", item, args[0])


def _list_items(text: str, item_type: Any) -> list[Any]:
    """A list setting given as one string, "a, b": as a flag gives it, or a config file written when the setting
    was a comma-separated string. Items of a text type stay text; others are read as YAML scalars ("5" -> 5)."""
    parts = [part.strip() for part in text.split(",") if part.strip()]
    text_items = item_type is str or (typing.get_origin(item_type) is typing.Literal
                                      and all(isinstance(a, str) for a in typing.get_args(item_type)))
    return parts if text_items else [load_yaml(part) for part in parts]


def _coerce(value: Any, annotation: Any, where: str) -> Any:
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for option in (a for a in args if a is not type(None)):
            try:
                return _coerce(value, option, where)
            except VinetrainError as exc:
                errors.append(str(exc))
        raise VinetrainError(errors[0] if errors else f"{where}: unexpected value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise VinetrainError(f"{where} = {value!r} is not one of {', '.join(map(str, args))}")
        return value
    if origin in (list, tuple):
        item_type = args[0] if args else Any
        if isinstance(value, str):
            value = _list_items(value, item_type)
        if not isinstance(value, list | tuple):
            raise VinetrainError(f"{where}: expected a list, got {value!r}")
        items = [_coerce(v, item_type, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if annotation is bool:
        if isinstance(value, bool):
            return value
        raise VinetrainError(f"{where}: expected true or false, got {value!r}")
    if annotation is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise VinetrainError(f"{where}: expected an integer, got {value!r}")
    if annotation is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        raise VinetrainError(f"{where}: expected a number, got {value!r}")
    if annotation is str:
        if isinstance(value, str):
            return value
        raise VinetrainError(f"{where}: expected a string, got {value!r}")
    return value


def from_mapping(cls: type[C], values: Mapping[str, Any], source: str = "config") -> C:
    """Build dataclass `cls` from `values`; unknown keys and bad types raise VinetrainError."""
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - fields)
    if unknown:
        raise VinetrainError(
            f"{source}: unknown key(s) {', '.join(unknown)}; known keys are {', '.join(sorted(fields))}"
        )
    kwargs = {name: _coerce(value, hints[name], f"{source}: {name}") for name, value in values.items()}
    return cls(**kwargs)


BUNDLED = "vinetrain.configs"


def bundled_configs() -> list[str]:
    """Names of the configs shipped with vinetrain (the checkout's configs/ folder)."""
    return sorted(p.name for p in importlib.resources.files(BUNDLED).iterdir() if p.name.endswith(".yaml"))


def find_config(value: str | Path) -> Path:
    """`value` when it is an existing file, else the bundled config of that name ('train_demo' or
    'train_demo.yaml'), so an installed vinetrain finds its configs wherever it runs."""
    path = Path(value)
    if path.is_file():
        return path
    name = path.name if path.suffix == ".yaml" else f"{path.name}.yaml"
    bundled = importlib.resources.files(BUNDLED) / name
    if len(path.parts) <= 2 and bundled.is_file():  # 'train_demo' or 'configs/train_demo.yaml'
        return Path(str(bundled))
    raise VinetrainError(f"{value}: config file not found (bundled configs: {', '.join(bundled_configs())})")


RECORD_PREFIX = "# settings: "  # the first line of a CSV output that records its settings (as JSON)


def record_comment(record: Mapping[str, Any]) -> str:
    """The comment line (for `core.io.write_csv`, which adds the "# ") that records settings in a CSV output."""
    return f"{RECORD_PREFIX[2:]}{json.dumps(dict(record))}"


class _SettingsLoader(yaml.SafeLoader):
    """The one loader of config files and --set values. YAML 1.1, as PyYAML reads it, takes 5e-4 (no dot) for a
    string; settings read it as the number it is, as the flags do (`--lr 5e-4`). A key given twice is refused:
    PyYAML would keep the last without a word."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: list[Any] = []
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"key {key!r} is given twice", key_node.start_mark)
            seen.append(key)
        return super().construct_mapping(node, deep)


_SettingsLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"), list("-+0123456789"))


def load_yaml(text: str) -> Any:
    return yaml.load(text, Loader=_SettingsLoader)  # noqa: S506 (a SafeLoader)


def read_config_file(path: str | Path) -> tuple[dict[str, Any], str]:
    """The mapping a config file holds (a file, or a bundled config by name) and the name it is known by.

    A YAML file; or an output that recorded the settings it was made with, to replay it: a CSV whose first line
    is `# settings: {...}`, or a JSON file with a `settings` object.
    """
    path = find_config(path)
    note_input(path)  # no output of the command may replace it
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise VinetrainError(f"{path}: cannot read config ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        raise VinetrainError(f"{path}: not a text file, so not a config") from exc
    if path.suffix.lower() == ".csv":
        first = text.partition("\n")[0]
        if not first.startswith(RECORD_PREFIX):
            raise VinetrainError(f"{path}: a CSV file is a config only when its first line records settings "
                                 f"({RECORD_PREFIX.strip()} {{...}}, as `vinetrain control` writes)")
        text = first[len(RECORD_PREFIX):]
    try:
        loaded = load_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise VinetrainError(f"{path}: not valid YAML ({where}{problem})") from exc
    if loaded is None:
        loaded = {}
    if not isinstance(loaded, dict):
        raise VinetrainError(f"{path}: a config file must be a mapping of keys to values")
    if path.suffix.lower() == ".json" and isinstance(loaded.get("settings"), dict):
        loaded = loaded["settings"]
    return loaded, str(path)


def parse_assignments(assignments: Sequence[str]) -> dict[str, Any]:
    """`KEY=VALUE` strings -> a dict, each VALUE read as a YAML scalar or list (`epochs=5`, `sites=[a, b]`), so
    that it meets the same type checks as a config file's values."""
    values: dict[str, Any] = {}
    for text in assignments:
        key, sep, raw = text.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key:
            raise VinetrainError(f"--set {text!r}: expected KEY=VALUE, a setting's name and its value")
        try:
            values[key] = load_yaml(raw) if raw.strip() else ""
        except yaml.YAMLError as exc:
            raise VinetrainError(f"--set {text!r}: the value is not valid YAML") from exc
    return values


def load_config(cls: type[C], path: str | Path | None = None, overrides: Mapping[str, Any] | None = None,
                base: C | None = None) -> C:
    """`base` (default: the defaults of `cls`), updated by the YAML file at `path`, updated by `overrides`
    (None values ignored). Every value, from the file or the command line, goes through the same type checks."""
    values: dict[str, Any] = to_dict(base) if base is not None else {}
    source = "config"
    if path is not None:
        loaded, source = read_config_file(path)
        if Path(source).suffix.lower() == ".csv":  # an output's record (read_config_file)
            loaded = _own_settings(cls, loaded, source)
        values.update(loaded)
    try:
        config = from_mapping(cls, values, source)
    except VinetrainError as exc:  # a range check names its settings, not the file they came from
        if path is None or str(exc).startswith(source):
            raise
        raise VinetrainError(f"{source}: {exc}") from exc
    if overrides:
        given = {k: v for k, v in overrides.items() if v is not None}
        checked = from_mapping(cls, given, "command line")
        # C is always a settings dataclass (dataclasses.fields in from_mapping raises for others); an unbound
        # TypeVar cannot say so.
        config = dataclasses.replace(config, **{k: getattr(checked, k) for k in given})  # type: ignore[type-var]
    return config


def _own_settings(cls: type, recorded: Mapping[str, Any], source: str) -> dict[str, Any]:
    """The settings of `cls` among those a CSV output recorded: another command's (control's CSV given to
    control-eval) holds some that this command has not, left out with a word, not refused as a typo would be."""
    fields = {f.name for f in dataclasses.fields(cls)}
    other = sorted(set(recorded) - fields)
    if other:
        warnings.warn(f"{source}: recorded setting(s) {', '.join(other)} are not settings of this command; left out",
                      VinetrainWarning, stacklevel=4)
    return {key: value for key, value in recorded.items() if key in fields}


@dataclass(frozen=True)
class SettingsInput:
    """What a command was given for its settings object: a config file and the command line's values. `build()`
    makes the one validated object of `cls` from them; a command that resumes a job builds it on the job's own."""

    cls: type
    path: str | None = None
    overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def build(self, base: Any = None) -> Any:
        return load_config(self.cls, self.path, self.overrides, base)

    def with_overrides(self, **values: Any) -> SettingsInput:
        return dataclasses.replace(self, overrides={**self.overrides, **values})


def to_dict(config: object) -> dict[str, Any]:
    return dataclasses.asdict(config)  # type: ignore[call-overload]  # any settings dataclass


def dump_yaml(config: object) -> str:
    return yaml.safe_dump(to_dict(config), sort_keys=False)
