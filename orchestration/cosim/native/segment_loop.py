"""The master's steps between two stops in C (segment_loop.c).

:class:`SegmentLoop` runs ``camt.orchestration.cosim.master.run``'s loop over two slaves with one
foreign call per segment instead of two Python-level steps per communication step: the same
gathers, calls, copies and row writes in the same order, so that the trace is bit for bit
the Python loop's (tests/orchestration/test_segment_loop.py). It steps

* the in-process cores of the monolithic backend (``slaves.PythonPlant`` /
  ``PythonController`` on the C cores: their step calls, their blocks), and
* native FMUs (``slaves.FmuSlave`` on the C exchange helper, fmu_exchange.c: the same fmi2
  call sequence, heartbeat codes and checks as its one-call-per-step path; not a
  Python-written FMU, which calls back into Python at every step anyway).

A step whose call returns nonzero stops the C loop right after that call. For a core that
is events located in the step, a controller stage change or an error: the side's
:meth:`after` does what the slave's own step does with the code (log the events, or raise
the slave's :class:`~camt.orchestration.cosim.slaves.SlaveError`) and the rest of the step is made
in
Python. For an FMU it is a failed call, raised as the slave raises it.

Used when both slaves are of those kinds (an FMU with an absent optional output, whose
reads are scattered, is not), the controller core's sample period is the step (after its
first step), the driver is constant between stops and no call timing is asked for; the
master keeps its Python loop otherwise, or when the helper cannot be compiled (no C
compiler, ``CAMT_NO_SEGMENT_LOOP=1``).
"""

from __future__ import annotations

import ctypes
import os

import numpy as np

from camt.orchestration.cosim.native import build_helper

_c = ctypes.c_void_p
_z = ctypes.c_size_t
_d = ctypes.c_double

#: camt_loop.scheme
JACOBI, PLANT_FIRST, CONTROLLER_FIRST = 0, 1, 2
#: camt_loop.why
DONE, PLANT, CONTROLLER = 0, 1, 2


class Side(ctypes.Structure):
    """camt_side of segment_loop.c (same fields, same order)."""

    _fields_ = [
        ("push", _c), ("step", _c), ("arg", _c), ("time_offset", ctypes.c_int), ("inputs", _c),
        ("gather", _c), ("n_in", _z), ("outputs", _c), ("out_at", _z), ("n_out", _z),
    ]  # fmt: skip


class Loop(ctypes.Structure):
    """camt_loop of segment_loop.c."""

    _fields_ = [
        ("plant", Side), ("controller", Side), ("scheme", ctypes.c_int), ("t0", _d), ("h", _d),
        ("signals", _c), ("rows", _c), ("width", _z), ("k", ctypes.c_longlong),
        ("why", ctypes.c_int), ("code", ctypes.c_int),
    ]  # fmt: skip


class _CoreSide(ctypes.Structure):
    """camt_plant_side / camt_controller_side: the core's step function, model, block."""

    _fields_ = [("fn", _c), ("model", _c), ("block", _c)]


_LOADED: list = []


def library():
    """The loaded helper, or None (no C compiler, or CAMT_NO_SEGMENT_LOOP=1)."""
    if not _LOADED:
        lib = None
        if os.environ.get("CAMT_NO_SEGMENT_LOOP", "") in ("", "0"):
            lib = build_helper.load("segment_loop.c", "segment_loop")
        if lib is not None:
            lib.camt_loop_run.argtypes = (_c, ctypes.c_longlong, ctypes.c_longlong)
            lib.camt_loop_run.restype = ctypes.c_int
        _LOADED.append(lib)
    return _LOADED[0]


def _address(fn) -> int:
    return ctypes.cast(fn, _c).value


class _PlantCore:
    """The in-process plant core (slaves.PythonPlant) as a side."""

    time_offset = False

    def __init__(self, slave, lib) -> None:
        from camt.plant import _native

        self.slave, core = slave, slave._plant._core
        self.plant = slave._plant
        self.core_side = _CoreSide(
            fn=_address(_native.LIB.camt_plant_step_call),
            model=core.address,
            block=core.address + _native.OFFSET_CALL,
        )
        self.step_fn, self.push_fn = lib.camt_loop_plant_step, None
        self.arg = ctypes.addressof(self.core_side)
        self.inputs_at = self.core_side.block + 16  # the inputs follow t and h in the block
        self.outputs = self.plant.output_array

    def ready(self, h: float) -> bool:
        return True

    def after_run(self) -> None:
        self.plant._outputs = None  # its cached PlantOutputs are stale

    def after(self, code: int, t: float) -> None:
        """What the slave's step does with a nonzero code of the core's step from t."""
        from camt.orchestration.cosim import slaves

        try:
            self.plant._after(code)
        except Exception as exc:
            raise slaves.SlaveError(self.slave.name, "step", t, "error", str(exc)) from exc
        self.slave.outputs[:] = self.outputs


class _ControllerCore:
    """The in-process controller core (slaves.PythonController) as a side."""

    time_offset = True  # its sample at t + h

    def __init__(self, slave, lib) -> None:
        from camt.controller import _native

        self.slave, self.ctl = slave, slave._ctl
        model = self.ctl._model
        self.core_side = _CoreSide(fn=_address(_native.step_io), model=model.ptr,
                                   block=_native.io_of(model.ptr))  # fmt: skip
        self.step_fn, self.push_fn = lib.camt_loop_controller_step, None
        self.arg = ctypes.addressof(self.core_side)
        self.inputs_at = self.core_side.block + 16
        self.outputs = self.ctl.output_array

    def ready(self, h: float) -> bool:
        """Stepped with this sample period (its first step, which may warn of a new period,
        is the Python loop's)."""
        return self.ctl._h == h

    def after_run(self) -> None:
        pass

    def after(self, code: int, t: float) -> None:
        from camt.orchestration.cosim import slaves

        try:
            self.ctl._after(code)
        except Exception as exc:
            raise slaves.SlaveError(self.slave.name, "step", t, "error", str(exc)) from exc
        self.slave.outputs[:] = self.outputs


class _Fmu:
    """An FMU (slaves.FmuSlave on the C exchange helper) as a side: push = the helper's
    setReal/setInteger, step = its doStep + reads, which write the master's signal vector."""

    time_offset = False

    def __init__(self, slave, lib) -> None:
        from camt.orchestration.cosim.native import library as exchange_library

        ex = exchange_library()
        self.slave, ctx = slave, slave._exchange[0]
        self.step_fn, self.push_fn = ex.camt_exchange_step_read, ex.camt_exchange_push
        self.arg = ctypes.addressof(ctx)
        self.inputs_at = ctx.inputs
        self.outputs = np.zeros(0)  # the reads write the signal vector

    def ready(self, h: float) -> bool:
        return True

    def after_run(self) -> None:
        pass

    def after(self, code: int, t: float) -> None:
        """A failed call: the slave's own error (every nonzero code of the helper is one)."""
        self.slave._exchange_failed(code, t)
        raise RuntimeError(f"{self.slave.name}: exchange code {code} at t = {t}")  # unreachable


def _side(slave, lib):
    """The side adapter of a slave, or None when the C loop cannot step it."""
    from camt.orchestration.cosim import slaves

    if type(slave) is slaves.PythonPlant and slave._step_array is not None:
        return _PlantCore(slave, lib)
    if type(slave) is slaves.PythonController and slave._step_array is not None:
        return _ControllerCore(slave, lib)
    if (
        type(slave) is slaves.FmuSlave
        # a Python-written FMU calls back into Python at every step anyway; its crashes
        # (the fault-injection FMU) stay reported with the slave's own step on the stack
        and not slaves._is_python_fmu(slave.md)
        and getattr(slave, "_exchange", None) is not None
        and getattr(slave, "_exchange_failed", None) is not None
        and slave._read is slave.outputs  # no absent output to scatter
        and slave.inputs.ctypes.data == slave._exchange[0].inputs
    ):
        return _Fmu(slave, lib)
    return None


class SegmentLoop:
    """The C loop over one run's two slaves (see the module doc).

    `plant`, `controller`: the master's side adapters (initialized slaves, outputs bound to
    `signals`); `gather_p`, `gather_c`: each one's input sources in the signal vector;
    `plant_at`, `controller_at`: where each one's outputs start in it; `rows`: the run's
    trace rows (C-contiguous float64, `signals.size` wide).
    """

    def __init__(self, lib, plant, controller, scheme: int, t0: float, h: float,
                 signals: np.ndarray, rows: np.ndarray, gather_p, gather_c, plant_at: int,
                 controller_at: int) -> None:  # fmt: skip
        self._lib, self._sides = lib, (plant, controller)
        self._scheme, self._t0, self._h = scheme, t0, h
        self._signals, self._rows = signals, rows
        self.k = 0  # the step being made (the failing one after an exception)
        self._gathers = (np.ascontiguousarray(gather_p, dtype=np.int64),
                         np.ascontiguousarray(gather_c, dtype=np.int64))  # fmt: skip
        for adapter in self._sides:
            if adapter.slave.inputs.ctypes.data != adapter.inputs_at:
                raise ValueError(f"{adapter.slave.name}: its inputs are not where it steps from")
        loop = self._loop = Loop(
            scheme=scheme, t0=t0, h=h, signals=signals.ctypes.data, rows=rows.ctypes.data,
            width=signals.size,
        )  # fmt: skip
        for side, adapter, gather, at in ((loop.plant, plant, self._gathers[0], plant_at),
                                          (loop.controller, controller, self._gathers[1],
                                           controller_at)):  # fmt: skip
            side.push = None if adapter.push_fn is None else _address(adapter.push_fn)
            side.step, side.arg = _address(adapter.step_fn), adapter.arg
            side.time_offset = int(adapter.time_offset)
            side.inputs, side.gather, side.n_in = adapter.inputs_at, gather.ctypes.data, gather.size
            side.outputs, side.out_at = adapter.outputs.ctypes.data, at
            side.n_out = adapter.outputs.size
        self._ref = ctypes.c_void_p(ctypes.addressof(loop))

    def ready(self) -> bool:
        """Whether the C loop can take the next step (see the adapters' ready)."""
        return all(side.ready(self._h) for side in self._sides)

    def segment(self, k: int, stop: int) -> int:
        """Steps k .. stop − 1 in C, a stopped step finished in Python; returns stop. On a
        slave failure :attr:`k` is the step that failed (the exception propagates)."""
        while k < stop:
            k, why, code = self.run(k, stop)
            self.k = k
            if why == DONE:
                break
            self._finish(k, why, code)
            k += 1
        return k

    def run(self, k0: int, k1: int) -> tuple[int, int, int]:
        """Steps k0 .. k1 − 1: (the step where it stopped, DONE/PLANT/CONTROLLER, code)."""
        self._lib.camt_loop_run(self._ref, k0, k1)
        for side in self._sides:
            side.after_run()
        loop = self._loop
        return loop.k, loop.why, loop.code

    def _finish(self, k: int, why: int, code: int) -> None:
        """The rest of step k after one side's call returned `code` (the C loop's order)."""
        t, h = self._t0 + k * self._h, self._h
        plant, controller = (side.slave for side in self._sides)
        scheme = self._scheme
        self._sides[why - 1].after(code, t)  # an FMU's raises
        if why == PLANT:
            if scheme == JACOBI:  # the controller's inputs were gathered before the plant
                controller.step(t, h)
            elif scheme == PLANT_FIRST:
                self._signals.take(self._gathers[1], None, controller.inputs, "clip")
                controller.advance(t, h)
        elif scheme == CONTROLLER_FIRST:
            self._signals.take(self._gathers[0], None, plant.inputs, "clip")
            plant.advance(t, h)
        row = self._rows[k + 1]
        row[1:] = self._signals[1:]
        row[0] = self._t0 + (k + 1) * h  # last: a row with a time is complete


def for_run(plant, controller, scheme: int, t0: float, h: float, signals, rows, gather_p,
            gather_c, plant_at: int, controller_at: int) -> SegmentLoop | None:  # fmt: skip
    """A :class:`SegmentLoop` for these slaves, or None when the C loop does not apply (a
    slave it cannot step, or no helper library)."""
    if not (rows.flags.c_contiguous and rows.dtype == np.float64 and signals.flags.c_contiguous):
        return None
    lib = library()
    if lib is None:
        return None
    sides = _side(plant, lib), _side(controller, lib)
    if None in sides:
        return None
    try:
        return SegmentLoop(lib, *sides, scheme, t0, h, signals, rows, gather_p, gather_c,
                           plant_at, controller_at)  # fmt: skip
    except ValueError:
        return None
