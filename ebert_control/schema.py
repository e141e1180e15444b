"""A small declarative schema for the YAML files in config/.

Every file is checked in full before anything uses it: an unknown key, a missing key, a
wrong type or an out-of-range value raises ConfigError naming the file, the dotted key
and the reason. No ROS here: nodes, the simulator and the analysis share it.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


class ConfigError(ValueError):
    """A configuration file (or parameter value) that cannot be used."""

    def __init__(self, source: str, key: str, reason: str):
        self.source, self.key, self.reason = source, key, reason
        where = f"key '{key}'" if key else "top level"
        super().__init__(f"{source}: {where}: {reason}")

    def __reduce__(self) -> tuple[Any, ...]:
        # re-created from its three fields, so that one raised in a worker process reaches the
        # parent as itself (default pickling passes only the message, which __init__ cannot take)
        return (type(self), (self.source, self.key, self.reason))


class Spec:
    """Base of all specs: check(value, key, source) returns the normalised value."""

    def check(self, value: Any, key: str, source: str) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError


def _type_name(value: Any) -> str:
    return type(value).__name__ if value is not None else "null"


@dataclass(frozen=True)
class Num(Spec):
    """A finite number in [lo, hi] ((lo, hi] with lo_open); integer=True demands an int."""

    lo: float | None = None
    hi: float | None = None
    integer: bool = False
    unit: str = ""
    lo_open: bool = False

    def check(self, value: Any, key: str, source: str) -> Any:
        # bool is an int subclass in Python; a YAML true is never a number here.
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, key, f"expected a number, got {_type_name(value)} {value!r}")
        if self.integer and not isinstance(value, int):
            raise ConfigError(source, key, f"expected an integer, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(source, key, f"expected a finite number, got {value!r}")
        unit = f" {self.unit}" if self.unit else ""
        if self.lo is not None and self.lo_open and value <= self.lo:
            raise ConfigError(source, key, f"value {value!r} is not above the minimum {self.lo}{unit} (excluded)")
        if self.lo is not None and value < self.lo:
            raise ConfigError(source, key, f"value {value!r} is below the minimum {self.lo}{unit}")
        if self.hi is not None and value > self.hi:
            raise ConfigError(source, key, f"value {value!r} is above the maximum {self.hi}{unit}")
        return int(value) if self.integer else float(value)


@dataclass(frozen=True)
class Str(Spec):
    choices: tuple[str, ...] | None = None

    def check(self, value: Any, key: str, source: str) -> Any:
        if not isinstance(value, str):
            raise ConfigError(source, key, f"expected a string, got {_type_name(value)} {value!r}")
        if self.choices is not None and value not in self.choices:
            raise ConfigError(source, key, f"value {value!r} is not one of {list(self.choices)}")
        return value


@dataclass(frozen=True)
class Bool(Spec):
    def check(self, value: Any, key: str, source: str) -> Any:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected true or false, got {_type_name(value)} {value!r}")
        return value


@dataclass(frozen=True)
class List(Spec):
    """A list of items; length None means any length (min_len applies)."""

    item: Spec
    length: int | None = None
    min_len: int = 0

    def check(self, value: Any, key: str, source: str) -> Any:
        if not isinstance(value, list):
            raise ConfigError(source, key, f"expected a list, got {_type_name(value)} {value!r}")
        if self.length is not None and len(value) != self.length:
            raise ConfigError(source, key, f"expected {self.length} entries, got {len(value)}")
        if len(value) < self.min_len:
            raise ConfigError(source, key, f"expected at least {self.min_len} entries, got {len(value)}")
        return [self.item.check(v, f"{key}[{i}]", source) for i, v in enumerate(value)]


def Vec(n: int, lo: float | None = None, hi: float | None = None, unit: str = "") -> List:
    """A fixed-length vector of numbers."""
    return List(Num(lo, hi, unit=unit), length=n)


@dataclass(frozen=True)
class Interval(Spec):
    """A [lower, upper] pair of numbers in [lo, hi] with lower strictly below upper: equal or
    inverted limits are refused (a range of no width admits nothing)."""

    lo: float | None = None
    hi: float | None = None
    unit: str = ""

    def check(self, value: Any, key: str, source: str) -> Any:
        lower, upper = Vec(2, self.lo, self.hi, self.unit).check(value, key, source)
        if not lower < upper:
            unit = f" {self.unit}" if self.unit else ""
            raise ConfigError(source, key, f"value {value!r}: the lower limit [0] {lower!r}{unit} is not below "
                                           f"the upper limit [1] {upper!r}{unit}")
        return [lower, upper]


@dataclass(frozen=True)
class Map(Spec):
    """A mapping with fixed keys; keys in `optional` may be absent (default from `defaults`).
    Each pair (a, b) of `above` demands the value of field b strictly above that of field a
    (checked once both are; the refusal names b)."""

    fields: Mapping[str, Spec]
    optional: frozenset[str] = field(default_factory=frozenset)
    defaults: Mapping[str, Any] = field(default_factory=dict)
    above: tuple[tuple[str, str], ...] = ()

    def check(self, value: Any, key: str, source: str) -> Any:
        if not isinstance(value, dict):
            raise ConfigError(source, key, f"expected a mapping, got {_type_name(value)} {value!r}")
        prefix = f"{key}." if key else ""
        unknown = [k for k in value if k not in self.fields]
        if unknown:
            raise ConfigError(source, prefix + str(unknown[0]),
                              f"unknown key (allowed: {', '.join(self.fields)})")
        out: dict[str, Any] = {}
        for name, spec in self.fields.items():
            if name not in value:
                if name in self.optional:
                    if name in self.defaults:
                        out[name] = self.defaults[name]
                    continue
                raise ConfigError(source, prefix + name, "missing required key")
            out[name] = spec.check(value[name], prefix + name, source)
        for low, high in self.above:
            if low in out and high in out and not out[high] > out[low]:
                spec = self.fields[high]
                unit = f" {spec.unit}" if isinstance(spec, Num) and spec.unit else ""
                raise ConfigError(source, prefix + high, f"value {value[high]!r}{unit} is not above "
                                                         f"{prefix}{low} ({value[low]!r}{unit})")
        return out


@dataclass(frozen=True)
class Table(Spec):
    """A mapping whose keys are drawn from `keys` (all required unless partial)."""

    keys: tuple[Any, ...]
    value: Spec
    partial: bool = False

    def check(self, value: Any, key: str, source: str) -> Any:
        if not isinstance(value, dict):
            raise ConfigError(source, key, f"expected a mapping, got {_type_name(value)} {value!r}")
        prefix = f"{key}." if key else ""
        for k in value:
            if k not in self.keys:
                raise ConfigError(source, f"{prefix}{k}", f"unknown key (allowed: {list(self.keys)})")
        if not self.partial:
            for k in self.keys:
                if k not in value:
                    raise ConfigError(source, f"{prefix}{k}", "missing required key")
        return {k: self.value.check(value[k], f"{prefix}{k}", source) for k in self.keys if k in value}
