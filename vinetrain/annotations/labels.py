"""Which regions of a VIA file are canopy: `--label KEY=VALUE` filters on the regions' attributes."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from vinetrain.annotations.via import Region
from vinetrain.core.errors import VinetrainError


def parse_label_filter(specs: Iterable[str]) -> dict[str, frozenset[str]]:
    """["type=vine", "type=canopy", "q=good"] -> {"type": {"vine", "canopy"}, "q": {"good"}}.

    A region passes when, for every key, its value is one of that key's values (OR within a key, AND across).
    """
    wanted: dict[str, set[str]] = {}
    for spec in specs:
        key, sep, value = spec.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise VinetrainError(f"--label {spec!r}: expected KEY=VALUE, e.g. type=vine")
        wanted.setdefault(key.strip(), set()).add(value.strip())
    return {key: frozenset(values) for key, values in wanted.items()}


def region_matches(region: Region, wanted: Mapping[str, frozenset[str]]) -> bool:
    return all(_value_matches(region.attributes.get(key), values) for key, values in wanted.items())


def _value_matches(value: object, wanted: frozenset[str]) -> bool:
    if isinstance(value, dict):  # checkbox: {"vine": true, "grass": false}
        return any(bool(checked) and str(option).strip() in wanted for option, checked in value.items())
    if isinstance(value, list):
        return any(str(item).strip() in wanted for item in value)
    return value is not None and str(value).strip() in wanted
