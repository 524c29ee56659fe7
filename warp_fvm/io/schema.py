"""Typed, key-tracking access to a parsed TOML table, and ``--set`` overrides.

Every read records its key; ``Table.finish()`` rejects keys nobody read, with a "did you mean"
hint. Every error is a one-line ``SceneError`` naming the file, the dotted key and the value.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib

from ..errors import SceneError

REQUIRED = object()


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class Table:
    """A TOML table at dotted path ``path`` of file ``source``."""

    def __init__(self, data, path: str, source: str):
        self.path, self.source = path, source
        if not isinstance(data, dict):
            raise SceneError("must be a table", source, path or "<root>", data)
        for k in data:
            if not isinstance(k, str):
                raise SceneError("table keys must be strings", source, path or "<root>", k)
        self.data = data
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, message: str, value) -> SceneError:
        return SceneError(message, self.source, self.key(name), value)

    def raw(self, name: str, default=REQUIRED):
        self.used.add(name)
        if name in self.data:
            return self.data[name]
        if default is REQUIRED:
            typo = difflib.get_close_matches(name, [k for k in self.data if k not in self.used], 1)
            if typo:
                raise SceneError(f"unknown key (did you mean '{name}'?)", self.source,
                                 self.key(typo[0]))
            raise SceneError("required key is missing", self.source, self.key(name))
        return default

    def number(self, name: str, default=REQUIRED, *, gt=None, ge=None, lt=None, le=None) -> float:
        v = self.raw(name, default)
        if not _is_number(v) or not math.isfinite(v):
            raise self.error(name, "must be a finite number", v)
        for bound, ok, word in ((gt, lambda b: v > b, ">"), (ge, lambda b: v >= b, ">="),
                                (lt, lambda b: v < b, "<"), (le, lambda b: v <= b, "<=")):
            if bound is not None and not ok(bound):
                raise self.error(name, f"must be {word} {bound}", v)
        return float(v)

    def integer(self, name: str, default=REQUIRED, *, ge=None) -> int:
        v = self.raw(name, default)
        if not isinstance(v, int) or isinstance(v, bool):
            raise self.error(name, "must be an integer", v)
        if ge is not None and v < ge:
            raise self.error(name, f"must be >= {ge}", v)
        return v

    def choice(self, name: str, choices, default=REQUIRED) -> str:
        v = self.raw(name, default)
        if not isinstance(v, str) or v not in choices:
            raise self.error(name, f"must be one of {', '.join(map(repr, choices))}", v)
        return v

    def boolean(self, name: str, default=REQUIRED) -> bool:
        v = self.raw(name, default)
        if not isinstance(v, bool):
            raise self.error(name, "must be true or false", v)
        return v

    def string(self, name: str, default=REQUIRED) -> str:
        v = self.raw(name, default)
        if not isinstance(v, str) or not v:
            raise self.error(name, "must be a non-empty string", v)
        return v

    def numbers(self, name: str, count: int, default=REQUIRED, *, integer=False, gt=None,
                ge=None) -> tuple:
        v = self.raw(name, default)
        kind = "integers" if integer else "finite numbers"
        ok = isinstance(v, (list, tuple)) and len(v) == count and all(
            (isinstance(x, int) and not isinstance(x, bool)) if integer
            else (_is_number(x) and math.isfinite(x)) for x in v)
        if not ok:
            raise self.error(name, f"must be a list of {count} {kind}", v)
        if gt is not None and min(v) <= gt:
            raise self.error(name, f"each entry must be > {gt}", v)
        if ge is not None and min(v) < ge:
            raise self.error(name, f"each entry must be >= {ge}", v)
        return tuple(int(x) if integer else float(x) for x in v)

    def table(self, name: str, required: bool = False) -> Table | None:
        v = self.raw(name, REQUIRED if required else None)
        if v is None and required:  # only from Python dicts: TOML has no null
            raise SceneError("required key is missing", self.source, self.key(name))
        return None if v is None else Table(v, self.key(name), self.source)

    def tables(self, name: str) -> list[Table]:
        """An array of tables (``[[name]]``); absent means empty."""
        v = self.raw(name, [])
        if isinstance(v, dict):
            v = [v]
        if not isinstance(v, list):
            raise self.error(name, "must be an array of tables ([[...]])", v)
        return [Table(item, f"{self.key(name)}.{i}", self.source) for i, item in enumerate(v)]

    def finish(self) -> None:
        """Reject keys that were never read."""
        for name in self.data:
            if name not in self.used:
                hint = difflib.get_close_matches(name, sorted(self.used), n=1)
                tip = f" (did you mean '{hint[0]}'?)" if hint else (
                    f" (allowed: {', '.join(sorted(self.used))})" if self.used else "")
                raise SceneError(f"unknown key{tip}", self.source, self.key(name))


def parse_toml_value(text: str):
    """A ``--set`` value as TOML (``1e5``, ``[28, 8]``, ``"x"``); a bare word is a string."""
    try:
        parsed = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise SceneError("nests arrays or tables too deeply", "--set", None, text) from None
    return parsed["v"] if set(parsed) == {"v"} else text


_CONTROL = re.compile(r"[\x00-\x08\x0a-\x1f\x7f]")  # all but the tab


def apply_override(data: dict, assignment: str) -> None:
    """Apply ``KEY=VALUE`` (dotted key; integers index arrays of tables) to ``data`` in place."""
    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise SceneError("expected KEY=VALUE with a dotted KEY, e.g. material.young=1.5e5",
                         "--set", None, assignment)
    if _CONTROL.search(assignment):
        raise SceneError("may not contain a line break or another control character (one "
                         "--set per key)", "--set", None, assignment)
    parts = key.split(".")
    node, created = data, False

    def no_array(depth: int) -> SceneError:
        parent = ".".join(parts[:depth])
        return SceneError(f"the scene has no [[{parent}]] to take entry {parts[depth]} of (an "
                          f"array of tables must be in the scene file before --set can change "
                          f"one of its entries)", "--set", ".".join(parts[: depth + 1]))

    for depth, part in enumerate(parts[:-1]):
        here = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise SceneError(f"no entry {part} (there are {len(node)})", "--set", here)
            node, created = node[int(part)], False
        else:
            if created and part.isdigit():
                raise no_array(depth)
            created = part not in node
            node = node.setdefault(part, {})
        if not isinstance(node, (dict, list)):
            raise SceneError("is not a table", "--set", here, node)
    last = parts[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise SceneError(f"no entry {last} (there are {len(node)})", "--set", key)
        node[int(last)] = parse_toml_value(text.strip())
    else:
        if created and last.isdigit():
            raise no_array(len(parts) - 1)
        node[last] = parse_toml_value(text.strip())
