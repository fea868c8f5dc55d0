"""Two trivial pythonfmu FMUs with the plant's and the controller's ports: the floor.

Their `do_step` does nothing, so driving them with the project's master measures what the
FMI boundary and the master cost for the same number of exchanged signals. Built from the
port declarations with the project's slave support (safe-step checks included, as in the
real FMUs).

    python -m bench.floor_fmus OUT_DIR
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

TEMPLATE = '''"""Floor FMU: the {role}'s ports, a do_step that does nothing."""

from collections import namedtuple

from {support} import SafeSlave

Port = namedtuple("Port", "name causality type unit description start depends_on variability")
PORTS = tuple(Port(*p) for p in {ports!r})


class {model}(SafeSlave):
    description = "floor benchmark: the {role}'s ports, no model"
    PORTS = PORTS

    def _create(self, start_time):
        pass

    def _step(self, t, h):
        pass

    def _component_state(self):
        return {{}}

    def _restore_component_state(self, state):
        pass
'''


def build(out: Path) -> dict[str, Path]:
    from pythonfmu.builder import FmuBuilder

    from controller.ports import PORTS as CONTROLLER
    from plant.ports import PORTS as PLANT

    out.mkdir(parents=True, exist_ok=True)
    built = {}
    for role, model, ports in (
        ("plant", "FloorPlant", PLANT),
        ("controller", "FloorController", CONTROLLER),
    ):
        rows = [(p.name, p.causality, p.type, p.unit, p.description, p.start, (), p.variability)
                for p in ports if p.causality != "parameter"]  # fmt: skip
        with tempfile.TemporaryDirectory() as tmp:
            stage = Path(tmp)
            support = f"{model}_support"
            shutil.copy2(ROOT / "fmus" / "slave_support.py", stage / f"{support}.py")
            script = stage / f"{model.lower()}.py"
            script.write_text(TEMPLATE.format(role=role, support=support, ports=rows, model=model))
            built[role] = Path(
                FmuBuilder.build_FMU(script, dest=out, project_files=[stage / f"{support}.py"])
            )
    return built


if __name__ == "__main__":
    for role, path in build(Path(sys.argv[1])).items():
        print(role, path)
