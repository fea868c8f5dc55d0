"""The native cores' step costs: in C (bench/core_bench.c against the core libraries of
camt.native.build) and through the Python bindings (Plant.step / step_array,
ShiftController.step / step_array) on the same inputs; the difference is the binding's
overhead per call. Goals: plant step in gear <= 1 us, controller step <= 0.5 us (in C).

Skipped with a note while a core library or its header is missing (cores being ported).
"""

from __future__ import annotations

import statistics
import subprocess
import tempfile
import time
from pathlib import Path

H = 1e-4
N = 20000
REPETITIONS = 5

#: machine-readable figures of the last run(), merged into bench/results.json by bench.run
SUMMARY: dict = {}
NOTES: list[str] = []


def _c_figures() -> dict[str, list[float]]:
    from camt.native import build

    libs = {c: build.library(c) for c in ("plant", "controller")}
    with tempfile.TemporaryDirectory() as tmp:
        stage = Path(tmp)
        for name, text in build.generated_headers().items():
            (stage / name).write_text(text)
        exe = stage / "core_bench"
        includes = [stage, build.INCLUDE, *build.SOURCES.values()]
        links = []
        for lib in libs.values():
            links += [f"-L{lib.parent}", f"-l{lib.stem[3:]}", f"-Wl,-rpath,{lib.parent}"]
        source = Path(__file__).with_name("core_bench.c")
        cmd = [build.compiler(), "-std=c99", "-O2", *(f"-I{d}" for d in includes),
               str(source), "-o", str(exe), *links, "-lm"]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"core_bench.c did not compile: {proc.stderr.strip()[:400]}")
        out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    return {line.split()[0]: [float(x) for x in line.split()[1:]] for line in out.splitlines()}


def _per_call_us(fn, calls: int) -> float:
    samples = []
    for _ in range(REPETITIONS + 1):
        run = fn()
        t0 = time.perf_counter_ns()
        run()
        samples.append((time.perf_counter_ns() - t0) / 1e3 / calls)
    return statistics.median(samples[1:])


def _python_figures(plant_inputs, controller_inputs) -> dict[str, float]:
    import numpy as np

    from camt.controller import ControllerInputs, ControllerParameters, ShiftController
    from camt.plant import Plant, PlantInputs, PlantParameters, consistent_initial_state

    p = PlantParameters()
    init = consistent_initial_state(p, 1, 10.0, 200.0)
    u = PlantInputs(plant_inputs[0], int(plant_inputs[1]), plant_inputs[2], plant_inputs[3])
    ua = np.array(plant_inputs)
    cparams = ControllerParameters.from_mapping({"t_D": 0.2})
    ci = list(controller_inputs)
    ci[4], ci[7] = int(ci[4]), int(ci[7])
    cu, ca = ControllerInputs(*ci), np.array(controller_inputs)
    figures = {}

    def plant_run(method, inputs):
        def make():
            plant = Plant(p, init)
            step = getattr(plant, method)

            def run():
                for k in range(N):
                    step(k * H, H, inputs)

            return run

        return make

    def controller_run(method, inputs):
        def make():
            ctl = ShiftController(cparams)
            step = getattr(ctl, method)

            def run():
                for k in range(N):
                    step((k + 1) * H, H, inputs)

            return run

        return make

    figures["plant.step"] = _per_call_us(plant_run("step", u), N)
    if hasattr(Plant, "step_array"):
        figures["plant.step_array"] = _per_call_us(plant_run("step_array", ua), N)
    figures["controller.step"] = _per_call_us(controller_run("step", cu), N)
    if hasattr(ShiftController, "step_array"):
        figures["controller.step_array"] = _per_call_us(controller_run("step_array", ca), N)
    return figures


def run() -> list[tuple[str, float, str]]:
    SUMMARY.clear()
    NOTES.clear()
    try:
        c = _c_figures()
    except Exception as exc:  # the cores are being ported: say so, measure the rest
        NOTES.append(f"C core benchmarks skipped: {exc}")
        print(f"  note: {NOTES[-1]}")
        return []
    rows = [
        ("core (C): plant step in gear", c["plant_step_in_gear"][0] / 1e3, "us (goal <= 1)"),
        ("core (C): plant step, 1->2 upshift", c["plant_step_upshift"][0] / 1e3, "us"),
        ("core (C): controller step, driving", c["controller_step_driving"][0] / 1e3,
         "us (goal <= 0.5)"),
        ("core (C): controller step, 1->2 upshift", c["controller_step_upshift"][0] / 1e3,
         "us (goal <= 0.5)"),
    ]  # fmt: skip
    py = _python_figures(c["input_plant"], c["input_controller"])
    base = {"plant": c["plant_step_in_gear"][0] / 1e3,
            "controller": c["controller_step_driving"][0] / 1e3}  # fmt: skip
    for name, us in py.items():
        component = name.split(".")[0]
        rows.append((f"binding: {name} (same inputs as C)", us, "us/call"))
        rows.append((f"binding: {name} overhead over C", us - base[component], "us/call"))
    SUMMARY["core_us"] = {r[0]: r[1] for r in rows}
    return rows
