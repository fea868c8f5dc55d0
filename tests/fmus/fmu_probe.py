"""Run a packed FMU through fmpy's FMU2Slave — executed in a fresh process by the FMU tests.

    python fmu_probe.py SPEC.json  → prints one JSON document on stdout

SPEC: {"fmu": path, "h": step, "steps": n, "parameters": {name: value},
       "inputs": [[{name: value}, ...] one dict per step (or one dict for all steps)],
       "outputs": [names], "instances": 1|2, "save_restore_at": k or null, "reset": bool}

It imports fmpy only — never the project's sources — and reports which project modules
ended up in sys.modules, so that a test can prove the FMU ran its own packed copy.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from ctypes import byref

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.logging import addLoggerProxy

LOGS: list[dict] = []


def _log(_env, instance, status, category, message):
    LOGS.append(
        {
            "instance": instance.decode(),
            "status": status,
            "category": category.decode() if category else "",
            "message": message.decode(errors="replace"),
        }
    )


_LOGGER = fmi2CallbackLoggerTYPE(_log)


def _open(md, unzipdir, name):
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipdir,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _LOGGER
    # the FMUs pass their log text as the argument of a "%s" format (printf-safe): fmpy's
    # native proxy formats it before the Python logger sees it
    addLoggerProxy(byref(callbacks))
    fmu.instantiate(callbacks=callbacks, loggingOn=True)
    return fmu


def _status(call, *args, **kwargs):
    """The FMI status of a call (fmpy raises for Error and worse)."""
    try:
        status = call(*args, **kwargs)
        return 0 if status is None else status
    except FMICallException as exc:
        return exc.status


def _do_step(fmu, t, h):
    return _status(fmu.doStep, currentCommunicationPoint=t, communicationStepSize=h)


def _setters(md):
    vars_ = {v.name: v for v in md.modelVariables}

    def set_values(fmu, values):
        reals = [(vars_[k].valueReference, float(v)) for k, v in values.items()
                 if vars_[k].type == "Real"]  # fmt: skip
        ints = [(vars_[k].valueReference, int(v)) for k, v in values.items()
                if vars_[k].type == "Integer"]  # fmt: skip
        if reals:
            fmu.setReal([r for r, _ in reals], [v for _, v in reals])
        if ints:
            fmu.setInteger([r for r, _ in ints], [v for _, v in ints])

    def get_values(fmu, names):
        reals = [n for n in names if vars_[n].type == "Real"]
        ints = [n for n in names if vars_[n].type == "Integer"]
        out = dict(zip(reals, fmu.getReal([vars_[n].valueReference for n in reals]), strict=True))
        if ints:
            values = fmu.getInteger([vars_[n].valueReference for n in ints])
            out.update(zip(ints, values, strict=True))
        return {n: out[n] for n in names}

    return set_values, get_values


def run(spec):
    md = read_model_description(spec["fmu"])
    unzipdir = extract(spec["fmu"])
    set_values, get_values = _setters(md)
    h, steps = spec["h"], spec["steps"]
    inputs = spec["inputs"]
    instances = [_open(md, unzipdir, f"inst{k}") for k in range(spec.get("instances", 1))]
    traces = []
    init_statuses = []
    for idx, fmu in enumerate(instances):
        fmu.setupExperiment(startTime=0.0, stopTime=spec.get("stop_time", h * steps + 1.0))
        fmu.enterInitializationMode()
        set_values(fmu, spec.get("parameters", {}))
        if idx == 1 and spec.get("second_parameters"):
            set_values(fmu, spec["second_parameters"])
        init_statuses.append(_status(fmu.exitInitializationMode))
        traces.append([])
    statuses = []
    saved = None
    calls = []
    for call in spec.get("calls", []):  # explicit (t, h, inputs) calls on instance 0
        set_values(instances[0], call.get("inputs", {}))
        status = _do_step(instances[0], call["t"], call["h"])
        calls.append({"status": status, **get_values(instances[0], spec["outputs"])})
    for k in range(steps):
        u = inputs[k] if isinstance(inputs, list) else inputs
        for idx, fmu in enumerate(instances):
            set_values(fmu, u)
            status = _do_step(fmu, k * h, h)
            statuses.append(status)
            traces[idx].append(get_values(fmu, spec["outputs"]))
        if spec.get("save_restore_at") == k:
            saved = instances[0].getFMUstate()
    result = {"traces": traces, "statuses": sorted(set(statuses)), "calls": calls,
              "init_statuses": init_statuses}  # fmt: skip
    if saved is not None:
        k0 = spec["save_restore_at"]
        fmu = instances[0]
        fmu.setFMUstate(saved)
        replay = []
        for k in range(k0 + 1, steps):
            u = inputs[k] if isinstance(inputs, list) else inputs
            set_values(fmu, u)
            fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
            replay.append(get_values(fmu, spec["outputs"]))
        result["replay"] = replay
        blob = fmu.serializeFMUstate(saved)
        result["serialized_bytes"] = len(blob)
        # the blob into a fresh instance of the same FMU, which replays the same steps
        other = _open(md, unzipdir, "deserialized")
        state = other.deSerializeFMUstate(blob)
        other.setFMUstate(state)
        again = []
        for k in range(k0 + 1, steps):
            u = inputs[k] if isinstance(inputs, list) else inputs
            set_values(other, u)
            other.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
            again.append(get_values(other, spec["outputs"]))
        result["replay_deserialized"] = again
        result["reserialized_equal"] = bytes(other.serializeFMUstate(state)) == bytes(blob)
        other.freeFMUstate(state)
        other.terminate()
        other.freeInstance()
    if spec.get("reset"):
        fmu = instances[0]
        fmu.reset()
        fmu.setupExperiment(startTime=0.0, stopTime=spec.get("stop_time", h * steps + 1.0))
        fmu.enterInitializationMode()
        set_values(fmu, spec.get("parameters", {}))
        fmu.exitInitializationMode()
        again = []
        for k in range(steps):
            u = inputs[k] if isinstance(inputs, list) else inputs
            set_values(fmu, u)
            fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
            again.append(get_values(fmu, spec["outputs"]))
        result["after_reset"] = again
    for fmu in instances:
        _status(fmu.terminate)  # refused (fmi2Error) after an error: the instance is freed
        fmu.freeInstance()
    shutil.rmtree(unzipdir, ignore_errors=True)
    result["logs"] = LOGS
    result["project_modules"] = sorted(
        m
        for m in sys.modules
        if m.split(".")[0] in ("plant", "controller", "orchestration", "fmus")
    )
    return result


if __name__ == "__main__":
    with open(sys.argv[1]) as f:
        spec = json.load(f)
    print(json.dumps(run(spec)), flush=True)
    # Leave without the interpreter's teardown, as every host of this project does
    # (camt.orchestration.cosim.slaves.exit_process): pythonfmu binaries sporadically corrupt the
    # heap
    # while an interpreter finalizes, after all work is done ("corrupted double-linked list",
    # SIGABRT: 2 of the probes of one fresh-clone test run, 0 of 105 repeated probes). A crash
    # before the result is printed still fails the test.
    sys.stderr.flush()
    os._exit(0)
