"""Scenario files: strict loading of the YAML schema documented in scenarios/README.md.

Every problem is one :class:`ScenarioError` naming the file, the key path (and the line for
problems of the YAML itself) and what was expected — raised before any FMU is loaded, and
the only exception `load` raises for any file content. Loading is `yaml.safe_load` plus:

* a plain scalar that YAML 1.1 (PyYAML) and YAML 1.2 read differently is refused with what
  to write instead: `1e-3` (a string in 1.1, a number in 1.2: write `1.0e-3`), `no`, `on`,
  `yes` (booleans in 1.1 only), `12:30` (750 in base 60 in 1.1), `017` (octal in 1.1),
  `1_000`, `0b101`, dates. So a file this loader accepts means the same to every YAML tool;
* duplicate keys, non-scalar keys and merge keys (`<<`) are errors, unknown tags too (no
  `!!python/...`);
* a file is at most MAX_FILE_BYTES of UTF-8, nested at most MAX_DEPTH levels, and expands to
  at most MAX_NODES values through its aliases (no billion laughs; no recursive aliases);
* unknown keys are errors (with a suggestion); numbers must be finite and in range; the run
  at most MAX_STEPS communication steps; the name a plain folder name.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import math
import re
import reprlib
import stat
from collections.abc import Hashable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from camt import paths

DEFAULT_FMUS = {
    "plant": paths.default_fmu_dir() / "CamtPlant.fmu",
    "controller": paths.default_fmu_dir() / "ShiftController.fmu",
}
COUPLINGS = ("jacobi", "gauss-seidel")
#: ω_c·h above this makes the sampled current loop lose its damping (PHYSICS.md §3)
MAX_OMEGA_C_H = 0.3
#: communication steps per run: the master keeps every point in memory (~250 B each)
MAX_STEPS = 10_000_000
#: fmi2Integer is 32-bit: an integer parameter beyond it would be wrapped by ctypes
INT32 = (-(2**31), 2**31 - 1)


class ScenarioError(ValueError):
    """A scenario problem: `where` is "file: key.path", `message` what was expected."""

    def __init__(self, where: str, message: str) -> None:
        super().__init__(f"{where}: {message}")
        self.where = where
        self.message = message


@dataclass(frozen=True)
class Component:
    """One co-simulation slave: FMU path, parameter values, and contract → FMU port names."""

    fmu: Path
    parameters: dict[str, Any]
    port_map: dict[str, str]
    default_fmu: bool
    #: the SHA-256 the FMU must have (scenario key `sha256`), lower-case hex; None: any
    sha256: str | None = None


@dataclass(frozen=True)
class ShiftRequest:
    """Request `gear` at time `at` [s], or when `signal` goes above/below `threshold`."""

    gear: int
    at: float | None = None
    signal: str | None = None
    above: bool = True
    threshold: float = 0.0


@dataclass(frozen=True)
class Table:
    """Piecewise-linear table of (x, value) points; held constant outside its range."""

    x: tuple[float, ...]
    y: tuple[float, ...]
    over: str = "time"  # or "distance" (road grade only)

    def __call__(self, x: float) -> float:
        xs, ys = self.x, self.y
        if x <= xs[0]:
            return ys[0]
        if x >= xs[-1]:
            return ys[-1]
        lo, hi = 0, len(xs) - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if xs[mid] <= x:
                lo = mid
            else:
                hi = mid
        w = (x - xs[lo]) / (xs[hi] - xs[lo])
        return ys[lo] + w * (ys[hi] - ys[lo])


#: how a requested shift can end (camt.orchestration.metrics.shift); `expect: {outcome: ...}` names
#: the
#: one a scenario intends when it is not "completed"
OUTCOMES = ("completed", "fault", "timed_out", "run_failed", "refused", "not_triggered",
            "wrong_gear")  # fmt: skip


@dataclass(frozen=True)
class Expectation:
    """A bound on a shift metric: `metric` of shift `shift` (None = every shift) in [min, max];
    or, with `outcome`, how that shift ends (a shift that does not complete is a failed run
    unless an expectation names its outcome)."""

    metric: str | None
    shift: int | None
    minimum: float | None
    maximum: float | None
    outcome: str | None = None


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (SI units throughout)."""

    name: str
    description: str
    path: Path
    sha256: str
    plant: Component
    controller: Component
    step: float
    stop_time: float
    n_steps: int
    coupling: str
    order: tuple[str, str]
    #: "exchange": the plant's outputs at t0 reach the controller during initialization;
    #: "none": as Ecos and libcosim, the controller starts from its inputs' start values
    initialization: str
    initial_gear: int
    initial_speed: float
    initial_torque: float | None
    torque_demand: float | Table
    shifts: tuple[ShiftRequest, ...]
    grade: float | Table
    record_every: int
    signals: tuple[str, ...] | None
    expectations: tuple[Expectation, ...] = field(default=())
    #: run although camt.orchestration.scenario.plausibility finds problems (`--force`; run.json
    #: records them)
    force: bool = False
    #: multi-rate: the controller steps every k-th plant step with step k·h
    #: (camt.orchestration.cosim.master;
    #: the convergence study holds the controller's sample period while h is refined); 1 = every
    #: step, the single-rate loop
    controller_every: int = 1
    #: "grid": the communication points are t0 + k·h (the default); "align": the plant (an
    #: FMI 3 FMU that may return early) ends a step at each event it locates inside it, and
    #: the master adds that point (camt.orchestration.cosim.master, docs/FMI3.md)
    events: str = "grid"


# ---------------------------------------------------------------------- YAML reading
#: a scenario is a few kB: anything larger is a mistake (or an attack on the loader)
MAX_FILE_BYTES = 1 << 20
#: nesting levels (PyYAML's composer recurses once per level; a scenario needs 5)
MAX_DEPTH = 64
#: nodes of the document with every alias expanded (a billion-laughs file expands to 10^9)
MAX_NODES = 500_000

_TAG = "tag:yaml.org,2002:"
_NULL, _BOOL, _INT, _FLOAT, _STR = (_TAG + t for t in ("null", "bool", "int", "float", "str"))
#: a plain scalar that YAML 1.1 (PyYAML) and YAML 1.2 read differently
_AMBIGUOUS = "tag:camt-cosim,2026:yaml-1.1-or-1.2"
_MERGE = _TAG + "merge"
#: UTF-16 surrogates: PyYAML turns the escapes "\ud800\udc00" into two, not one character
_SURROGATE = re.compile("[\ud800-\udfff]")
_NO_MERGE = "merge keys (<<) are not supported: write the keys out"
#: the YAML 1.2 core schema (§10.3.2), which other tools (and YAML 1.2 parsers) apply
_CORE_SCHEMA = (
    (_NULL, re.compile(r"null|Null|NULL|~|")),
    (_BOOL, re.compile(r"true|True|TRUE|false|False|FALSE")),
    (_INT, re.compile(r"[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+")),
    (_FLOAT, re.compile(r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
                        r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)")),
)  # fmt: skip


class _Refused(yaml.MarkedYAMLError):
    """Valid YAML that a scenario file may not contain (the message says what to write);
    `key` is the key path of the value, when known."""

    def __init__(self, problem: str, mark, key: str = "") -> None:
        super().__init__(problem=problem, problem_mark=mark)
        self.key = key


def _core_tag(text: str) -> str:
    return next((tag for tag, rx in _CORE_SCHEMA if rx.fullmatch(text)), _STR)


def _core_int(text: str) -> int:
    if text[:2] == "0o":
        return int(text[2:], 8)
    return int(text[2:], 16) if text[:2] == "0x" else int(text, 10)


class _StrictLoader(yaml.SafeLoader):
    """safe_load with the refusals of this module's docstring: duplicate or unhashable keys,
    merge keys, nesting deeper than MAX_DEPTH, aliases expanding beyond MAX_NODES or into
    themselves. A plain scalar whose YAML 1.1 and YAML 1.2 readings differ becomes an
    :class:`_Ambiguous` string, refused where it is read (so with the schema's key path).
    Exceptions PyYAML's constructors let escape (`!!int x`, `!!timestamp y`, more digits than
    Python converts) come out as YAML errors with the node's position."""

    def __init__(self, stream) -> None:
        super().__init__(stream)
        self._depth = 0
        # values are built depth-first in document order (at most MAX_DEPTH deep, see
        # _check_expansion), so that the key path of each is known for messages
        self.deep_construct = True
        self._keys: list[str] = []

    def key_path(self) -> str:
        return "".join(k if k.startswith("[") else f".{k}" for k in self._keys).lstrip(".")

    def resolve(self, kind, value, implicit):
        tag = super().resolve(kind, value, implicit)
        if tag == _MERGE:
            return tag  # refused where it is constructed, as a key or as a value
        if kind is yaml.ScalarNode and implicit[0] and self._differs(tag, value):
            return _AMBIGUOUS
        return tag

    def _differs(self, tag: str, text: str) -> bool:
        core = _core_tag(text)
        if tag != core:
            return True
        if tag == _INT:  # 017: octal 15 in YAML 1.1, 17 in YAML 1.2
            try:
                return _int_11(self, text) != _core_int(text)
            except ValueError:  # more digits than Python converts: refused when constructed
                return False
        return False

    def _join_surrogates(self, node, text: str) -> str:
        """Surrogate pairs joined: JSON writes U+1F600 as "\\ud83d\\ude00", which YAML 1.2 (a
        superset of JSON) means too, where PyYAML leaves two halves. A lone half is refused."""
        try:
            return text.encode("utf-16-le", "surrogatepass").decode("utf-16-le")
        except UnicodeDecodeError:
            bad = ord(_SURROGATE.search(text).group())
            raise _Refused(
                f"the escape \\u{bad:04x} is half of a UTF-16 surrogate pair, not a character: "
                "write the character itself (or \\U and 8 hex digits)",
                node.start_mark,
                self.key_path(),
            ) from None

    def compose_node(self, parent, index):
        if self._depth >= MAX_DEPTH:
            mark = self.peek_event().start_mark
            raise _Refused(f"nested deeper than {MAX_DEPTH} levels", mark)
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def get_single_node(self):
        node = super().get_single_node()
        if node is not None:
            _check_expansion(node)
        return node

    def construct_object(self, node, deep=False):
        try:
            data = super().construct_object(node, deep=deep)
            if isinstance(data, str) and _SURROGATE.search(data):
                data = self._join_surrogates(node, data)
            return data
        except yaml.YAMLError:
            raise
        except (ValueError, TypeError, KeyError, AttributeError, IndexError, OverflowError) as exc:
            shown = _SHORT.repr(node.value) if isinstance(node, yaml.ScalarNode) else node.id
            why = f" ({_SHORT.repr(str(exc))[1:-1]})" if isinstance(exc, ValueError) else ""
            raise _Refused(
                f"cannot read {shown} as {node.tag}{why}", node.start_mark, self.key_path()
            ) from None


def _int_11(loader: yaml.SafeLoader, text: str) -> int:
    """PyYAML's (YAML 1.1) reading of an int scalar."""
    return loader.construct_yaml_int(yaml.ScalarNode(_INT, text))


def _construct_mapping(loader: _StrictLoader, node, deep: bool = False) -> dict:
    if not isinstance(node, yaml.MappingNode):
        raise yaml.constructor.ConstructorError(
            None, None, f"expected a mapping for {node.tag}, found a {node.id}", node.start_mark
        )
    seen: dict[Any, Any] = {}
    marks: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        here = loader.key_path()
        if key_node.tag == _MERGE:
            raise _Refused(_NO_MERGE, key_node.start_mark, here)
        key = loader.construct_object(key_node, deep=True)
        if not isinstance(key, Hashable):
            raise _Refused(
                f"a key must be a scalar, not a {key_node.id}", key_node.start_mark, here
            )
        if key in marks:
            first = marks[key].line + 1
            raise _Refused(
                f"duplicate key {_SHORT.repr(key)} (first at line {first})",
                key_node.start_mark,
                here,
            )
        marks[key] = key_node.start_mark
        loader._keys.append(str(key))
        try:
            seen[key] = loader.construct_object(value_node, deep=True)
        finally:
            loader._keys.pop()
    return seen


def _construct_sequence(loader: _StrictLoader, node) -> list:
    if not isinstance(node, yaml.SequenceNode):
        raise yaml.constructor.ConstructorError(
            None, None, f"expected a sequence for {node.tag}, found a {node.id}", node.start_mark
        )
    out = []
    for k, child in enumerate(node.value):
        loader._keys.append(f"[{k}]")
        try:
            out.append(loader.construct_object(child, deep=True))
        finally:
            loader._keys.pop()
    return out


class _Ambiguous(str):
    """A plain scalar that YAML 1.1 and YAML 1.2 read differently, kept as its text: refused,
    with `problem` (what to write instead) and its line, wherever the schema reads it — and
    by :func:`refuse_ambiguous` wherever else it ended up."""

    problem: str
    mark: Any

    def refuse(self, where: str) -> ScenarioError:
        return ScenarioError(
            where, f"{self.problem} (line {self.mark.line + 1}, column {self.mark.column + 1})"
        )


def _construct_ambiguous(loader: _StrictLoader, node: yaml.ScalarNode) -> _Ambiguous:
    value = _Ambiguous(node.value)
    value.problem, value.mark = _ambiguity(loader, node.value), node.start_mark
    return value


def _construct_merge(loader: _StrictLoader, node) -> None:
    raise _Refused(_NO_MERGE + " (or quote '<<')", node.start_mark, loader.key_path())


def refuse_ambiguous(file: Path | str, data: Any) -> None:
    """Raise for the first ambiguous scalar left anywhere in `data` (keys included): what the
    schema did not read as a value (a signal name, a port map entry)."""
    stack: list[tuple[str, Any]] = [("", data)]
    seen: set[int] = set()
    while stack:
        path, value = stack.pop()
        if isinstance(value, _Ambiguous):
            raise value.refuse(f"{file}: {path or '(top)'}")
        if isinstance(value, dict | list) and id(value) not in seen:
            seen.add(id(value))
            if isinstance(value, list):
                items = [(f"{path}[{k}]", v) for k, v in enumerate(value)]
            else:
                items = []
                for k, v in value.items():
                    sub = f"{path}.{k}" if path else str(k)
                    items += [(sub, k), (sub, v)]
            stack.extend(reversed(items))


def _ambiguity(loader: _StrictLoader, text: str) -> str:
    """What `text` means in YAML 1.1 and 1.2, and what to write instead."""
    tag11 = yaml.SafeLoader.resolve(loader, yaml.ScalarNode, text, (True, False))
    tag12 = _core_tag(text)
    quoted = f"'{text}'" if "'" not in text else f'"{text}"'
    if tag11 == _BOOL:
        value = "true" if text.lower() in ("yes", "on", "y") else "false"
        return (f"{text} is the boolean {value} in YAML 1.1 but a string in YAML 1.2: write "
                f"{value} for the boolean, or {quoted} (quoted) for the string")  # fmt: skip
    if tag11 == _TAG + "timestamp":
        return f"{text} is a date in YAML 1.1 but a string in YAML 1.2: write {quoted} (quoted)"
    if tag11 == _INT and tag12 == _INT:
        a, b = _int_11(loader, text), _core_int(text)
        return (f"{text} is {a} in YAML 1.1 (octal) but {b} in YAML 1.2: write {a} or {b} "
                "without the leading zero")  # fmt: skip
    if tag11 in (_INT, _FLOAT):  # YAML 1.1 only: base 60 (12:30), 1_000, 0b101, +0x1f
        value = _int_11(loader, text) if tag11 == _INT else loader.construct_yaml_float(
            yaml.ScalarNode(_FLOAT, text))  # fmt: skip
        shown = value if tag11 == _INT else _yaml_float(value)
        return (f"{text} is the number {shown} in YAML 1.1 but a string in YAML 1.2: write "
                f"{shown} for the number, or {quoted} (quoted) for the string")  # fmt: skip
    if tag12 in (_INT, _FLOAT):  # YAML 1.2 only: 1e-3, 1.0e3, -.5, 0o17, 09
        shown = _core_int(text) if tag12 == _INT else _yaml_float_text(text)
        return (f"{text} is a string in YAML 1.1 (PyYAML) but the number {shown} in YAML 1.2: "
                f"write {shown} for the number, or {quoted} (quoted) for the string")  # fmt: skip
    return f"{text} is read differently by YAML 1.1 and YAML 1.2: write {quoted} (quoted)"


def _yaml_float(value: float) -> str:
    """`value` as a plain scalar that YAML 1.1 and 1.2 both read as this float."""
    if not math.isfinite(value):
        return ".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf")
    return _yaml_float_text(repr(value))


_DECIMAL = re.compile(r"([-+]?)([0-9]*)(?:\.([0-9]*))?(?:[eE]([-+]?)([0-9]+))?")


def _yaml_float_text(text: str) -> str:
    """A decimal number written so that YAML 1.1 reads it as a float too: a digit before and
    after the point, a signed exponent (`1e-3` → `1.0e-3`, `-.5` → `-0.5`, `2E5` → `2.0e+5`)."""
    m = _DECIMAL.fullmatch(text) if any(c.isdigit() for c in text) else None
    if m is None:
        return text
    sign, whole, frac, esign, exp = m.groups()
    out = f"{sign}{whole or '0'}.{frac or '0'}"
    return f"{out}e{esign or '+'}{exp}" if exp else out


def _check_expansion(root) -> None:
    """Refuse a document whose aliases expand beyond MAX_NODES nodes or MAX_DEPTH levels, or
    into themselves. Counted without expanding (each node once, iteratively), so a billion
    laughs costs no more than its own size."""
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    open_: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, closing = stack.pop()
        key = id(node)
        kids = _children(node)
        if closing:
            open_.discard(key)
            size[key] = 1 + sum(size[id(k)] for k in kids)
            depth[key] = 1 + max((depth[id(k)] for k in kids), default=0)
            if size[key] > MAX_NODES:
                raise _Refused(
                    f"aliases expand this to more than {MAX_NODES} values", node.start_mark
                )
            if depth[key] > MAX_DEPTH:
                raise _Refused(f"aliases nest this deeper than {MAX_DEPTH} levels", node.start_mark)
            continue
        if key in size:
            continue
        if key in open_:
            raise _Refused("an alias inside the value it refers to (a recursive structure)",
                           node.start_mark)  # fmt: skip
        open_.add(key)
        stack.append((node, True))
        stack.extend((k, False) for k in kids if id(k) not in size)


def _children(node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)
_StrictLoader.add_constructor(_AMBIGUOUS, _construct_ambiguous)
_StrictLoader.add_constructor(_MERGE, _construct_merge)


def read_text(path: Path) -> tuple[bytes, str]:
    """The file's bytes and its text: a regular file, at most MAX_FILE_BYTES, UTF-8."""
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            raise ScenarioError(str(path), "not a regular file")
        with path.open("rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(str(path), f"cannot read the file: {exc.strerror}") from None
    except ValueError as exc:  # an embedded NUL in the path
        raise ScenarioError(repr(str(path)), f"cannot read the file: {exc}") from None
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(
            str(path), f"larger than {MAX_FILE_BYTES} bytes: not a scenario, sweep or port map"
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            f"{path}:{line}", f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})"
        ) from None
    return data, text


def parse_yaml(text: str, name: str) -> Any:
    """`text` by the rules of this module (`name` is the file, for messages)."""
    try:
        return yaml.load(text, Loader=_StrictLoader)
    except yaml.reader.ReaderError as exc:
        line = text[: exc.position].count("\n") + 1
        char = exc.character
        shown = f"#x{char:04x}" if isinstance(char, int) else repr(char)
        raise ScenarioError(
            f"{name}:{line}", f"not valid YAML: unacceptable character {shown}: {exc.reason}"
        ) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        where = f"{name}:{mark.line + 1}:{mark.column + 1}" if mark else name
        problem = getattr(exc, "problem", None) or str(exc)
        if isinstance(exc, _Refused):
            raise ScenarioError(f"{where}: {exc.key}" if exc.key else where, problem) from None
        raise ScenarioError(where, f"not valid YAML: {problem}") from None


def read_yaml(path: Path) -> Any:
    """A YAML file (scenario, sweep, port map) by the rules of this module."""
    path = Path(path)
    return parse_yaml(read_text(path)[1], str(path))


# ---------------------------------------------------------------------- checked access
class _Node:
    """A mapping being read: tracks its key path and which keys were used."""

    def __init__(self, file: Path, path: str, value: Any) -> None:
        self.file, self.path = file, path
        if not isinstance(value, dict):
            raise ScenarioError(self.where(), f"expected a mapping, got {_kind(value)}")
        self.value = value
        self.used: set[str] = set()

    def where(self, key: str | None = None) -> str:
        path = f"{self.path}.{key}" if key and self.path else (key or self.path or "(top)")
        return f"{self.file}: {path}"

    def get(
        self,
        key: str,
        default: Any = ...,
    ) -> Any:
        self.used.add(key)
        if key in self.value:
            value = self.value[key]
            if isinstance(value, _Ambiguous):
                raise value.refuse(self.where(key))
            return value
        if default is ...:
            typo = difflib.get_close_matches(key, [str(k) for k in self.value], n=1)
            hint = f" (is {typo[0]!r} a misspelling? did you mean {key!r})" if typo else ""
            raise ScenarioError(self.where(key), f"required key is missing{hint}")
        return default

    def child(self, key: str, default: Any = ...) -> _Node:
        value = self.get(key, {} if default is ... else default)
        return _Node(self.file, f"{self.path}.{key}" if self.path else key, value)

    def number(self, key, default=..., *, positive=False, minimum=None, maximum=None) -> float:
        value = self.get(key, default)
        return _number(self.where(key), value, positive=positive, minimum=minimum, maximum=maximum)

    def integer(self, key, default=..., *, minimum=None, maximum=None) -> int:
        value = self.get(key, default)
        where = self.where(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(where, f"expected an integer, got {_kind(value)}")
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise ScenarioError(where, f"{value} is out of range {minimum}..{maximum}")
        return value

    def string(self, key, default=..., choices=None) -> str:
        value = self.get(key, default)
        where = self.where(key)
        if not isinstance(value, str):
            raise ScenarioError(where, f"expected a string, got {_kind(value)}")
        if choices and value not in choices:
            raise ScenarioError(where, f"{value!r} is not one of {', '.join(choices)}")
        return value

    def finish(self) -> None:
        unknown = [k for k in self.value if k not in self.used]
        if unknown:
            key = unknown[0]
            close = difflib.get_close_matches(str(key), sorted(self.used), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            allowed = ", ".join(sorted(self.used))
            raise ScenarioError(self.where(str(key)), f"unknown key (allowed: {allowed}){hint}")


_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxstring, _SHORT.maxother = 3, 60, 60
_SHORT.maxlist = _SHORT.maxdict = _SHORT.maxset = _SHORT.maxtuple = 4


def _kind(value: Any) -> str:
    """A short description of a wrong value (a huge list or string is cut, not printed)."""
    if value is None:
        return "nothing (null)"
    if isinstance(value, str):
        return f"the string {_SHORT.repr(value)}"
    return f"{type(value).__name__} {_SHORT.repr(value)}"


def _number(where, value, *, positive=False, minimum=None, maximum=None) -> float:
    if isinstance(value, _Ambiguous):
        raise value.refuse(where)
    if isinstance(value, str):
        hint = ""
        if _DECIMAL.fullmatch(value.strip()) and any(c.isdigit() for c in value):
            hint = f" (write it unquoted: {_yaml_float_text(value.strip())})"
        raise ScenarioError(where, f"expected a number, got {_kind(value)}{hint}")
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(where, f"expected a number, got {_kind(value)}")
    try:
        value = float(value)
    except OverflowError:
        raise ScenarioError(where, f"{_SHORT.repr(value)} is too large for a number") from None
    if not math.isfinite(value):
        raise ScenarioError(where, f"expected a finite number, got {value!r}")
    if positive and value <= 0.0:
        raise ScenarioError(where, f"expected a number > 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise ScenarioError(where, f"expected a number >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise ScenarioError(where, f"expected a number <= {maximum}, got {value!r}")
    return value


def _table(where: str, value: Any, over: str = "time") -> Table:
    if not isinstance(value, list) or len(value) < 1:
        raise ScenarioError(where, "expected a list of [x, value] pairs")
    xs, ys = [], []
    for k, point in enumerate(value):
        if not isinstance(point, list) or len(point) != 2:
            raise ScenarioError(f"{where}[{k}]", f"expected an [x, value] pair, got {point!r}")
        xs.append(_number(f"{where}[{k}][0]", point[0]))
        ys.append(_number(f"{where}[{k}][1]", point[1]))
    if any(b <= a for a, b in itertools.pairwise(xs)):
        raise ScenarioError(where, f"the {over} points must strictly increase, got {xs}")
    return Table(tuple(xs), tuple(ys), over)


# ---------------------------------------------------------------------- the schema
def load(path: str | Path) -> Scenario:
    """Read and validate a scenario file (see scenarios/README.md for the schema)."""
    path = Path(path)
    raw, text = read_text(path)
    data = parse_yaml(text, str(path))
    if data is None:
        raise ScenarioError(str(path), "empty: a scenario is a mapping (scenarios/README.md)")
    top = _Node(path, "", data)
    name = _name(top)
    description = top.string("description", "")
    plant = _component(top.child("plant", {}), "plant", path)
    controller = _component(top.child("controller", {}), "controller", path)

    sim = top.child("simulation")
    step = sim.number("step", positive=True)
    stop = sim.number("stop_time", positive=True)
    ratio = stop / step
    if not ratio <= MAX_STEPS + 0.5:  # also inf: a subnormal step
        raise ScenarioError(
            sim.where("stop_time"),
            f"stop_time / step = {ratio:.3g} steps, more than {MAX_STEPS:.0e} (the master keeps "
            "every communication point in memory)",
        )
    n_steps = round(ratio)
    if abs(n_steps * step - stop) > 1e-9 * stop:
        raise ScenarioError(
            sim.where("stop_time"),
            f"stop_time = {stop!r} s is not a multiple of step = {step!r} s "
            f"({stop / step:.6g} steps)",
        )
    coupling = sim.string("coupling", "gauss-seidel", COUPLINGS)
    initialization = sim.string("initialization", "exchange", ("exchange", "none"))
    order = sim.get("order", ["plant", "controller"])
    if order not in (["plant", "controller"], ["controller", "plant"]):
        raise ScenarioError(
            sim.where("order"), "expected [plant, controller] or [controller, plant]"
        )
    events = sim.string("events", "grid", EVENT_POLICIES)
    if events == "align":
        _check_early_return(sim.where("events"), plant)
    sim.finish()

    init = top.child("initial", {})
    n_gears = 4
    gear = init.integer("gear", 1, minimum=0, maximum=n_gears)
    speed = init.number("vehicle_speed", 10.0)
    torque = init.get("motor_torque", None)
    if torque is not None:
        torque = _number(init.where("motor_torque"), torque)
    init.finish()

    drv = top.child("driver", {})
    demand_raw = drv.get("torque_demand", 0.0)
    if isinstance(demand_raw, dict):
        node = _Node(path, "driver.torque_demand", demand_raw)
        demand: float | Table = _table(node.where("table"), node.get("table"))
        node.finish()
    else:
        demand = _number(drv.where("torque_demand"), demand_raw)
    shifts = tuple(_shift(path, k, s, n_gears) for k, s in enumerate(_list(drv, "shifts")))
    drv.finish()

    road = top.child("road", {})
    grade = _grade(road)
    road.finish()

    rec = top.child("record", {})
    interval = rec.number("interval", min(10 * step, stop), positive=True, maximum=stop)
    every = round(interval / step)
    if every < 1 or abs(every * step - interval) > 1e-9 * interval:
        raise ScenarioError(
            rec.where("interval"), f"{interval!r} s is not a multiple of step = {step!r} s"
        )
    signals = rec.get("signals", None)
    if signals is not None:
        if not isinstance(signals, list) or not all(isinstance(s, str) for s in signals):
            raise ScenarioError(rec.where("signals"), "expected a list of signal names")
        signals = tuple(signals)
    rec.finish()

    expectations = tuple(_expectation(path, k, e) for k, e in enumerate(_list(top, "expect")))
    top.finish()
    refuse_ambiguous(path, data)
    return Scenario(
        name=name,
        description=description,
        path=path,
        sha256=hashlib.sha256(raw).hexdigest(),
        plant=plant,
        controller=controller,
        step=step,
        stop_time=stop,
        n_steps=n_steps,
        coupling=coupling,
        order=tuple(order),
        initialization=initialization,
        initial_gear=gear,
        initial_speed=speed,
        initial_torque=torque,
        torque_demand=demand,
        shifts=shifts,
        grade=grade,
        record_every=every,
        signals=signals,
        expectations=expectations,
        events=events,
    )


#: simulation.events: fixed communication points, or points also at the plant's events
EVENT_POLICIES = ("grid", "align")


def _check_early_return(where: str, plant: Component) -> None:
    """`events: align` needs a plant FMU that may return early from a step (FMI 3.0,
    mightReturnEarlyFromDoStep): the project's FMI 3 plant, CamtPlant-fmi3.fmu."""
    hint = "name one, e.g. plant: {fmu: fmus/build/CamtPlant-fmi3.fmu} (make fmus builds it)"
    if plant.default_fmu:
        raise ScenarioError(where, "align needs an FMI 3.0 plant FMU that may return early "
                            f"from a step; the default plant is FMI 2.0: {hint}")  # fmt: skip
    from lxml import etree

    from camt.orchestration.safety.fmu_archive import FmuArchiveError
    from camt.orchestration.safety.fmu_archive import read_model_description as read_archive

    try:  # the archive inspected first, the XML parsed without entities or DTD
        _, xml = read_archive(plant.fmu)
        parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)
        root = etree.fromstring(xml, parser)
    except (FmuArchiveError, etree.XMLSyntaxError, ValueError) as exc:
        raise ScenarioError(where, f"align: cannot read {plant.fmu.name}: {exc}") from None
    version = root.get("fmiVersion") or "?"
    cs = root.find("CoSimulation")
    early = cs is not None and cs.get("mightReturnEarlyFromDoStep") == "true"
    if not version.startswith("3") or not early:
        what = (f"FMI {version}" if not version.startswith("3")
                else "mightReturnEarlyFromDoStep is false")  # fmt: skip
        raise ScenarioError(where, f"align needs a plant FMU that may return early from a step; "
                            f"{plant.fmu.name} cannot ({what}): {hint}")  # fmt: skip


def _grade(road: _Node) -> float | Table:
    """road.grade [rad], or road.grade_percent [%] (rise over run ·100, converted to
    atan(p/100) rad): a number or a table; the hard range is ±0.5 rad (±54.6 %)."""
    if "grade" in road.value and "grade_percent" in road.value:
        raise ScenarioError(road.where(), "give either 'grade' [rad] or 'grade_percent' [%]")
    key = "grade_percent" if "grade_percent" in road.value else "grade"
    to_rad = (lambda p: math.atan(p / 100.0)) if key == "grade_percent" else (lambda x: x)
    limit = 100.0 * math.tan(0.5) if key == "grade_percent" else 0.5
    raw = road.get(key, 0.0)
    if isinstance(raw, dict):
        node = _Node(road.file, f"road.{key}", raw)
        over = node.string("over", "time", ("time", "distance"))
        table = _table(node.where("table"), node.get("table"), over)
        node.finish()
        for k, y in enumerate(table.y):
            if not -limit <= y <= limit:
                raise ScenarioError(
                    node.where(f"table[{k}]"), f"expected a grade within ±{limit:.4g}, got {y!r}"
                )
        return Table(table.x, tuple(to_rad(y) for y in table.y), over)
    return to_rad(_number(road.where(key), raw, minimum=-limit, maximum=limit))


def _list(node: _Node, key: str) -> list:
    value = node.get(key, [])
    if not isinstance(value, list):
        raise ScenarioError(node.where(key), f"expected a list, got {_kind(value)}")
    return value


def _component(node: _Node, role: str, scenario: Path) -> Component:
    fmu_raw = node.get("fmu", None)
    if fmu_raw is None:
        fmu, default = DEFAULT_FMUS[role], True
    else:
        if not isinstance(fmu_raw, str) or not fmu_raw:
            raise ScenarioError(node.where("fmu"), f"expected a path, got {_kind(fmu_raw)}")
        try:
            fmu = Path(fmu_raw)
            fmu = fmu if fmu.is_absolute() else (scenario.parent / fmu).resolve()
            is_file = fmu.is_file()
        except (OSError, ValueError) as exc:  # a NUL in the path, a name too long
            raise ScenarioError(node.where("fmu"), f"not a usable path: {exc}") from None
        if not is_file:
            raise ScenarioError(node.where("fmu"), f"no such file: {fmu}")
        default = False
    sha256 = node.get("sha256", None)
    if sha256 is not None:
        if not isinstance(sha256, str) or not re.fullmatch(r"[0-9a-fA-F]{64}", sha256):
            raise ScenarioError(
                node.where("sha256"),
                f"expected the FMU's SHA-256 as 64 hex digits (`sha256sum FILE`, or the sha256 "
                f"line of `camt check-fmu`), got {_kind(sha256)}",
            )
        sha256 = sha256.lower()
    params = node.get("parameters", {})
    if not isinstance(params, dict):
        raise ScenarioError(node.where("parameters"), f"expected a mapping, got {_kind(params)}")
    checked = {}
    for key, value in params.items():
        where = node.where(f"parameters.{key}")
        if not isinstance(key, str):
            raise ScenarioError(where, "parameter names must be strings")
        if isinstance(value, bool):
            checked[key] = value
        elif isinstance(value, int) and key != "t_D":
            if not INT32[0] <= value <= INT32[1]:
                raise ScenarioError(where, f"{_SHORT.repr(value)} is out of the 32-bit range")
            checked[key] = value
        else:
            checked[key] = _number(where, value)
    if role == "controller" and "t_D" in checked:
        t_D = _number(node.where("parameters.t_D"), checked.pop("t_D"), positive=True)
        for stage in ("t_release", "t_speed", "t_reinstate"):
            checked.setdefault(stage, t_D)
    port_map = node.get("port_map", {})
    if isinstance(port_map, str) and port_map:  # a file, relative to the scenario like `fmu`
        from camt.orchestration.interop.conformance import read_port_map

        port_map = read_port_map(scenario.parent / port_map, node.where("port_map"))
    if not isinstance(port_map, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in port_map.items()
    ):
        raise ScenarioError(
            node.where("port_map"),
            "expected a mapping of contract name: FMU name, or the path of a YAML file holding one",
        )
    node.finish()
    return Component(fmu, checked, dict(port_map), default, sha256)


def _name(top: _Node) -> str:
    """The scenario's name: also the default output folder out/NAME, so one plain name."""
    name = top.string("name")
    bad = next((c for c in name if c in "/\\" or not c.isprintable()), None)
    if not name or name in (".", "..") or bad is not None or len(name) > 128:
        why = f"contains {bad!r}" if bad is not None else "is not a plain name"
        raise ScenarioError(
            top.where("name"),
            f"{_kind(name)} {why}: the name is the output folder out/NAME (at most 128 "
            "printable characters, no / or \\)",
        )
    return name


def _shift(path: Path, k: int, raw: Any, n_gears: int) -> ShiftRequest:
    node = _Node(path, f"driver.shifts[{k}]", raw)
    gear = node.integer("gear", minimum=1, maximum=n_gears)
    if "at" in raw and "when" in raw:
        raise ScenarioError(node.where(), "give either 'at' or 'when', not both")
    if "at" in raw:
        request = ShiftRequest(gear, at=node.number("at", minimum=0.0))
    else:
        when = node.child("when")
        signal = when.string("signal")
        above = "above" in when.value
        if above == ("below" in when.value):
            raise ScenarioError(when.where(), "give exactly one of 'above' or 'below'")
        threshold = when.number("above" if above else "below")
        when.finish()
        request = ShiftRequest(gear, signal=signal, above=above, threshold=threshold)
    node.finish()
    return request


def _expectation(path: Path, k: int, raw: Any) -> Expectation:
    node = _Node(path, f"expect[{k}]", raw)
    outcome = node.string("outcome", choices=OUTCOMES) if "outcome" in node.value else None
    metric = node.string("metric") if outcome is None or "metric" in node.value else None
    shift = node.get("shift", None)
    if shift is not None and (isinstance(shift, bool) or not isinstance(shift, int) or shift < 0):
        raise ScenarioError(node.where("shift"), f"expected a shift index >= 0, got {shift!r}")
    if outcome is not None and metric is None:
        if "min" in node.value or "max" in node.value:
            raise ScenarioError(node.where(), "'min'/'max' bound a 'metric': give one")
        lo = hi = None
    else:
        lo, hi = bounds(node)
    node.finish()
    return Expectation(metric, shift, lo, hi, outcome)


def bounds(node: _Node) -> tuple[float | None, float | None]:
    """A node's `min` and `max` (either may be left out, not both): expectations, sweep
    constraints."""
    lo = node.get("min", None)
    hi = node.get("max", None)
    lo = None if lo is None else _number(node.where("min"), lo)
    hi = None if hi is None else _number(node.where("max"), hi)
    if lo is None and hi is None:
        raise ScenarioError(node.where(), "give 'min', 'max' or both")
    return lo, hi
