"""TOML tables with typed, path-aware accessors; reading and overriding TOML files.

The one reader of problem, controller and parameter files.  Every error is a
:class:`~gaitopt.core.errors.SpecError` naming the key and what was expected.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, Iterable, Mapping

import contextlib
import contextvars

from gaitopt.core.errors import SpecError

#: Whether values past the resource limits are accepted (``--allow-large``).
ALLOW_LARGE = contextvars.ContextVar("gaitopt_allow_large", default=False)


@contextlib.contextmanager
def allowing_large(allow: bool = True):
    """Accept values past the resource limits (memory, run time) inside the block."""
    token = ALLOW_LARGE.set(allow)
    try:
        yield
    finally:
        ALLOW_LARGE.reset(token)


def check_large(value: float, key: str, *, above: float | None = None,
                below: float | None = None) -> None:
    """SpecError when ``value`` is past a resource limit, unless large values are allowed."""
    if ALLOW_LARGE.get():
        return
    if above is not None and value > above:
        raise SpecError(f"{value!r} is above the resource limit {above:g} (memory and run "
                        "time grow with it); pass --allow-large to run it anyway", key=key)
    if below is not None and value < below:
        raise SpecError(f"{value!r} is below the resource limit {below:g} (memory and run "
                        "time grow as it shrinks); pass --allow-large to run it anyway", key=key)


class Table:
    """A TOML table with typed, path-aware accessors that raise :class:`SpecError`."""

    def __init__(self, data: Mapping[str, Any], path: str, allowed: Iterable[str]):
        if not isinstance(data, Mapping):
            raise SpecError("expected a table", key=path)
        self.data, self.path = data, path
        allowed = set(allowed)
        for k in data:
            if k not in allowed:
                raise SpecError(f"unknown key; expected one of {', '.join(sorted(allowed))}",
                                key=self.key(k))

    def key(self, k: str) -> str:
        """The full name of key ``k`` of this table, as an error names it."""
        return f"{self.path}.{k}" if self.path else k

    def has(self, k: str) -> bool:
        return k in self.data

    def number(self, k: str, default: float | None = None, *, required: bool = False,
               positive: bool = False, minimum: float | None = None,
               maximum: float | None = None, large_above: float | None = None,
               large_below: float | None = None) -> float | None:
        if k not in self.data:
            if required:
                raise SpecError("missing; expected a number", key=self.key(k))
            return default
        v = self.data[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SpecError(f"expected a number, got {type(v).__name__} {v!r}", key=self.key(k))
        v = float(v)
        if not math.isfinite(v):
            raise SpecError(f"{v} is not finite", key=self.key(k))
        if positive and not v > 0:
            raise SpecError(f"{v} is not allowed; must be > 0", key=self.key(k))
        if minimum is not None and v < minimum:
            raise SpecError(f"{v} is not allowed; must be >= {minimum}", key=self.key(k))
        if maximum is not None and v > maximum:
            raise SpecError(f"{v} is not allowed; must be <= {maximum}", key=self.key(k))
        check_large(v, self.key(k), above=large_above, below=large_below)
        return v

    def integer(self, k: str, default: int, *, minimum: int = 0, maximum: int | None = None,
                large_above: int | None = None) -> int:
        if k not in self.data:
            return default
        v = self.data[k]
        if isinstance(v, bool) or not isinstance(v, int):
            raise SpecError(f"expected a whole number, got {v!r}", key=self.key(k))
        if v < minimum:
            raise SpecError(f"{v} is not allowed; must be >= {minimum}", key=self.key(k))
        if maximum is not None and v > maximum:
            raise SpecError(f"{v} is not allowed; must be <= {maximum}", key=self.key(k))
        check_large(v, self.key(k), above=large_above)
        return v

    def string(self, k: str, default: str | None = None, *, choices: Iterable[str] | None = None,
               required: bool = False) -> str | None:
        if k not in self.data:
            if required:
                raise SpecError("missing; expected a string", key=self.key(k))
            return default
        v = self.data[k]
        if not isinstance(v, str):
            raise SpecError(f"expected a string, got {type(v).__name__} {v!r}", key=self.key(k))
        if choices is not None and v not in choices:
            raise SpecError(f"unknown value '{v}'; expected one of {', '.join(choices)}",
                            key=self.key(k))
        return v

    def boolean(self, k: str, default: bool) -> bool:
        if k not in self.data:
            return default
        v = self.data[k]
        if not isinstance(v, bool):
            raise SpecError(f"expected true or false, got {v!r}", key=self.key(k))
        return v

    def vector(self, k: str, n: int, default: Iterable[float] | None = None) -> tuple[float, ...]:
        if k not in self.data:
            if default is None:
                raise SpecError(f"missing; expected a list of {n} numbers", key=self.key(k))
            return tuple(float(v) for v in default)
        v = self.data[k]
        if not isinstance(v, list) or len(v) != n:
            raise SpecError(f"expected a list of {n} numbers", key=self.key(k))
        out = []
        for i, e in enumerate(v):
            if isinstance(e, bool) or not isinstance(e, (int, float)) or not math.isfinite(e):
                raise SpecError(f"element {i}: expected a finite number, got {e!r}",
                                key=self.key(k))
            out.append(float(e))
        return tuple(out)

    def numbers(self, k: str, default: Iterable[float], *, minimum: float | None = None,
                positive: bool = False, longest: int = 100) -> tuple[float, ...]:
        """A non-empty list of finite numbers (at most ``longest``), each checked like
        :meth:`number`."""
        if k not in self.data:
            return tuple(float(v) for v in default)
        v = self.data[k]
        if not isinstance(v, list) or not 1 <= len(v) <= longest:
            raise SpecError(f"expected a list of 1 to {longest} numbers, got {v!r}",
                            key=self.key(k))
        item = Table({str(i): e for i, e in enumerate(v)}, self.key(k), map(str, range(len(v))))
        return tuple(item.number(str(i), positive=positive, minimum=minimum)
                     for i in range(len(v)))

    def sub(self, k: str, allowed: Iterable[str]) -> "Table":
        return Table(self.data.get(k, {}), self.key(k), allowed)


def apply_overrides(data: dict, overrides: Iterable[str], source: str) -> dict:
    """Apply ``section.key=value`` overrides (value in TOML syntax) to a raw table."""
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for item in overrides:
        if "=" not in item:
            raise SpecError(f"--set expects section.key=value, got {item!r}", source=source)
        key, value = item.split("=", 1)
        key = key.strip()
        if not key or any(not p.strip() for p in key.split(".")):
            raise SpecError(f"--set {item!r}: the key {key!r} has an empty part; expected "
                            "section.key=value (e.g. nlp.intervals=30)", source=source)
        try:
            parsed = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            parsed = value.strip()          # a bare word: treat as a string
        parts = key.split(".")
        node = data
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise SpecError(f"--set {key}: '{p}' is not a table", source=source, key=key)
        node[parts[-1]] = parsed
    return data


def override_for(key: str | None, overrides: Iterable[str]) -> str | None:
    """The ``--set`` item that set ``key`` (or a table above or below it), if any."""
    if not key:
        return None
    for item in overrides:
        k = item.split("=", 1)[0].strip()
        if key == k or key.startswith((k + ".", k + "[")) or k.startswith(key + "."):
            return item
    return None


@contextlib.contextmanager
def blame_overrides(overrides: Iterable[str], source: str):
    """A SpecError raised inside about a key that an override set names the override (and
    the file it applied to), not the file alone: the file may be fine."""
    overrides = list(overrides)
    try:
        yield
    except SpecError as exc:
        item = override_for(exc.key, overrides)
        if item is None:
            raise
        raise SpecError(exc.detail, source=f"--set {item} (on {source})", key=exc.key) from None


def read_toml(path: str | Path, what: str = "file") -> dict:
    """A TOML file as a dict; SpecError naming the file if it is missing or not TOML."""
    path = Path(path)
    if not path.is_file():
        raise SpecError(f"no such {what}", source=str(path))
    try:
        with path.open("rb") as fh:
            raw = fh.read()
        # a byte-order mark (Windows editors write one) is not TOML but means UTF-8: drop it
        return tomllib.loads(raw.decode("utf-8").removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"not valid TOML: {exc}", source=str(path)) from None
    except UnicodeDecodeError:
        raise SpecError("not a text (UTF-8) TOML file", source=str(path)) from None
    except RecursionError:
        raise SpecError("not valid TOML here: nested too deeply", source=str(path)) from None
    except OSError as exc:
        raise SpecError(f"cannot read it ({exc.strerror or exc})", source=str(path)) from None
