"""Validated YAML and JSON loading: every configuration file the project reads comes through here.

Every user-facing configuration error names the file, the key (as a dotted path), the offending
value and what was expected, so an engineer can fix the file without reading our code.  The CLI
prints ``ConfigError`` as one line and exits 2; no traceback is shown for a user's mistake.

The files are untrusted, so loading is bounded before any value is looked at:

- size: at most ``MAX_FILE_BYTES``;
- nesting: at most ``MAX_DEPTH`` levels of lists and mappings (a deep file would otherwise end
  in a ``RecursionError`` inside the parser);
- YAML aliases: the document expanded (every alias counted as the nodes it stands for) has at
  most ``MAX_NODES`` nodes, checked on the composed graph before anything is constructed, so an
  alias bomb ("billion laughs") fails at once instead of filling memory;
- duplicate keys in one mapping are refused (YAML and JSON parsers keep the last one silently,
  which would leave the engineer's first value ignored);
- integers that do not fit a double are refused (a 400-digit ``initial_u`` would otherwise
  overflow later, far from the file).
"""

from __future__ import annotations

import itertools
import json
import math
import re
from pathlib import Path
from typing import Any

import yaml

_MISSING = object()
MAX_FILE_BYTES = 1 << 20      # 1 MiB: our largest file (a manifest) is a few kB
MAX_DEPTH = 32
MAX_NODES = 100_000
_FLOAT_MAX = 1.7976931348623157e308


class UserError(Exception):
    """A mistake of the user's (bad argument, bad file): the CLI prints it as one line, no traceback.

    ``exit_code`` is the CLI's exit status for it (runtime/exit_codes.py): 2, a configuration
    error, unless a subclass says otherwise.
    """

    exit_code = 2


class ConfigError(UserError, ValueError):
    """A configuration file holds a value we cannot use."""

    def __init__(self, file: str | Path, key: str, value: Any, expected: str) -> None:
        self.file, self.key, self.value, self.expected = str(file), key, value, expected
        shown = "<missing>" if value is _MISSING else _short_repr(value)
        # One line whatever the file held: a value may carry newlines into a path or a key name.
        message = f"{self.file}: key '{key}': got {shown}, expected {expected}"
        super().__init__(message.replace("\r", "\\r").replace("\n", "\\n"))


def _short_repr(value: Any) -> str:
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**30:
        return f"an integer of {len(str(abs(value)))} digits"
    try:
        shown = repr(value)
    except (ValueError, RecursionError):  # e.g. int too large to print
        shown = f"<{type(value).__name__}>"
    shown = shown.replace("\n", " ")
    return shown if len(shown) <= 120 else shown[:117] + "..."


class _HugeInt:
    """An integer literal too long to be worth converting; reported with its key by ``_check_tree``."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return f"an integer of {len(self.text.lstrip('+-'))} digits"


def _read_text(path: Path, what: str) -> str:
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(path, "<file>", str(path), f"a readable {what} ({exc.strerror})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(path, "<file>", f"more than {MAX_FILE_BYTES} bytes",
                          f"a {what} of at most {MAX_FILE_BYTES} bytes")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(path, "<file>", f"byte {exc.start}", f"a UTF-8 text {what}") from None


def _check_tree(data: Any, path: Path) -> None:
    """Depth and numbers of a loaded document, walked once without recursion."""
    stack: list[tuple[Any, str, int]] = [(data, "", 0)]
    while stack:
        value, key, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ConfigError(path, key or "<top level>", "deeper nesting", f"lists and mappings nested at most "
                                                                         f"{MAX_DEPTH} deep")
        if isinstance(value, dict):
            stack.extend((v, f"{key}.{k}" if key else str(k), depth + 1) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, f"{key}[{i}]", depth + 1) for i, v in enumerate(value))
        elif isinstance(value, _HugeInt) or (
                isinstance(value, int) and not isinstance(value, bool) and abs(value) > _FLOAT_MAX):
            raise ConfigError(path, key or "<top level>", value,
                              f"a number that fits a double (|x| <= {_FLOAT_MAX:.4g})")


# --- YAML --------------------------------------------------------------------------------------


class _Refused(Exception):
    """Raised inside the loader; turned into ConfigError with the file name by ``load_yaml``."""

    def __init__(self, key: str, value: Any, expected: str) -> None:
        super().__init__(expected)
        self.key, self.value, self.expected = key, value, expected


def _line(node: yaml.Node) -> str:
    return f"line {node.start_mark.line + 1}" if node.start_mark else "somewhere"


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with a nesting cap, an expansion cap, no duplicate keys, bounded ints."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise _Refused("<file>", f"line {mark.line + 1}", f"lists and mappings nested at most {MAX_DEPTH} deep")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def get_single_node(self):
        node = super().get_single_node()
        if node is not None:
            _check_expansion(node)
        return node

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: set = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    duplicate = key in seen
                except TypeError:
                    raise _Refused("<file>", _line(key_node), "mapping keys that are plain values") from None
                if duplicate:
                    raise _Refused(str(key), _line(key_node), "each key once in a mapping (this one is repeated)")
                seen.add(key)
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node):
        digits = self.construct_scalar(node).replace("_", "")
        if len(digits.lstrip("+-")) > 400:
            return _HugeInt(digits)
        return super().construct_yaml_int(node)


_BoundedLoader.add_constructor("tag:yaml.org,2002:int", _BoundedLoader.construct_yaml_int)


def _check_expansion(root: yaml.Node) -> None:
    """Refuse a document whose aliases expand to more than MAX_NODES nodes (memoised, no recursion)."""
    sizes: dict[int, int] = {}
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        if id(node) in sizes:
            continue
        if isinstance(node, yaml.ScalarNode):
            sizes[id(node)] = 1
            continue
        kids = ([n for pair in node.value for n in pair] if isinstance(node, yaml.MappingNode) else list(node.value))
        if children_done:
            total = 1 + sum(sizes.get(id(k), 0) for k in kids)
            if total > MAX_NODES:
                raise _Refused("<file>", f"{_line(node)} (aliases expand to more than {MAX_NODES} nodes)",
                               f"a document of at most {MAX_NODES} values once its aliases are expanded")
            sizes[id(node)] = total
        else:
            stack.append((node, True))
            stack.extend((k, False) for k in kids if id(k) not in sizes)


def load_yaml(path: str | Path, what: str = "YAML file") -> dict[str, Any]:
    """Read a YAML mapping (bounded as the module docstring says); every problem is a ``ConfigError``."""
    path = Path(path)
    text = _read_text(path, what)
    loader = None
    try:
        loader = _BoundedLoader(text)  # its reader already refuses control characters
        data = loader.get_single_data()
    except _Refused as exc:
        raise ConfigError(path, exc.key, exc.value, exc.expected) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else "somewhere"
        raise ConfigError(path, "<file>", where, f"valid YAML ({exc.__class__.__name__})") from None
    except (RecursionError, ValueError, OverflowError, MemoryError) as exc:
        raise ConfigError(path, "<file>", str(path), f"valid YAML ({type(exc).__name__})") from None
    finally:
        if loader is not None:
            loader.dispose()
    if not isinstance(data, dict):
        raise ConfigError(path, "<top level>", data, "a mapping of keys to values")
    _check_tree(data, path)
    return data


# --- JSON --------------------------------------------------------------------------------------

_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.S)


def _json_depth(text: str) -> int:
    brackets = re.findall(r"[\[\]{}]", _JSON_STRING.sub("", text))
    steps = (1 if b in "[{" else -1 for b in brackets)
    return max(itertools.accumulate(steps), default=0)


def load_json(path: str | Path, what: str = "JSON file") -> dict[str, Any]:
    """Read a JSON object (bounded like ``load_yaml``); every problem is a ``ConfigError``."""
    path = Path(path)
    text = _read_text(path, what)
    if _json_depth(text) > MAX_DEPTH:
        raise ConfigError(path, "<file>", "deeper nesting", f"arrays and objects nested at most {MAX_DEPTH} deep")

    def no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in pairs:
            if k in out:
                raise ConfigError(path, k, v, "each key once in an object (this one is repeated)")
            out[k] = v
        return out

    def bounded_int(digits: str) -> int | _HugeInt:
        return _HugeInt(digits) if len(digits.lstrip("-")) > 400 else int(digits)

    try:
        data = json.loads(text, object_pairs_hook=no_duplicates, parse_int=bounded_int)
    except json.JSONDecodeError as exc:
        raise ConfigError(path, "<file>", f"line {exc.lineno}", f"valid JSON ({exc.msg})") from None
    except (RecursionError, ValueError, OverflowError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(path, "<file>", str(path), f"valid JSON ({type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise ConfigError(path, "<top level>", data, f"a JSON object ({what})")
    _check_tree(data, path)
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
