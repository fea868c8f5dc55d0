"""Fuzzing `check_fmu` and the scenario port check with mutated FMUs.

`camt.orchestration.interop.conformance.check_fmu` (behind `camt check-fmu` and runner.check_ports)
must
be total: for any file it returns a Report — errors included — and never raises; the
scenario port check turns every error into one ScenarioError; `camt check-fmu` exits 0, 1
or 2 with a message, never a traceback.

The FMUs are the project's own (built into a temporary folder), their modelDescription.xml
mutated as a tree (elements dropped, duplicated, renamed; attributes dropped or set to wrong
types, causalities, units, value references, indices; unknown elements) and as bytes (cut,
DOCTYPEs with entity bombs and external entities, other encodings, random bytes), zipped
with damage (stored or deflated, duplicate or missing entries, cut or flipped bytes, not a
zip at all). Each bug found is an @example below.
"""

from __future__ import annotations

import contextlib
import io
import random
import zipfile
from collections import Counter
from pathlib import Path

import pytest
from fuzz_counts import report_cases
from hypothesis import example, given, settings
from hypothesis import strategies as st
from lxml import etree

from camt.orchestration.cli import main
from camt.orchestration.interop.conformance import Report, check_fmu
from camt.orchestration.running.runner import check_ports
from camt.orchestration.safety.fmu_archive import ArchiveLimits
from camt.orchestration.scenario.language import ScenarioError, load
from camt.plant.ports import PORTS as PLANT_PORTS

pytestmark = pytest.mark.integration

CASES: Counter = Counter()
ROLES = {"plant": "CamtPlant", "controller": "ShiftController"}


@pytest.fixture(scope="module", autouse=True)
def _report_cases(request):
    """Print the number of fuzz cases this module ran (and whether any test failed)."""
    yield from report_cases(request, CASES, __file__)


@pytest.fixture(scope="module")
def built(project_fmu_dir) -> dict:
    """The project's FMUs (built once per session): role → (path, modelDescription)."""
    out = project_fmu_dir
    fmus = {}
    for role, model in ROLES.items():
        path = out / f"{model}.fmu"
        with zipfile.ZipFile(path) as zf:
            fmus[role] = (path, zf.read("modelDescription.xml"))
    return fmus


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz_md")


# ---------------------------------------------------------------------- mutations
VALUES = [
    "", " ", "-1", "0", "1", "4294967296", "99999999999999999999999", "1e999", "nan", "inf",
    "-inf", "abc", "1.5", "0x10", "true", "false", "yes", "input", "output", "parameter",
    "local", "independent", "calculatedParameter", "structuralParameter", "fixed", "tunable",
    "constant", "continuous", "discrete", "exact", "approx", "calculated", "N.m", "rad/s", "V",
    "m/s", "kg", "2.0", "1.0", "3.0", "motor_voltage", "vehicle_speed", "gear_select", "ω",
    "\u202e", "x" * 5000, "a&amp;b", "1 2 3", "1,2", "5 999", "0 0",
]  # fmt: skip
TAGS = ["Real", "Integer", "Boolean", "String", "Enumeration", "Foo", "ScalarVariable", "Unknown"]


@st.composite
def tree_mutations(draw, xml: bytes) -> bytes:
    root = etree.fromstring(xml)
    elements = list(root.iter())
    for _ in range(draw(st.integers(1, 4))):
        el = elements[draw(st.integers(0, len(elements) - 1))]
        how = draw(st.sampled_from(
            ["drop", "duplicate", "retag", "drop-attribute", "set-attribute", "set-attribute",
             "new-attribute", "new-child", "text"]))  # fmt: skip
        parent = el.getparent()
        if how == "drop" and parent is not None:
            parent.remove(el)
            elements = list(root.iter())
        elif how == "duplicate" and parent is not None:
            parent.insert(parent.index(el), etree.fromstring(etree.tostring(el)))
            elements = list(root.iter())
        elif how == "retag":
            el.tag = draw(st.sampled_from(TAGS))
        elif how == "drop-attribute" and el.attrib:
            del el.attrib[draw(st.sampled_from(sorted(el.attrib)))]
        elif how == "set-attribute" and el.attrib:
            el.set(draw(st.sampled_from(sorted(el.attrib))), draw(values))
        elif how == "new-attribute":
            name = draw(st.sampled_from(["unit", "declaredType", "start", "min", "max",
                                         "causality", "variability", "initial", "index",
                                         "dependencies", "fmiVersion", "bogus"]))  # fmt: skip
            el.set(name, draw(values))
        elif how == "new-child":
            el.append(etree.Element(draw(st.sampled_from(TAGS))))
        elif how == "text":
            el.text = draw(values)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


values = st.sampled_from(VALUES) | st.text(
    st.characters(blacklist_categories=("Cs", "Cc")), max_size=12
)

BOMB = b"""<?xml version="1.0"?>
<!DOCTYPE fmiModelDescription [
 <!ENTITY a "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa">
 <!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">
 <!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">
 <!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;">
 <!ENTITY e "&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;">
 <!ENTITY f "&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;">
]>
"""
XXE = b"""<?xml version="1.0"?>
<!DOCTYPE fmiModelDescription [<!ENTITY x SYSTEM "file:///etc/passwd">]>
"""


def _with_prolog(xml: bytes, prolog: bytes, entity: str) -> bytes:
    body = xml.split(b"?>", 1)[1] if xml.startswith(b"<?xml") else xml
    return prolog + body.replace(b'description="', f'description="&{entity};'.encode(), 1)


@st.composite
def byte_mutations(draw, xml: bytes) -> bytes:
    how = draw(st.sampled_from(
        ["cut", "bomb", "xxe", "encoding", "bom", "insert", "replace", "none"]))  # fmt: skip
    if how == "cut":
        return xml[: draw(st.integers(0, len(xml)))]
    if how == "bomb":
        return _with_prolog(xml, BOMB, "f")
    if how == "xxe":
        return _with_prolog(xml, XXE, "x")
    if how == "encoding":
        enc = draw(st.sampled_from(["UTF-16", "latin-1", "EBCDIC", "bogus", "ascii", "UTF-32"]))
        return xml.replace(b"encoding='UTF-8'", f"encoding='{enc}'".encode(), 1)
    if how == "bom":
        return b"\xef\xbb\xbf" + xml
    if how == "insert":
        k = draw(st.integers(0, len(xml)))
        return xml[:k] + draw(st.binary(min_size=1, max_size=8)) + xml[k:]
    if how == "replace":
        k = draw(st.integers(0, max(len(xml) - 1, 0)))
        return xml[:k] + draw(st.binary(min_size=1, max_size=1)) + xml[k + 1 :]
    return xml


def _zip(members: list[tuple[str, bytes]], method: int) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", method) as zf, warnings_off():
        for name, data in members:
            zf.writestr(name, data)
    return buffer.getvalue()


@contextlib.contextmanager
def warnings_off():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns about duplicate names
        yield


@st.composite
def archives(draw, role: str, xml: bytes) -> bytes:
    """An FMU archive around a mutated modelDescription, itself perhaps damaged."""
    md = draw(tree_mutations(xml)) if draw(st.booleans()) else xml
    md = draw(byte_mutations(md)) if draw(st.integers(0, 2)) == 0 else md
    binary = (f"binaries/linux64/{ROLES[role]}.so", b"\x7fELF not really")
    members = [("modelDescription.xml", md), binary]
    how = draw(st.sampled_from(["plain"] * 6 + ["no-md", "two-md", "no-binary", "cut", "flip",
                                                "garbage", "empty"]))  # fmt: skip
    if how == "no-md":
        members = [binary]
    elif how == "two-md":
        members.append(("modelDescription.xml", xml))
    elif how == "no-binary":
        members = members[:1]
    method = draw(st.sampled_from([zipfile.ZIP_DEFLATED, zipfile.ZIP_STORED]))
    data = _zip(members, method)
    if how == "cut":
        data = data[: draw(st.integers(0, len(data)))]
    elif how == "flip":
        rnd = random.Random(draw(st.integers(0, 2**32)))
        data = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            data[rnd.randrange(len(data))] ^= 1 << rnd.randrange(8)
        data = bytes(data)
    elif how == "garbage":
        data = draw(st.binary(max_size=200))
    elif how == "empty":
        data = b""
    return data


def _check_report(path: Path, role: str) -> Report:
    CASES["check_fmu:cases"] += 1
    report = check_fmu(path, role)
    assert isinstance(report, Report)
    assert report.text().strip()
    if report.ok:
        CASES["check_fmu:fits"] += 1
        assert report.model_description is not None and report.sha256
    else:
        CASES["check_fmu:does not fit"] += 1
        assert report.first_error().message.strip()
    return report


# ---------------------------------------------------------------------- the properties
@pytest.mark.parametrize("role", ["plant", "controller"])
def test_mutated_fmus_give_a_report_never_an_exception(built, folder, role):
    path0, xml = built[role]
    assert check_fmu(path0, role).ok  # the unmutated FMU fits

    plain = _zip([("modelDescription.xml", xml), (f"binaries/linux64/{ROLES[role]}.so", b"")], 8)

    @settings(max_examples=settings().max_examples * 2)
    @given(archives(role, xml))
    @example(plain)
    # found by the long profile: zipfile's NotImplementedError("zip file version 6.4") for a
    # central-directory record (its "version needed" field, offset 6) asking for a newer zip
    @example(plain.replace(b"PK\x01\x02\x14\x03\x14\x00", b"PK\x01\x02\x14\x03\x40\x00"))
    def check(data):
        path = folder / f"{role}.fmu"
        path.write_bytes(data)
        _check_report(path, role)

    check()


def test_the_port_check_raises_only_scenario_errors(built, folder):
    """check_ports (run before every co-simulation) on a scenario naming a mutated FMU."""
    _, xml = built["plant"]
    scenario_file = folder / "scenario.yaml"
    scenario_file.write_text(
        "name: s\nsimulation: {step: 1.0e-4, stop_time: 0.001}\n"
        "plant: {fmu: mutated.fmu, parameters: {M: 1500.0}}\n"
    )

    @given(archives("plant", xml))
    def check(data):
        (folder / "mutated.fmu").write_bytes(data)
        CASES["check_ports:cases"] += 1
        try:
            check_ports(load(scenario_file))
            CASES["check_ports:passed"] += 1
        except ScenarioError as exc:
            assert exc.message.strip() and "plant" in exc.where
            CASES["check_ports:refused"] += 1

    check()


def test_camt_check_fmu_exits_with_a_message(built, folder):
    """The CLI on mutated FMUs: exit code 0/1/2 and text, never a traceback."""
    _, xml = built["controller"]

    @settings(max_examples=max(10, settings().max_examples // 2))
    @given(archives("controller", xml))
    def check(data):
        path = folder / "cli.fmu"
        path.write_bytes(data)
        out, err = io.StringIO(), io.StringIO()
        CASES["camt check-fmu:cases"] += 1
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["check-fmu", str(path), "--role", "controller"])
        assert code in (0, 1, 2)
        if code == 2:  # a file that is no readable zip archive: bad input, said on stderr
            assert err.getvalue().startswith(f"camt check-fmu: {path}: not a readable FMU: ")
        else:
            assert "=> fits" in out.getvalue() or "=> does not fit" in out.getvalue()

    check()


# every bug the fuzzing found, as a regression example: (mutation, the first error expected,
# or the fragments it must contain where it names a line of the FMU build's modelDescription)
REGRESSIONS = {
    "none": None,
    # billion laughs: libxml2 (2.14 here) refuses the amplification itself, in milliseconds
    "bomb": "Maximum entity amplification factor exceeded",
    # any other DOCTYPE (a modelDescription has none): refused before fmpy parses it
    "doctype": "declares a DOCTYPE",
    # an external entity (file:///etc/passwd): never resolved, refused
    "xxe": "external entity",
    # fmpy: AttributeError 'NoneType' object has no attribute 'startswith'
    "no-version": "no fmiVersion: this master drives FMI 2.0 and 3.0",
    # an FMI 2.0 description labelled 3.0: the FMI 3.0 schema refuses it (issue 17: the
    # master drives FMI 3.0 too)
    "fmi3": "does not validate against the FMI 3.0 schema",
    # two variables of one name: fmpy's validation refuses it (pinned: check_fmu relies on it)
    "duplicate-name": ('The variable name "motor_speed" (line ', ") is not unique"),
    # an output index beyond the variables: fmpy raised IndexError ("list index out of range")
    # (1..the plant's variable count: one per declared port)
    "bad-index": (
        "ModelStructure/Outputs (line ",
        f"): '999' is not the index of a variable (1..{len(PLANT_PORTS)})",
    ),
    # a modelIdentifier that is a path: fmpy would load binaries/linux64/<it>.so from there
    "identifier": "modelIdentifier '../../../tmp/evil' is not a C identifier: it names the",
    # two contract ports on one value reference: setting one sets the other
    "shared-vr": "shares Real value reference 4 with motor_current",
}


def _regression(xml: bytes, case: str) -> bytes:
    if case == "bomb":
        return _with_prolog(xml, BOMB, "f")
    if case == "xxe":
        return _with_prolog(xml, XXE, "x")
    if case == "doctype":
        return _with_prolog(xml, b'<!DOCTYPE fmiModelDescription [<!ENTITY a "x">]>\n', "a")
    if case == "no-version":
        return xml.replace(b'fmiVersion="2.0"', b"", 1)
    if case == "fmi3":
        return xml.replace(b'fmiVersion="2.0"', b'fmiVersion="3.0"', 1)
    if case == "duplicate-name":
        return xml.replace(b'name="motor_current"', b'name="motor_speed"', 1)
    if case == "bad-index":
        return xml.replace(b'<Unknown index="5" dependencies="" />', b'<Unknown index="999" />', 1)
    if case == "identifier":
        return xml.replace(b'modelIdentifier="CamtPlant"', b'modelIdentifier="../../../tmp/evil"')
    if case == "shared-vr":
        old = b'name="motor_current" valueReference="5"'
        return xml.replace(old, b'name="motor_current" valueReference="4"', 1)
    return xml


def test_regressions(built, folder):
    _, xml = built["plant"]

    @given(st.sampled_from(sorted(REGRESSIONS)))
    @example("bomb")
    @example("xxe")
    @example("doctype")
    @example("no-version")
    @example("fmi3")
    @example("duplicate-name")
    @example("bad-index")
    @example("identifier")
    @example("shared-vr")
    def check(case):
        path = folder / "regression.fmu"
        binary = ("binaries/linux64/CamtPlant.so", b"")
        path.write_bytes(_zip([("modelDescription.xml", _regression(xml, case)), binary], 8))
        report = _check_report(path, "plant")
        expected = REGRESSIONS[case]
        if expected is None:
            assert report.ok, report.text()
        else:
            fragments = (expected,) if isinstance(expected, str) else expected
            message = report.first_error().message if not report.ok else ""
            assert message and all(f in message for f in fragments), report.text()
        assert "root:" not in report.text()  # nothing of /etc/passwd

    check()


def test_a_model_description_over_the_limit_is_not_parsed(built, folder):
    path0, _ = built["plant"]
    report = check_fmu(path0, "plant", limits=ArchiveLimits(max_model_description=1000))
    assert not report.ok and report.model_description is None
    error = report.first_error()
    assert error.port == "modelDescription.xml" and "more than the limit of 1000 B" in (
        error.message
    )
