"""What a warm child keeps from one sweep point to the next, so that isolation costs a point
little (issue 18: ≤ 5 % of a point's CPU): the FMU libraries stay loaded in it between points
(slaves.KEEP_LOADED; each point still gets fresh instances), the metrics' imports are done
before it reports ready (not in its first point), and the watchdog samples the child's
/proc status through a descriptor bound to that process. Each test fails when the child
gives one of them up."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from camt.orchestration.safety import isolation
from camt.orchestration.scenario.language import load

pytestmark = pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc")

# 1→2 at 0.05 s, 3000 steps with the default FMUs
BASE = """\
name: tiny
controller: {parameters: {t_D: 0.05}}
simulation: {step: 1.0e-4, stop_time: 0.3}
initial: {gear: 1, vehicle_speed: 10.0}
driver: {torque_demand: 200.0, shifts: [{at: 0.05, gear: 2}]}
"""


@pytest.fixture
def fresh_warm_children():
    isolation.close_warm_children()
    yield
    isolation.close_warm_children()


def _mapped_libraries(pid: int, folder: Path) -> set[tuple[str, str]]:
    """(path, inode) of the shared libraries mapped in process `pid` from under `folder`."""
    found = set()
    for line in Path(f"/proc/{pid}/maps").read_text().splitlines():
        fields = line.split(maxsplit=5)
        if len(fields) == 6 and fields[5].startswith(str(folder)) and ".so" in fields[5]:
            found.add((fields[5], fields[4]))
    return found


def test_a_warm_child_keeps_the_fmu_libraries_loaded_across_points(tmp_path, fresh_warm_children):
    (tmp_path / "base.yaml").write_text(BASE)
    scenario = load(tmp_path / "base.yaml")
    result = isolation.simulate_isolated(scenario)
    assert result.error is None, result.error
    child = isolation._WARM.child
    after_first = _mapped_libraries(child.proc.pid, child.folder)
    # both FMUs' libraries, extracted into the child's folder, still mapped after the point
    assert len(after_first) == 2, after_first
    result = isolation.simulate_isolated(scenario)
    assert result.error is None, result.error
    assert isolation._WARM.child is child  # the same child ran the second point
    # the same files (no second extraction, no second copy loaded)
    assert _mapped_libraries(child.proc.pid, child.folder) == after_first


def test_a_warm_child_is_ready_with_the_metrics_imports_done(fresh_warm_children):
    """scipy.signal (the metrics' low-pass filter, ~1-2 s of CPU to import) is loaded by the
    time the child reports ready: a prestarted child's first point does not pay for it."""
    child = isolation.WarmChild(None)
    try:
        assert child.wait_ready(120.0)
        maps = Path(f"/proc/{child.proc.pid}/maps").read_text()
        assert "/scipy/signal/" in maps
    finally:
        child.close()


def _status_kb(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field):
            return int(line.split()[1])
    raise AssertionError(f"no {field} in /proc/{pid}/status")


def test_the_watchdogs_status_reader_reads_its_own_process_only():
    """The figures are those of /proc/<pid>/status read afresh; once the process is reaped
    the reader gives 0 (it does not read whichever process gets the pid next)."""
    code = "import sys; print('r', flush=True); sys.stdin.read()"  # then idle: VmPeak stays
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE)  # fmt: skip
    status = isolation._ProcStatus(proc.pid)
    assert proc.stdout.readline() == b"r\n"
    try:
        for _ in range(3):  # re-read from the start each time (pread at offset 0)
            peak = status.kb(b"VmPeak:")
            assert peak == _status_kb(proc.pid, "VmPeak:") > 0
        assert status.kb(b"VmRSS:") > 0
        assert status.kb(b"NoSuchField:") == 0
    finally:
        proc.stdin.close()
        proc.wait()
        proc.stdout.close()
    assert status.kb(b"VmPeak:") == 0
    status.close()
    assert status.kb(b"VmPeak:") == 0
