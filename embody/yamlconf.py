"""One way to read a YAML configuration file and one way to check a section of it.

Every configuration the project reads (robot descriptions, skeleton and VRM mappings, calibration files,
model and training configs) goes through :func:`read_yaml_mapping` and :class:`Section`, so every file
fails the same way: one ``<file>: <key path>: <what>`` message per problem, exit code 2.

A :class:`Section` refuses what it was not asked for: each accessor marks its key as read, and
:meth:`Section.finish` reports every key that nothing read as unknown, with the closest known key. A
typo in a safety threshold (``tracking_max_dg``) is therefore an error, never a silent default.

A leaf: imports nothing of the project except ``embody.errors``.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from embody.errors import EmbodyError

_MISSING = object()

#: libyaml's parser where PyYAML has it (about 8x faster: most of ``load_robot``'s time was PyYAML's pure
#: Python scanner), else PyYAML's own; the safe constructor either way, so the same documents come out.
FAST_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_yaml_mapping(path: str | Path, error_cls: type[EmbodyError], what: str = "file") -> dict:
    """The top-level mapping of a YAML file; a missing file, bad YAML or a non-mapping is ``error_cls``.

    ``what`` names the kind of file in the "not found" message (``"robot description"``, ...)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise error_cls(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise error_cls(f"{path}: is a directory, expected a YAML {what}") from None
    except UnicodeDecodeError:
        raise error_cls(f"{path}: not a text file (expected a YAML {what})") from None
    except OSError as exc:
        raise error_cls(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        data = _parse(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}:" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error_cls(f"{path}:{where} not valid YAML ({problem})") from None
    if not isinstance(data, dict):
        got = "an empty file" if data is None else f"a {type(data).__name__}"
        raise error_cls(f"{path}: expected a mapping at the top level, got {got}")
    return data


def _parse(text: str) -> Any:
    """``yaml.safe_load(text)``, through libyaml when present. A document libyaml refuses is read again by
    PyYAML's own parser, so a bad file's message (line, problem) is worded as it always was."""
    try:
        return yaml.load(text, Loader=FAST_LOADER)
    except yaml.YAMLError:
        if FAST_LOADER is yaml.SafeLoader:
            raise
        return yaml.safe_load(text)


def closest(name: str, known: Iterable[str]) -> str | None:
    """The known name nearest to ``name`` (for "did you mean" hints), or None."""
    match = difflib.get_close_matches(str(name), [str(k) for k in known], n=1, cutoff=0.6)
    return match[0] if match else None


class Problems:
    """Collects ``<source>: <key path>: <what>`` so a user fixes every problem in one go."""

    def __init__(self, source: str, error_cls: type[EmbodyError] = EmbodyError) -> None:
        self.source = source
        self.error_cls = error_cls
        self.items: list[str] = []

    def add(self, key: str, message: str) -> None:
        self.items.append(f"{self.source}: {key}: {message}" if key else f"{self.source}: {message}")

    def __bool__(self) -> bool:
        return bool(self.items)

    def raise_if_any(self) -> None:
        """One ``error_cls`` carrying every problem (``.problems``) in its message."""
        if not self.items:
            return
        if len(self.items) == 1:
            message = self.items[0]
        else:
            body = "; ".join(p.split(": ", 1)[1] if ": " in p else p for p in self.items)
            message = f"{self.source}: {len(self.items)} problems: {body}"
        exc = self.error_cls(message)
        exc.problems = list(self.items)  # type: ignore[attr-defined]
        raise exc


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


class Section:
    """A checked view of one mapping in a config file.

    Accessors return the value (or the default) and record a problem, never raise, for a bad value; they
    return the default then so checking can go on. Call :meth:`finish` when every key has been asked
    for: any key nobody asked for is reported as unknown. ``section(key)`` gives a nested Section."""

    def __init__(self, problems: Problems, data: Any, path: str = "", *, allow_none: bool = True) -> None:
        self.problems = problems
        self.path = path
        self.seen: set[str] = set()
        if data is None and allow_none:
            data = {}
        if not isinstance(data, Mapping):
            problems.add(path, f"expected a mapping, got {data!r}")
            data = {}
        self.data: Mapping = data

    # --- bookkeeping -------------------------------------------------------------------------------
    def key(self, name: str) -> str:
        """The key path of ``name`` in this section (for messages)."""
        return _join(self.path, name)

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = None) -> Any:
        """The value as written (marks the key as known); no check."""
        self.seen.add(name)
        return self.data.get(name, default)

    def bad(self, name: str, message: str) -> None:
        self.problems.add(self.key(name), message)

    def finish(self, also_known: Iterable[str] = ()) -> None:
        """Report every key that no accessor asked for (nor ``also_known`` lists) as unknown."""
        known = self.seen | set(also_known)
        for name in sorted(set(map(str, self.data)) - known):
            hint = closest(name, known)
            expected = ", ".join(sorted(known)) or "nothing"
            more = f"did you mean '{hint}'? " if hint else ""
            self.problems.add(self.key(name), f"unknown key ({more}expected one of: {expected})")

    # --- typed accessors ---------------------------------------------------------------------------
    def _get(self, name: str, default: Any, required: bool) -> Any:
        self.seen.add(name)
        if name not in self.data or self.data[name] is None:
            if required:
                self.problems.add(self.key(name), "required")
            return _MISSING
        return self.data[name]

    def number(
        self,
        name: str,
        default: float | None = None,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        hi_open: bool = False,
        required: bool = False,
        unit: str = "",
    ) -> float | None:
        """A finite real in ``[lo, hi]`` (open ends with ``lo_open``/``hi_open``)."""
        value = self._get(name, default, required)
        if value is _MISSING:
            return default
        return check_number(self.problems, self.key(name), value, default, lo=lo, hi=hi,
                            lo_open=lo_open, hi_open=hi_open, unit=unit)

    def integer(
        self, name: str, default: int | None = None, *, lo: int | None = None, hi: int | None = None,
        required: bool = False,
    ) -> int | None:
        value = self._get(name, default, required)
        if value is _MISSING:
            return default
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                self.bad(name, f"expected an integer, got {value!r}")
                return default
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            self.bad(name, f"{value} is out of range {_range(lo, hi)}")
            return default
        return int(value)

    def boolean(self, name: str, default: bool | None = None, *, required: bool = False) -> bool | None:
        value = self._get(name, default, required)
        if value is _MISSING:
            return default
        if not isinstance(value, bool):
            self.bad(name, f"expected true or false, got {value!r}")
            return default
        return value

    def string(
        self, name: str, default: str | None = None, *, required: bool = False, nonempty: bool = True,
    ) -> str | None:
        value = self._get(name, default, required)
        if value is _MISSING:
            return default
        if not isinstance(value, str) or (nonempty and not value.strip()):
            self.bad(name, f"expected a {'non-empty ' if nonempty else ''}string, got {value!r}")
            return default
        return value

    def choice(
        self, name: str, options: Iterable[Any], default: Any = None, *, required: bool = False,
    ) -> Any:
        options = list(options)
        value = self._get(name, default, required)
        if value is _MISSING:
            return default
        if value not in options or isinstance(value, bool) != any(isinstance(o, bool) for o in options):
            hint = closest(str(value), [str(o) for o in options])
            more = f" (did you mean {hint!r}?)" if hint else ""
            self.bad(name, f"{value!r} is not one of {', '.join(repr(o) for o in options)}{more}")
            return default
        return value

    def sequence(
        self, name: str, default: list | None = None, *, length: int | None = None, required: bool = False,
    ) -> list | None:
        value = self._get(name, default, required)
        if value is _MISSING:
            return default
        if not isinstance(value, list | tuple):
            self.bad(name, f"expected a list, got {value!r}")
            return default
        if length is not None and len(value) != length:
            self.bad(name, f"expected {length} values, got {len(value)}")
            return default
        return list(value)

    def numbers(
        self, name: str, default: list[float] | None = None, *, length: int | None = None,
        lo: float | None = None, hi: float | None = None, required: bool = False,
    ) -> list[float] | None:
        """A list of finite reals, each in ``[lo, hi]``."""
        seq = self.sequence(name, None, length=length, required=required)
        if seq is None:
            return default
        out: list[float] = []
        for i, v in enumerate(seq):
            x = check_number(self.problems, _join(self.key(name), i), v, None, lo=lo, hi=hi)
            if x is None:
                return default
            out.append(x)
        return out

    def section(self, name: str, *, required: bool = False) -> Section:
        """The nested mapping ``name`` as a Section (empty when absent)."""
        value = self._get(name, None, required)
        return Section(self.problems, None if value is _MISSING else value, self.key(name))

    def items(self, name: str) -> list[tuple[str, Section]]:
        """A mapping of named sub-mappings (``joints: {a: {...}, b: {...}}``), each as a Section."""
        value = self._get(name, None, False)
        if value is _MISSING:
            return []
        if not isinstance(value, Mapping):
            self.bad(name, f"expected a mapping, got {value!r}")
            return []
        return [(str(k), Section(self.problems, v, _join(self.key(name), str(k)))) for k, v in value.items()]

    def each(self, name: str, *, required: bool = False) -> list[Section]:
        """A list of mappings (``joints: [{...}, {...}]``), each as a Section keyed ``name[i]``."""
        seq = self.sequence(name, None, required=required)
        if seq is None:
            return []
        return [Section(self.problems, v, _join(self.key(name), i), allow_none=False)
                for i, v in enumerate(seq)]

    def custom(
        self, name: str, parse: Callable[[Any], Any], default: Any = None, *, required: bool = False,
    ) -> Any:
        """``parse(value)`` for a value of a form only the caller knows; a ``ValueError`` it raises is
        recorded as this key's problem."""
        value = self._get(name, default, required)
        if value is _MISSING:
            return default
        try:
            return parse(value)
        except ValueError as exc:
            self.bad(name, str(exc))
            return default


def _range(lo: float | None, hi: float | None, lo_open: bool = False, hi_open: bool = False) -> str:
    left = "(" if lo_open or lo is None else "["
    right = ")" if hi_open or hi is None else "]"
    return f"{left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{right}"


def check_number(
    problems: Problems, key: str, value: Any, default: float | None = None, *,
    lo: float | None = None, hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
    unit: str = "",
) -> float | None:
    """``value`` as a float when it is a finite real within the bounds; else a problem and ``default``."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        problems.add(key, f"expected a number, got {value!r}")
        return default
    x = float(value)
    below = lo is not None and (x <= lo if lo_open else x < lo)
    above = hi is not None and (x >= hi if hi_open else x > hi)
    if below or above:
        u = f" {unit}" if unit else ""
        problems.add(key, f"{value}{u} is out of range {_range(lo, hi, lo_open, hi_open)}")
        return default
    return x
