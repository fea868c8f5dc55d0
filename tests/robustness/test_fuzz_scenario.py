"""Fuzzing the scenario and sweep loaders: any file yields a valid object or one ScenarioError.

`camt.orchestration.scenario.language.load` (and `camt.orchestration.studies.sweep.load_sweep`) must
be total: whatever
the bytes, the result is a Scenario (Sweep) or a ScenarioError whose message is non-empty and
names the file — never a TypeError, KeyError, RecursionError, a yaml error or a hang.

The documents come from four generators: documents built from the real schema (every key of
scenarios/README.md, valid values) and then mutated (keys dropped, renamed or added, values
replaced by wrong types, YAML 1.1 trap scalars, tags, aliases, random unicode; lines
duplicated, dropped, truncated); arbitrary text; arbitrary bytes; and structural YAML (anchor
and alias bombs, deep nesting, tags). Each bug the fuzzing found is an @example below.

Profiles (tests/robustness/conftest.py): "fast" in `make test`, "long" in `make fuzz`. The
number of cases run and how many loaded is printed at the end of the module.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import pytest
from fuzz_counts import report_cases
from hypothesis import example, given, settings
from hypothesis import strategies as st

from camt.orchestration.scenario.language import Scenario, ScenarioError, load
from camt.orchestration.studies.sweep import Sweep, load_sweep

CASES: Counter = Counter()


@pytest.fixture(scope="module", autouse=True)
def _report_cases(request):
    """Print the number of fuzz cases this module ran (and whether any test failed)."""
    yield from report_cases(request, CASES, __file__)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fuzz_scenario")
    (root / "their.fmu").write_bytes(b"")  # a file for plant.fmu / controller.fmu to name
    (root / "base.yaml").write_text(BASE)
    return root


def _outcome(kind: str, path: Path, loader) -> object | None:
    """Load `path`; the only allowed failure is a ScenarioError naming the file."""
    CASES[f"{kind}:cases"] += 1
    try:
        result = loader(path)
    except ScenarioError as exc:
        assert exc.message and exc.message.strip(), f"empty message: {exc!r}"
        assert str(path) in str(exc) or repr(str(path)) in str(exc), str(exc)
        CASES[f"{kind}:refused"] += 1
        return None
    CASES[f"{kind}:loaded"] += 1
    return result


def _check_scenario(path: Path) -> Scenario | None:
    scenario = _outcome("scenario", path, load)
    if scenario is not None:  # a valid object is consistent with itself
        assert isinstance(scenario, Scenario)
        assert scenario.step > 0 and math.isfinite(scenario.stop_time)
        assert abs(scenario.n_steps * scenario.step - scenario.stop_time) <= 1e-9 * (
            scenario.stop_time
        )
        assert scenario.record_every >= 1
    return scenario


# ---------------------------------------------------------------------- a tiny YAML writer
class Raw(str):
    """Text written into the document verbatim (a trap scalar, a tag, an alias, garbage)."""


def scalar(value) -> str:
    if isinstance(value, Raw):
        return str(value)
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        text = repr(value)
        if "e" in text:  # a float YAML 1.1 reads as a float: 1.0e-05, not 1e-05
            mantissa, exponent = text.split("e")
            mantissa += "" if "." in mantissa else ".0"
            exponent = exponent if exponent[0] in "+-" else "+" + exponent
            text = f"{mantissa}e{exponent}"
        return text
    return json.dumps(str(value))  # JSON strings are YAML double-quoted strings


def flow(value) -> str:
    if isinstance(value, dict):
        return "{" + ", ".join(f"{scalar(k)}: {flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(flow(v) for v in value) + "]"
    return scalar(value)


def block(value: dict, indent: int = 0) -> str:
    pad = " " * indent
    lines = []
    for k, v in value.items():
        if isinstance(v, dict) and v and not isinstance(v, Raw):
            lines.append(f"{pad}{scalar(k)}:")
            lines.append(block(v, indent + 2))
        else:
            lines.append(f"{pad}{scalar(k)}: {flow(v)}")
    return "\n".join(lines)


# ---------------------------------------------------------------------- the schema, valid
SIGNALS = ["vehicle_speed", "vehicle_jerk", "motor_speed", "engaged_gear", "motor_voltage"]
METRICS = ["duration", "peak_jerk", "peak_jerk_lp10", "torque_hole_impulse"]
PLANT_PARAMETERS = ["M", "J_m", "R_w", "C_d"]
CONTROLLER_PARAMETERS = ["t_D", "t_release", "t_speed", "t_reinstate", "omega_c"]

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
positive = st.floats(1e-3, 1e3, allow_nan=False, allow_infinity=False)
names = st.from_regex(r"[A-Za-z][A-Za-z0-9_\-]{0,20}", fullmatch=True)


@st.composite
def tables(draw, low=-1e3, high=1e3):
    xs = sorted(set(draw(st.lists(st.floats(0.0, 10.0), min_size=1, max_size=5))))
    return [[x, draw(st.floats(low, high))] for x in xs]


@st.composite
def shifts(draw, stop: float):
    if draw(st.booleans()):
        return {"at": draw(st.floats(0.0, stop)), "gear": draw(st.integers(1, 4))}
    side = draw(st.sampled_from(["above", "below"]))
    when = {"signal": draw(st.sampled_from(SIGNALS)), side: draw(finite)}
    return {"when": when, "gear": draw(st.integers(1, 4))}


@st.composite
def components(draw, parameters: list[str]):
    out = {}
    if draw(st.booleans()):
        out["fmu"] = draw(st.sampled_from(["their.fmu", "missing.fmu"]))
    if draw(st.booleans()):
        out["parameters"] = {
            k: draw(positive) for k in draw(st.lists(st.sampled_from(parameters), unique=True))
        }
    if draw(st.booleans()):
        out["port_map"] = {draw(st.sampled_from(SIGNALS)): draw(names)}
    if draw(st.booleans()):
        out["sha256"] = draw(st.from_regex(r"[0-9a-f]{64}", fullmatch=True))
    return out


@st.composite
def scenario_documents(draw) -> dict:
    """A document valid by scenarios/README.md: every optional key sometimes present."""
    step = draw(st.sampled_from([1e-4, 5e-5, 2e-4, 1e-3, 0.01]))
    n = draw(st.integers(1, 400))
    stop = n * step
    doc: dict = {"name": draw(names)}
    if draw(st.booleans()):
        doc["description"] = draw(st.text(max_size=30))
    for role, params in (("plant", PLANT_PARAMETERS), ("controller", CONTROLLER_PARAMETERS)):
        if draw(st.booleans()):
            doc[role] = draw(components(params))
    sim: dict = {"step": step, "stop_time": stop}
    if draw(st.booleans()):
        sim["coupling"] = draw(st.sampled_from(["jacobi", "gauss-seidel"]))
    if draw(st.booleans()):
        sim["order"] = draw(st.permutations(["plant", "controller"]))
    if draw(st.booleans()):
        sim["initialization"] = draw(st.sampled_from(["exchange", "none"]))
    doc["simulation"] = sim
    if draw(st.booleans()):
        initial = {"gear": draw(st.integers(0, 4)), "vehicle_speed": draw(st.floats(0, 50))}
        if draw(st.booleans()):
            initial["motor_torque"] = draw(st.floats(-300, 300))
        doc["initial"] = initial
    if draw(st.booleans()):
        driver: dict = {}
        if draw(st.booleans()):
            driver["torque_demand"] = draw(finite | tables().map(lambda t: {"table": t}))
        if draw(st.booleans()):
            driver["shifts"] = draw(st.lists(shifts(stop), max_size=3))
        doc["driver"] = driver
    if draw(st.booleans()):
        grade = st.floats(-0.5, 0.5) | st.builds(
            lambda t, over: {"table": t, "over": over},
            tables(-0.5, 0.5),
            st.sampled_from(["time", "distance"]),
        )
        doc["road"] = {"grade": draw(grade)}
    if draw(st.booleans()):
        record: dict = {"interval": draw(st.integers(1, n)) * step}
        if draw(st.booleans()):
            record["signals"] = draw(st.lists(st.sampled_from(SIGNALS), max_size=3))
        doc["record"] = record
    if draw(st.booleans()):
        doc["expect"] = [
            {"metric": draw(st.sampled_from(METRICS)), "max": draw(positive)}
            | ({"shift": draw(st.integers(0, 3))} if draw(st.booleans()) else {})
        ]
    return doc


# ---------------------------------------------------------------------- mutations
TRAPS = [
    "1e-3", "1.0e3", "2E5", "-.5", "+.5", "no", "yes", "on", "off", "NO", "Off", "y", "n",
    "12:30", "1:30:00", "190:20:30.15", "017", "09", "0o17", "0x1F", "-0x1F", "0b101", "1_000",
    "1_000.5", "2024-01-01", "2001-12-14t21:59:43.10-05:00", "<<", "=", "~", "null", "",
    ".inf", "-.inf", ".nan", ".NaN", "1e999", "-0", "0.0", "-1.0", "1.0e+308", "1.0e-320",
    "4.9e-324", "9" * 30, "9" * 400, "9" * 5000, "'quoted'", '"dq"', "''",
    "!!python/object/apply:os.system ['true']", "!!python/name:os.system", "!!binary aGk=",
    "!!binary ====", "!!int abc", "!!int 1e5", "!!float x", "!!bool maybe", "!!timestamp x",
    "!!timestamp 2024-13-45", "!!set {a, b}", "!!omap [a: 1]", "!!pairs [a: 1, a: 2]",
    "!!map [1, 2]", "!!seq {a: 1}", "!!str 1", "!!null x", "!foo bar", "!<tag:x> 1",
    "*undefined", "&anchor 1", "&a [*a]", "[1, 2]", "{a: 1}", "[[0.0, 1.0]]", "{? [a]: 1}",
    "{table: [[0.0, 1.0], [1.0, 2.0]]}", "{table: [[1.0, 0.0], [0.0, 2.0]]}", "[]", "{}",
    "|\n  text", ">-\n  folded", "? complex", "- item", "%YAML 1.1", "--- x", "...", "#c",
    "@reserved", "`backtick", "\t1.0", "\x00", "\x07", "\ufeff", "\u2028", "\ud7ff", "a: b: c",
    "[" * 80 + "]" * 80, "{a: " * 70 + "1" + "}" * 70,
]  # fmt: skip
bad_values = st.one_of(
    st.sampled_from(TRAPS).map(Raw),
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(-(10**30), 10**30),
    st.floats(),
    st.floats(min_value=0, max_value=1e-300),
    st.text(max_size=20),
    st.lists(st.integers(0, 3), max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
    st.text(max_size=10).map(Raw),  # unquoted random text
)


def _paths(doc, prefix=()) -> list[tuple]:
    out = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc)
    for k, v in items:
        out.append((*prefix, k))
        if isinstance(v, dict | list) and not isinstance(v, Raw):
            out.extend(_paths(v, (*prefix, k)))
    return out


def _at(doc, path):
    for k in path:
        doc = doc[k]
    return doc


@st.composite
def mutated(draw, documents, values=bad_values) -> str:
    """A document of `documents`, damaged up to three times in its values (replaced by one of
    `values`, dropped, renamed, extra keys) and up to twice in its lines."""
    doc = draw(documents)
    for _ in range(draw(st.integers(0, 3))):
        paths = _paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = _at(doc, path[:-1]), path[-1]
        how = draw(st.sampled_from(["replace", "replace", "drop", "add", "rename"]))
        if how == "replace":
            parent[key] = draw(values)
        elif how == "drop":
            del parent[key]
        elif how == "add" and isinstance(parent, dict):
            parent[draw(st.text(max_size=8) | st.sampled_from(TRAPS).map(Raw))] = draw(values)
        elif how == "rename" and isinstance(parent, dict) and isinstance(key, str):
            parent[key + draw(st.sampled_from(["s", "_", "X"]))] = parent.pop(key)
    text = block(doc) + "\n"
    lines = text.splitlines(keepends=True)
    for _ in range(draw(st.integers(0, 2))):  # line-level damage: duplicates, drops, cuts
        if not lines:
            break
        k = draw(st.integers(0, len(lines) - 1))
        how = draw(st.sampled_from(["duplicate", "drop", "truncate", "insert", "indent"]))
        if how == "duplicate":
            lines.insert(k, lines[k])
        elif how == "drop":
            del lines[k]
        elif how == "truncate":
            lines[k] = lines[k][: draw(st.integers(0, len(lines[k])))]
        elif how == "insert":
            lines.insert(k, draw(st.sampled_from(TRAPS) | st.text(max_size=12)) + "\n")
        else:
            lines[k] = " " * draw(st.integers(1, 3)) + lines[k]
    return "".join(lines)


# ---------------------------------------------------------------------- structural YAML
@st.composite
def alias_bombs(draw) -> str:
    """Billion laughs: `levels` anchors, each a list of `fan` aliases to the previous one."""
    fan, levels = draw(st.integers(2, 12)), draw(st.integers(1, 12))
    lines = ["a0: &a0 [lol]"]
    for k in range(1, levels + 1):
        lines.append(f"a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * fan)}]")
    target = draw(st.sampled_from(["name", "description", "driver", "expect"]))
    lines.append(f"{target}: *a{levels}")
    lines.append("simulation: {step: 1.0e-4, stop_time: 0.01}")
    if target != "name":
        lines.append("name: bomb")
    return "\n".join(lines) + "\n"


@st.composite
def nested(draw) -> str:
    depth = draw(st.integers(1, 400))
    kind = draw(st.sampled_from(["flow-list", "flow-map", "block-map", "block-list"]))
    if kind == "flow-list":
        value = "[" * depth + "1" + "]" * depth
    elif kind == "flow-map":
        value = "{a: " * depth + "1" + "}" * depth
    elif kind == "block-map":
        value = (
            "\n"
            + "".join(" " * (2 * k + 2) + "a:\n" for k in range(depth))
            + " " * (2 * depth + 2)
            + "1"
        )
    else:
        value = (
            "\n"
            + "".join(" " * (2 * k + 2) + "-\n" for k in range(depth))
            + " " * (2 * depth + 2)
            + "1"
        )
    key = draw(st.sampled_from(["name", "driver", "simulation", "plant"]))
    return f"{key}: {value}\nname2: x\n"


@st.composite
def aliased_documents(draw) -> str:
    """A valid document whose values are shared through anchors and aliases (allowed)."""
    doc = draw(scenario_documents())
    text = block(doc)
    return "defaults: &d {step: 1.0e-4, stop_time: 0.01}\n" + text.replace(
        "simulation:", "simulation_: *d\nsimulation:", 1
    )


structural = st.one_of(alias_bombs(), nested(), aliased_documents())


# ---------------------------------------------------------------------- the properties
GOOD = "name: t\nsimulation: {step: 1.0e-4, stop_time: 0.01}\n"


@settings(max_examples=settings().max_examples * 4)
@given(mutated(scenario_documents()))
def test_schema_documents_load_or_fail_with_a_scenario_error(folder, text):
    path = folder / "scenario.yaml"
    path.write_text(text, errors="surrogatepass")
    _check_scenario(path)


def test_unmutated_schema_documents_load(folder):
    """The generator's documents are valid: the mutations, not the writer, make them fail."""

    @settings(max_examples=max(20, settings().max_examples // 3))
    @given(scenario_documents())
    def check(doc):
        for role in ("plant", "controller"):
            if doc.get(role, {}).get("fmu") == "missing.fmu":
                doc[role]["fmu"] = "their.fmu"
        path = folder / "valid.yaml"
        path.write_text(block(doc) + "\n", errors="surrogatepass")
        try:
            assert isinstance(load(path), Scenario)
        except ScenarioError as exc:
            raise AssertionError(f"{exc}\n---\n{path.read_text()}") from None
        CASES["valid:cases"] += 1

    check()


# every bug the fuzzing found in the loader, as a regression example (the exception it raised)
@settings(max_examples=settings().max_examples * 2)
@given(st.text(max_size=300) | st.sampled_from(TRAPS).map(lambda t: GOOD + "x: " + t + "\n"))
@example("? [a, b]\n: 1\n")  # TypeError: unhashable key (duplicate-key check)
@example("name: !!int abc\n")  # ValueError out of PyYAML's int constructor
@example("name: !!float x\n")  # ValueError (float constructor)
@example("name: !!bool maybe\n")  # KeyError (bool constructor)
@example("name: !!timestamp x\n")  # AttributeError (timestamp constructor)
@example("name: !!timestamp 2024-13-45\n")  # ValueError: month must be in 1..12
@example(GOOD + "x: " + "9" * 5000 + "\n")  # ValueError: int beyond Python's 4300 digits
@example(GOOD.replace("0.01}", "1" + "0" * 400 + "}"))  # OverflowError: int too large for float
@example("name: " + "[" * 2000 + "]" * 2000 + "\n")  # RecursionError in PyYAML's composer
@example("a: &a [*a]\nname: *a\n")  # a recursive alias
@example("a: &a [x,x,x,x,x,x,x,x,x]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\n"
         "c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]\nd: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]\n"
         "e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]\nf: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]\n"
         "name: *f\n")  # billion laughs: the error message printed 10^6 values  # fmt: skip
@example(GOOD.replace("1.0e-4", "5.0e-324"))  # OverflowError: round(inf) (stop / step)
@example(GOOD + "record: {interval: 1.0e+300}\n")  # OverflowError: round(inf) (interval)
@example(GOOD + 'plant: {fmu: "a\\0b"}\n')  # ValueError: embedded null byte
@example(GOOD + "plant: {fmu: " + "a" * 5000 + "}\n")  # OSError: file name too long
@example(GOOD.replace("name: t", "name: ../../etc/x"))  # out/NAME outside out/
@example(GOOD + "controller: {parameters: {t_D: true}}\n")  # a bool taken as t_D = 1 s
@example(GOOD + "plant: {parameters: {M: 99999999999}}\n")  # wraps in fmi2Integer
@example(GOOD.replace("name: t", "name: no"))  # YAML 1.1 boolean where a string is expected
@example(GOOD.replace("0.01}", "1:30}"))  # base 60: stop_time = 90 s
@example(GOOD.replace("1.0e-4", "1.0e4"))  # the old hint said to write 1.0e4 again
@example(GOOD.replace("stop_time: 0.01", "stop_time: 0.01, stop_time: 0.02"))  # duplicate
@example("base: &b {step: 1.0e-4}\nsimulation: {<<: *b, stop_time: 0.01}\nname: t\n")  # merge
@example("")  # empty file
@example(GOOD + 'description: "\\ud800"\n')  # a lone surrogate: no encoder writes it
@example(GOOD + 'description: "\\ud83d\\ude00"\n')  # a surrogate pair (JSON style): one character
def test_any_text_loads_or_fails_with_a_scenario_error(folder, text):
    path = folder / "text.yaml"
    path.write_text(text, errors="surrogatepass")
    _check_scenario(path)


@given(st.binary(max_size=300) | st.binary(max_size=64).map(lambda b: GOOD.encode() + b))
@example(b"name: \xff\xfe\n")  # UnicodeDecodeError (a ValueError) from read_text
@example(b"\xef\xbb\xbf" + GOOD.encode())  # a UTF-8 byte-order mark loads
@example(b"\xff\xfen\x00a\x00m\x00e\x00")  # UTF-16
def test_any_bytes_load_or_fail_with_a_scenario_error(folder, data):
    path = folder / "bytes.yaml"
    path.write_bytes(data)
    _check_scenario(path)


@given(structural)
def test_aliases_and_nesting_are_bounded(folder, text):
    path = folder / "structure.yaml"
    path.write_text(text)
    _check_scenario(path)


def test_large_and_special_files_are_refused(folder):
    big = folder / "big.yaml"
    big.write_text(GOOD + "description: " + "x" * (1 << 20) + "\n")
    with pytest.raises(ScenarioError, match="larger than"):
        load(big)
    with pytest.raises(ScenarioError, match="not a regular file"):
        load(folder)


# ---------------------------------------------------------------------- sweeps
BASE = "name: base\nsimulation: {step: 1.0e-4, stop_time: 0.01}\ndriver: {shifts: [{at: 0.0, gear: 2}]}\n"  # noqa: E501


@st.composite
def sweep_documents(draw) -> dict:
    doc: dict = {"name": draw(names), "base": "base.yaml"}
    lhs = draw(st.booleans())
    if lhs:
        doc["sample"] = {"method": "lhs", "n": draw(st.integers(1, 20)), "seed": draw(
            st.integers(0, 2**32))}  # fmt: skip
    params: dict = {}
    for address in draw(st.lists(st.sampled_from(
            ["controller.t_D", "controller.t_speed", "plant.M", "road.grade",
             "initial.vehicle_speed", "driver.torque_demand", "gears"]),
            min_size=1, max_size=3, unique=True)):  # fmt: skip
        if address == "gears":
            params[address] = {"values": [[1, 2], [2, 3]]}
        elif draw(st.booleans()):
            params[address] = sorted(set(draw(st.lists(st.floats(0.01, 0.4), min_size=1,
                                                       max_size=3))))  # fmt: skip
        else:
            low = draw(st.floats(0.01, 0.2))
            rng: dict = {"range": [low, low + draw(st.floats(0.01, 0.2))]}
            if not lhs:
                rng["n"] = draw(st.integers(2, 4))
            params[address] = rng
    doc["parameters"] = params
    if draw(st.booleans()):
        doc["metrics"] = draw(st.lists(st.sampled_from(METRICS), min_size=1, unique=True))
    if draw(st.booleans()):
        doc["constraints"] = [{"metric": draw(st.sampled_from(METRICS)), "max": 1.0}]
    if draw(st.booleans()):
        doc["timeout"] = draw(positive)
    return doc


def _sweep_safe(value) -> bool:
    """Values the sweep fuzzing may put anywhere. A known limitation of
    orchestration/studies/sweep.py
    (not this module's to fix) is kept out: sample sizes are not bounded (a grid of three
    ranges with n = 10**4 each is 10**12 points: MemoryError)."""
    return not isinstance(value, int) or isinstance(value, bool) or abs(value) < 50


small_values = bad_values.filter(_sweep_safe)


@settings(max_examples=settings().max_examples * 2)
@given(mutated(sweep_documents(), small_values))
# found by the long profile: a surrogate-pair escape in `base` gave two lone surrogates, and
# Path.resolve() raised UnicodeEncodeError (the pair is now one character, a lone half refused)
@example(
    'name: A\nbase: "\\ud800\\udc00"\nparameters: {controller.t_D: {range: [0.125, 0.25], n: 2}}\n'
)
@example('name: A\nbase: "\\udc00"\nparameters: {controller.t_D: [0.1]}\n')
@example('name: A\nbase: "a\\0b"\nparameters: {controller.t_D: [0.1]}\n')  # ValueError: NUL
def test_sweep_documents_load_or_fail_with_a_scenario_error(folder, text):
    path = folder / "sweep.yaml"
    path.write_text(text, errors="surrogatepass")
    sweep = _outcome("sweep", path, load_sweep)
    if sweep is not None:
        assert isinstance(sweep, Sweep) and sweep.points
