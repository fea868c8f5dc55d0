"""The C helper of FmuSlave's hot path (fmu_exchange.c): one foreign call per FMU step.

``library()`` compiles ``fmu_exchange.c`` at first use (:mod:`.build_helper`: the flags of the
native cores, ``build/native/exchange-<hash>/``). It returns None when no C compiler is
available (or the helper does not compile, or CAMT_NO_EXCHANGE=1 is set): FmuSlave then keeps
its pure-ctypes path.
"""

from __future__ import annotations

import ctypes
import os

from camt.orchestration.cosim.native import build_helper

#: ExchangeContext.status holds the failing status; the functions return which call failed
EX_OK, EX_SET_REAL, EX_SET_INT, EX_DO_STEP, EX_GET_REAL, EX_GET_INT, EX_NONFINITE, EX_FLAGS = range(
    8
)  # EX_FLAGS: an FMI 3 doStep that asked to terminate or returned early

_c = ctypes.c_void_p
_z = ctypes.c_size_t
_d = ctypes.c_double


class ExchangeContext(ctypes.Structure):
    """camt_exchange_ctx of fmu_exchange.c (same fields, same order)."""

    _fields_ = [
        ("comp", _c), ("set_real", _c), ("set_int", _c), ("do_step", _c), ("get_real", _c),
        ("get_int", _c), ("hb", _c), ("t_slot", _z),
        ("c_set_real", _d), ("c_set_int", _d), ("c_do_step", _d), ("c_get_real", _d),
        ("c_get_int", _d),
        ("n_in_real", _z), ("n_in_int", _z), ("n_out_real", _z), ("n_out_int", _z),
        ("n_out", _z),
        ("vr_in_real", _c), ("vr_in_int", _c), ("vr_out_real", _c), ("vr_out_int", _c),
        ("inputs", _c), ("in_int", _c), ("outputs", _c), ("out_int", _c),
        ("out_int_positions", _c), ("last_ints", _c),
        ("have_last", ctypes.c_int), ("status", ctypes.c_int),
        # FMI 3: the addresses are fmi3 functions; doStep's flags and lastSuccessfulTime
        ("fmi3", ctypes.c_int), ("flags", ctypes.c_int), ("last_time", _d),
    ]  # fmt: skip


_LOADED: list = []  # [the loaded library or None], once per process


def library():
    """The loaded helper (a ctypes.CDLL with argtypes set), or None: see the module doc."""
    if not _LOADED:
        lib = None
        if os.environ.get("CAMT_NO_EXCHANGE", "") in ("", "0"):
            lib = build_helper.load("fmu_exchange.c", "exchange")
        if lib is not None:
            lib.camt_exchange_push.argtypes = (ctypes.c_void_p,)
            for fn in (lib.camt_exchange_step_read, lib.camt_exchange_push_step_read):
                fn.argtypes = (ctypes.c_void_p, ctypes.c_double, ctypes.c_double)
            for fn in (lib.camt_exchange_push, lib.camt_exchange_step_read,
                       lib.camt_exchange_push_step_read):  # fmt: skip
                fn.restype = ctypes.c_int
        _LOADED.append(lib)
    return _LOADED[0]
