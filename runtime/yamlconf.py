"""Validated YAML loading shared by plant descriptions and deploy files.

Every user-facing configuration error names the file, the key (as a dotted path), the offending
value and what was expected, so an engineer can fix the file without reading our code.  The CLI
prints ``ConfigError`` as one line and exits 2; no traceback is shown for a user's mistake.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import yaml

_MISSING = object()


class UserError(Exception):
    """A mistake of the user's (bad argument, bad file): the CLI prints it as one line, no traceback."""


class ConfigError(UserError, ValueError):
    """A configuration file holds a value we cannot use."""

    def __init__(self, file: str | Path, key: str, value: Any, expected: str) -> None:
        self.file, self.key, self.value, self.expected = str(file), key, value, expected
        shown = "<missing>" if value is _MISSING else repr(value)
        if len(shown) > 120:
            shown = shown[:117] + "..."
        super().__init__(f"{self.file}: key '{key}': got {shown}, expected {expected}")


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping, turning I/O and syntax problems into ``ConfigError``."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(path, "<file>", str(path), f"a readable file ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else "somewhere"
        raise ConfigError(path, "<file>", where, f"valid YAML ({exc.__class__.__name__})") from None
    if not isinstance(data, dict):
        raise ConfigError(path, "<top level>", data, "a mapping of keys to values")
    return data


def load_json(path: str | Path, what: str = "JSON file") -> dict[str, Any]:
    """Read a JSON object, turning I/O and syntax problems and duplicate keys into ``ConfigError``."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, "<file>", str(path), f"a readable {what} ({getattr(exc, 'strerror', exc)})") from None

    def no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in pairs:
            if k in out:
                raise ConfigError(path, k, v, "each key once (this key appears twice in one object)")
            out[k] = v
        return out

    try:
        data = json.loads(text, object_pairs_hook=no_duplicates)
    except json.JSONDecodeError as exc:
        raise ConfigError(path, "<file>", f"line {exc.lineno}", f"valid JSON ({exc.msg})") from None
    except (RecursionError, ValueError) as exc:
        raise ConfigError(path, "<file>", str(path), f"valid JSON ({type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise ConfigError(path, "<top level>", data, f"a JSON object ({what})")
    return data


class Section:
    """A view of one mapping inside a YAML file that knows its file and dotted key path.

    ``get_*`` methods read and check one key; ``unknown_keys`` rejects typos, which would
    otherwise be silently ignored and leave a default in force that the user thinks they changed.
    """

    def __init__(self, data: dict[str, Any], file: str | Path, prefix: str = "") -> None:
        self.data, self.file, self.prefix = data, str(file), prefix

    def key(self, name: str) -> str:
        return f"{self.prefix}{name}"

    def error(self, name: str, value: Any, expected: str) -> ConfigError:
        return ConfigError(self.file, self.key(name), value, expected)

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise self.error(name, _MISSING, "this key to be present")
        return default

    def section(self, name: str, default: Any = _MISSING) -> Section:
        value = self.raw(name, {} if default is _MISSING else default)
        if value is None:
            value = {}
        if not isinstance(value, dict):
            raise self.error(name, value, "a mapping")
        return Section(value, self.file, f"{self.key(name)}.")

    def get_str(self, name: str, default: Any = _MISSING, choices: tuple[str, ...] | None = None) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, value, "a string")
        if choices is not None and value not in choices:
            raise self.error(name, value, "one of " + ", ".join(choices))
        return value

    def get_float(
        self, name: str, default: Any = _MISSING, *, min: float | None = None,
        max: float | None = None, positive: bool = False,
    ) -> float:
        value = self.raw(name, default)
        return check_float(self, name, value, min=min, max=max, positive=positive)

    def get_int(self, name: str, default: Any = _MISSING, *, min: int | None = None) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, value, "an integer")
        if min is not None and value < min:
            raise self.error(name, value, f"an integer >= {min}")
        return value

    def get_bool(self, name: str, default: Any = _MISSING) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, value, "true or false")
        return value

    def get_vector(self, name: str, length: int, default: Any = _MISSING) -> list[float]:
        """A list of ``length`` finite numbers; a bare number is broadcast for convenience."""
        value = self.raw(name, default)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value] * length
        if not isinstance(value, list) or len(value) != length:
            raise self.error(name, value, f"a list of {length} numbers")
        return [check_float(self, name, v) for v in value]

    def unknown_keys(self, allowed: tuple[str, ...]) -> None:
        for name in self.data:
            if name not in allowed:
                raise self.error(name, self.data[name], "no such key here; known keys: " + ", ".join(allowed))


def check_float(
    section: Section, name: str, value: Any, *, min: float | None = None,
    max: float | None = None, positive: bool = False,
) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise section.error(name, value, "a finite number")
    value = float(value)
    if positive and value <= 0:
        raise section.error(name, value, "a number > 0")
    if min is not None and value < min:
        raise section.error(name, value, f"a number >= {min}")
    if max is not None and value > max:
        raise section.error(name, value, f"a number <= {max}")
    return value
