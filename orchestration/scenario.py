"""Scenario files: strict loading of the YAML schema documented in scenarios/README.md.

Every problem is one :class:`ScenarioError` naming the file, the key path and what was
expected — raised before any FMU is loaded. Loading is `yaml.safe_load` semantics plus:
duplicate keys are errors; unknown keys are errors (with a suggestion); numbers must be
finite; YAML 1.1 traps are caught (PyYAML reads `1e-3` as a *string*: the error says to
write `1.0e-3`).
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parent.parent
DEFAULT_FMUS = {
    "plant": REPO / "fmus" / "build" / "CamtPlant.fmu",
    "controller": REPO / "fmus" / "build" / "ShiftController.fmu",
}
COUPLINGS = ("jacobi", "gauss-seidel")
#: ω_c·h above this makes the sampled current loop lose its damping (PHYSICS.md §3)
MAX_OMEGA_C_H = 0.3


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


@dataclass(frozen=True)
class Expectation:
    """A bound on a shift metric: `metric` of shift `shift` (None = every shift) in [min, max]."""

    metric: str
    shift: int | None
    minimum: float | None
    maximum: float | None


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


# ---------------------------------------------------------------------- YAML reading
class _StrictLoader(yaml.SafeLoader):
    """safe_load that refuses duplicate keys."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False):
    seen: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark
            )
        seen[key] = loader.construct_object(value_node, deep=deep)
    return seen


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def read_yaml(path: Path) -> Any:
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(str(path), f"cannot read the file: {exc.strerror}") from None
    try:
        return yaml.load(text, Loader=_StrictLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else str(path)
        problem = getattr(exc, "problem", None) or str(exc)
        raise ScenarioError(where, f"not valid YAML: {problem}") from None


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
            return self.value[key]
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


def _kind(value: Any) -> str:
    if isinstance(value, str):
        return f"the string {value!r}"
    return f"{type(value).__name__} {value!r}"


def _number(where, value, *, positive=False, minimum=None, maximum=None) -> float:
    if isinstance(value, str):
        try:
            float(value)
            hint = (
                f" (YAML 1.1 reads {value!r} as a string: write it with a decimal point, "
                f"e.g. {_decimal(value)})"
            )
        except ValueError:
            hint = ""
        raise ScenarioError(where, f"expected a number, got the string {value!r}{hint}")
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(where, f"expected a number, got {_kind(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(where, f"expected a finite number, got {value!r}")
    if positive and value <= 0.0:
        raise ScenarioError(where, f"expected a number > 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise ScenarioError(where, f"expected a number >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise ScenarioError(where, f"expected a number <= {maximum}, got {value!r}")
    return value


def _decimal(text: str) -> str:
    mantissa, _, exponent = text.lower().partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    return f"{mantissa}e{exponent}" if exponent else mantissa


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
    data = read_yaml(path)
    top = _Node(path, "", data)
    name = top.string("name")
    description = top.string("description", "")
    plant = _component(top.child("plant", {}), "plant", path)
    controller = _component(top.child("controller", {}), "controller", path)

    sim = top.child("simulation")
    step = sim.number("step", positive=True)
    stop = sim.number("stop_time", positive=True)
    n_steps = round(stop / step)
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
    grade_raw = road.get("grade", 0.0)
    if isinstance(grade_raw, dict):
        node = _Node(path, "road.grade", grade_raw)
        over = node.string("over", "time", ("time", "distance"))
        grade: float | Table = _table(node.where("table"), node.get("table"), over)
        node.finish()
    else:
        grade = _number(road.where("grade"), grade_raw, minimum=-0.5, maximum=0.5)
    road.finish()

    rec = top.child("record", {})
    interval = rec.number("interval", 10 * step, positive=True)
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
    return Scenario(
        name=name,
        description=description,
        path=path,
        sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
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
    )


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
        if not isinstance(fmu_raw, str):
            raise ScenarioError(node.where("fmu"), f"expected a path, got {_kind(fmu_raw)}")
        fmu = Path(fmu_raw)
        fmu = fmu if fmu.is_absolute() else (scenario.parent / fmu).resolve()
        if not fmu.is_file():
            raise ScenarioError(node.where("fmu"), f"no such file: {fmu}")
        default = False
    params = node.get("parameters", {})
    if not isinstance(params, dict):
        raise ScenarioError(node.where("parameters"), f"expected a mapping, got {_kind(params)}")
    checked = {}
    for key, value in params.items():
        where = node.where(f"parameters.{key}")
        if not isinstance(key, str):
            raise ScenarioError(where, "parameter names must be strings")
        if isinstance(value, bool | int):
            checked[key] = value
        else:
            checked[key] = _number(where, value)
    if role == "controller" and "t_D" in checked:
        t_D = checked.pop("t_D")
        if t_D <= 0:
            raise ScenarioError(node.where("parameters.t_D"), f"expected a number > 0, got {t_D}")
        for stage in ("t_release", "t_speed", "t_reinstate"):
            checked.setdefault(stage, t_D)
    port_map = node.get("port_map", {})
    if not isinstance(port_map, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in port_map.items()
    ):
        raise ScenarioError(node.where("port_map"), "expected a mapping of contract name: FMU name")
    node.finish()
    return Component(fmu, checked, dict(port_map), default)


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
    metric = node.string("metric")
    shift = node.get("shift", None)
    if shift is not None and (isinstance(shift, bool) or not isinstance(shift, int) or shift < 0):
        raise ScenarioError(node.where("shift"), f"expected a shift index >= 0, got {shift!r}")
    lo = node.get("min", None)
    hi = node.get("max", None)
    lo = None if lo is None else _number(node.where("min"), lo)
    hi = None if hi is None else _number(node.where("max"), hi)
    if lo is None and hi is None:
        raise ScenarioError(node.where(), "give 'min', 'max' or both")
    node.finish()
    return Expectation(metric, shift, lo, hi)
