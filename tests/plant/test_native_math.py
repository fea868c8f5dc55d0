"""The C plant math (src/plant/native/plant_math.c, initial_state.c) against its oracles.

* ``camt_expm`` against scipy.linalg.expm (whose algorithm it ports): the same Padé degree
  and scaling (scipy's own ``pick_pade_structure``), and the result to 1e-13 in the 1-norm,
  on random matrices of every Padé degree and on the plant's F·τ and Van Loan blocks.
* Everything else against the pure-Python implementation of commit 46c2e2d, pinned in
  ``data/native_math_golden.json`` (``data/make_native_math_golden.py`` writes it): scalars,
  road load, driveline torques, the mode matrices, flow matrices, z(τ) and every flow
  integral of the step matrices, consistent initial states and the error messages.
* When that checkout is present (``/work/ref-python``, or ``$CAMT_REF_PYTHON``), the complete
  A, B, Φ(τ) and W_k(τ) of every mode are also compared with it directly (in a subprocess).

Relative errors are scale-aware: a value is compared with the largest magnitude of its kind
(the speeds of a state, one flow over the steps of a mode, one matrix).

τ = 0.02 (200 communication steps in one) needs Padé 13 with 4 squarings of Van Loan blocks
whose Q_k part is large (tyre damping): there scipy itself is only accurate to ~3e-13 in the
1-norm (~1e-12 for a flow integral) against an 80-bit long-double reference, and C and scipy
(OpenBLAS sums in another order) differ by as much. Those cases get LONG_TAU_RTOL, and the
test shows the C error against the 80-bit reference is of the size of scipy's own.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from scipy.linalg._matfuncs_expm import pick_pade_structure

from camt.native import build, codegen

HERE = Path(__file__).resolve().parent
GOLDEN = json.loads((HERE / "data" / "native_math_golden.json").read_text())
REF = Path(os.environ.get("CAMT_REF_PYTHON", "/work/ref-python"))

N_STATES, N_INPUTS = 14, 4
N_AUG = N_STATES + N_INPUTS + 1
N_FLOW_ROWS = 11
CAMT_FLOW_TYRE_DAMPING = 5
RTOL = 1e-12
EXPM_RTOL = 1e-13
LONG_TAU = 0.02
LONG_TAU_RTOL = 5e-12  # flows at τ = 0.02: scipy's own error there is ~1e-12 (docstring)
LONG_TAU_EXPM_RTOL = 2e-12  # scipy vs an 80-bit reference: up to ~3e-13 (docstring)

D = ctypes.c_double
PD = ctypes.POINTER(D)
Params = codegen.ctypes_param_struct("plant")


class ModeModel(ctypes.Structure):
    _fields_ = [("closed", ctypes.c_int), ("gear", ctypes.c_int), ("ratio", D),
                ("F", D * (N_AUG * N_AUG)), ("Q", D * (N_FLOW_ROWS * N_AUG * N_AUG))]  # fmt: skip


class StepMatrices(ctypes.Structure):
    _fields_ = [("tau", D), ("combined", D * ((1 + N_FLOW_ROWS) * N_AUG * N_AUG))]


class Sleeve(ctypes.Structure):
    _fields_ = [("position", D), ("velocity", D), ("side", ctypes.c_int),
                ("cone_locked", ctypes.c_int), ("meshed", ctypes.c_int)]  # fmt: skip


class Initial(ctypes.Structure):
    _fields_ = [("x", D * N_STATES), ("sleeve", Sleeve), ("motor_voltage", D),
                ("road_grade", D)]  # fmt: skip


def _load():
    lib = ctypes.CDLL(str(build.library("plant", files=("plant_math.c", "initial_state.c"))))
    P = ctypes.POINTER(Params)
    sig = {
        "camt_total_ratio": (D, [P, ctypes.c_int]),
        "camt_cone_torque_dynamic": (D, [P, D]),
        "camt_cone_torque_static": (D, [P, D]),
        "camt_J5": (D, [P]),
        "camt_J7": (D, [P]),
        "camt_grade_torque": (D, [P, D]),
        "camt_resistance_torque": (D, [P, D, D]),
        "camt_resistance_torque_slope": (D, [P, D, D]),
        "camt_element_torques": (None, [P, PD, PD]),
        "camt_derivatives": (None, [P, PD, D, D, D, ctypes.c_int, D, PD]),
        "camt_coupling_torque": (D, [P, PD, D]),
        "camt_coupling_row": (None, [P, D, PD]),
        "camt_linear_model": (None, [P, ctypes.c_int, D, PD, PD]),
        "camt_lock_momentum": (None, [P, PD, D, PD, PD]),
        "camt_flow_matrices": (None, [P, D, PD]),
        "camt_stored_energy": (None, [P, PD, PD, PD, PD]),
        "camt_expm": (None, [ctypes.c_int, PD, PD]),
        "camt_expm_pade_structure": (None, [ctypes.c_int, PD, ctypes.POINTER(ctypes.c_int),
                                            ctypes.POINTER(ctypes.c_int)]),
        "camt_mode_model": (None, [P, ctypes.c_int, ctypes.c_int, ctypes.POINTER(ModeModel)]),
        "camt_mode_transition": (None, [ctypes.POINTER(ModeModel), D, PD]),
        "camt_step_matrices": (None, [ctypes.POINTER(ModeModel), D,
                                      ctypes.POINTER(StepMatrices), ctypes.c_void_p]),
        "camt_van_loan_work_size": (ctypes.c_size_t, []),
        "camt_advance_with_flows": (None, [ctypes.POINTER(StepMatrices), PD, PD, PD]),
        "camt_consistent_initial_state": (ctypes.c_int, [P, ctypes.c_int, D, ctypes.c_int, D, D,
                                                         ctypes.c_int, D, ctypes.POINTER(Initial),
                                                         ctypes.c_char_p]),
        "camt_format_double": (None, [ctypes.c_char_p, ctypes.c_size_t, D]),
    }  # fmt: skip
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args
    return lib


LIB = _load()
VAN_LOAN_WORK = ctypes.create_string_buffer(LIB.camt_van_loan_work_size())


def params_struct(values: dict) -> Params:
    s = Params()
    for f in codegen.param_fields("plant"):
        # parameters added after the reference was recorded (the force engagement model's)
        # take their defaults: the reference's math does not use them
        v = values.get(f.name, f.default)
        if f.kind == "tuple":
            setattr(s, f"n_{f.name}", len(v))
            for k, r in enumerate(v):
                getattr(s, f.name)[k] = float(r)
        elif f.kind == "bool":
            setattr(s, f.name, int(v))
        else:
            setattr(s, f.name, float(v))
    return s


def arr(values) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=float)


def ptr(a: np.ndarray):
    return a.ctypes.data_as(PD)


def rel_err(c, p, scale=None) -> float:
    """max |c − p| / max |p| (or / scale); 0 when both vanish."""
    c, p = np.asarray(c, float), np.asarray(p, float)
    s = np.max(np.abs(p)) if scale is None else scale
    d = np.max(np.abs(c - p)) if c.size else 0.0
    return 0.0 if d == 0.0 else d / s


# a state's entries by kind: current, speeds, twists, position, then each input, the slope
KINDS = ([0], list(range(1, 8)), list(range(8, 13)), [13], [14], [15], [16], [17], [18])


def rel_err_z(c, p) -> float:
    c, p = np.asarray(c), np.asarray(p)
    return max(rel_err(c[k], p[k]) for k in KINDS if k[0] < len(p))


def dense(sparse, shape) -> np.ndarray:
    a = np.zeros(shape)
    for *ij, v in sparse:
        a[tuple(ij)] = v
    return a


SETS = sorted(GOLDEN["sets"])


@pytest.fixture(scope="module", params=SETS)
def case(request):
    s = GOLDEN["sets"][request.param]
    return request.param, s, params_struct(s["params"])


# ------------------------------------------------------------------ scalars, road, driveline


def test_scalars(case):
    _, s, p = case
    for g, ratio in enumerate(s["total_ratio"], start=1):
        assert rel_err(LIB.camt_total_ratio(p, g), ratio) <= 1e-15
    for force, dyn, static in s["cone"]:
        assert rel_err(LIB.camt_cone_torque_dynamic(p, force), dyn, abs(dyn) or 1.0) <= 1e-15
        assert rel_err(LIB.camt_cone_torque_static(p, force), static, abs(static) or 1) <= 1e-15
    assert LIB.camt_J5(p) == s["J5_J7"][0] and LIB.camt_J7(p) == s["J5_J7"][1]


def test_road_load(case):
    _, s, p = case
    for v, grade, t_grade, t_res, slope in s["road"]:
        assert rel_err(LIB.camt_grade_torque(p, grade), t_grade, abs(t_grade) or 1.0) <= 1e-15
        assert rel_err(LIB.camt_resistance_torque(p, v, grade), t_res, abs(t_res) or 1) <= 1e-15
        assert rel_err(LIB.camt_resistance_torque_slope(p, v, grade), slope) <= 1e-15


def test_driveline_and_energy(case):
    _, s, p = case
    ratios = [0.0, *s["total_ratio"]]
    for st in s["states"]:
        x = arr(st["x"])
        out = arr(np.zeros(5))
        LIB.camt_element_torques(p, ptr(x), ptr(out))
        assert rel_err(out, st["element_torques"]) <= RTOL
        for r, lam, (w3, loss) in zip(ratios, st["coupling_torque"], st["lock_momentum"],
                                      strict=True):  # fmt: skip
            assert rel_err(LIB.camt_coupling_torque(p, ptr(x), r), lam, abs(lam)) <= RTOL
            a, b = D(), D()
            LIB.camt_lock_momentum(p, ptr(x), r, ctypes.byref(a), ctypes.byref(b))
            assert rel_err(a.value, w3, abs(w3)) <= RTOL
            assert rel_err(b.value, loss, abs(loss)) <= RTOL
        k, e, m = D(), D(), D()
        LIB.camt_stored_energy(p, ptr(x), ctypes.byref(k), ctypes.byref(e), ctypes.byref(m))
        assert rel_err([k.value, e.value, m.value], st["stored_energy"]) <= RTOL
    for r, row in zip(ratios, s["coupling_rows"], strict=True):
        out = arr(np.zeros(N_AUG))
        LIB.camt_coupling_row(p, r, ptr(out))
        assert rel_err(out, row) <= 1e-15


def test_mode_matrices(case):
    """F of every mode, built by C from the linear model, equals Python's; Q_k likewise."""
    _, s, p = case
    for mode in s["modes"]:
        m = ModeModel()
        LIB.camt_mode_model(p, int(mode["closed"]), mode["gear"], ctypes.byref(m))
        assert m.ratio == mode["ratio"]
        F = np.ctypeslib.as_array(m.F).reshape(N_AUG, N_AUG)
        ref = dense(mode["F"], (N_AUG, N_AUG))
        assert np.array_equal(F != 0.0, ref != 0.0)
        assert np.all(np.abs(F - ref) <= 4e-16 * np.abs(ref))
    for g, flows in enumerate(s["flows"]):
        ratio = 0.0 if g == 0 else s["total_ratio"][g - 1]
        Q = np.zeros((N_FLOW_ROWS, N_AUG, N_AUG))
        LIB.camt_flow_matrices(p, ratio, ptr(Q))
        for k, q in enumerate(flows):
            ref = dense(q, (N_AUG, N_AUG))
            assert np.array_equal(Q[k] != 0.0, ref != 0.0), (g, k)
            assert rel_err(Q[k], ref) <= 1e-15, (g, k)


def step_matrices(m: ModeModel, tau: float) -> StepMatrices:
    out = StepMatrices()
    LIB.camt_step_matrices(ctypes.byref(m), tau, ctypes.byref(out), VAN_LOAN_WORK)
    return out


def advance(sm: StepMatrices, z) -> tuple[np.ndarray, np.ndarray]:
    z = arr(z)
    z_out, flows = np.zeros(N_AUG), np.zeros(N_FLOW_ROWS)
    LIB.camt_advance_with_flows(ctypes.byref(sm), ptr(z), ptr(z_out), ptr(flows))
    return z_out, flows


def long_double_flows(m: ModeModel, tau: float, z) -> np.ndarray:
    """zᵀW_k z from an 80-bit Van Loan exponential of each flow (expm_long_double)."""
    F = np.ctypeslib.as_array(m.F).reshape(N_AUG, N_AUG).astype(np.longdouble)
    Q = np.ctypeslib.as_array(m.Q).reshape(N_FLOW_ROWS, N_AUG, N_AUG).astype(np.longdouble)
    z = np.asarray(z, dtype=np.longdouble)
    flows = np.zeros(N_FLOW_ROWS, dtype=np.longdouble)
    for k in range(N_FLOW_ROWS):
        E = expm_long_double(np.block([[-F.T * tau, Q[k] * tau], [np.zeros_like(F), F * tau]]))
        W = E[N_AUG:, N_AUG:].T @ E[:N_AUG, N_AUG:]
        flows[k] = z @ (0.5 * (W + W.T)) @ z
    return flows


def test_step_matrices_advance_and_flows(case):
    """z(τ) and every flow integral zᵀW_k z of Python's StepMatrices, every mode and τ.

    At τ = LONG_TAU the flows are held to an 80-bit reference instead: there scipy's own
    error (~1e-11 on a flow of an open mode) is larger than the C core's (the eleven Van
    Loan exponentials share their diagonal blocks, plant_math.c), and the C result is also
    shown to be no further from scipy than scipy is from the reference."""
    _, s, p = case
    for mode in s["modes"]:
        m = ModeModel()
        LIB.camt_mode_model(p, int(mode["closed"]), mode["gear"], ctypes.byref(m))
        cache = {}
        flows_c, flows_p, flows_ld, long_tau = [], [], [], []
        for st in mode["steps"]:
            sm = cache.get(st["tau"]) or cache.setdefault(st["tau"], step_matrices(m, st["tau"]))
            assert sm.tau == st["tau"]
            z_out, flows = advance(sm, st["z"])
            assert rel_err_z(z_out, st["z_out"]) <= RTOL, (mode["closed"], mode["gear"], st["tau"])
            flows_c.append(flows)
            flows_p.append(st["flows"])
            long_tau.append(st["tau"] == LONG_TAU)
            ld = long_tau[-1] and np.finfo(np.longdouble).eps < 1e-18
            flows_ld.append(long_double_flows(m, st["tau"], st["z"]) if ld else np.full(
                N_FLOW_ROWS, np.nan))  # fmt: skip
            no_flows = np.zeros(N_AUG)
            LIB.camt_advance_with_flows(ctypes.byref(sm), ptr(arr(st["z"])), ptr(no_flows), None)
            assert np.array_equal(no_flows, z_out)
        flows_c, flows_p, long_tau = np.array(flows_c), np.array(flows_p), np.array(long_tau)
        flows_ld = np.array(flows_ld)
        for k in range(N_FLOW_ROWS):  # each flow on the scale of its largest value in this mode
            where = (mode["closed"], mode["gear"], k)
            c, r = flows_c[~long_tau, k], flows_p[~long_tau, k]
            scale = np.max(np.abs(r)) if r.size else 0.0
            if scale == 0.0:
                assert np.all(c == 0.0)
            else:
                assert rel_err(c, r, scale) <= RTOL, where
            c, r, ld = flows_c[long_tau, k], flows_p[long_tau, k], flows_ld[long_tau, k]
            scale = np.max(np.abs(r)) if r.size else 0.0
            if scale == 0.0:
                assert np.all(c == 0.0)
            elif np.all(np.isfinite(ld)):
                err_c = float(np.max(np.abs(c - ld)) / scale)
                err_scipy = float(np.max(np.abs(r - ld)) / scale)
                assert err_c <= LONG_TAU_RTOL, where
                assert rel_err(c, r, scale) <= err_scipy + LONG_TAU_RTOL, where
            else:  # long double is double here: against scipy
                assert rel_err(c, r, scale) <= 2 * LONG_TAU_RTOL, where


# ------------------------------------------------------------------ expm


def c_expm(A: np.ndarray) -> np.ndarray:
    A = arr(A)
    out = np.empty_like(A)
    LIB.camt_expm(A.shape[0], ptr(A), ptr(out))
    return out


def c_pade(A: np.ndarray) -> tuple[int, int]:
    A = arr(A)
    m, s = ctypes.c_int(), ctypes.c_int()
    LIB.camt_expm_pade_structure(A.shape[0], ptr(A), ctypes.byref(m), ctypes.byref(s))
    return m.value, s.value


def scipy_pade(A: np.ndarray) -> tuple[int, int]:
    Am = np.empty((5, *A.shape))
    Am[0] = A
    return pick_pade_structure(Am)


def norm1_err(c, e) -> float:
    return np.linalg.norm(c - e, 1) / np.linalg.norm(e, 1)


def check_expm(A, rtol=EXPM_RTOL):
    if A.shape[0] > 1 and np.any(A - np.diag(np.diag(A))):
        assert c_pade(A) == scipy_pade(A)
    err = norm1_err(c_expm(A), scipy.linalg.expm(A))
    assert err <= rtol, err
    return err


def expm_long_double(A: np.ndarray) -> np.ndarray:
    """Taylor degree 40 at 1-norm <= 1/4, then squaring, in numpy's long double."""
    A = A.astype(np.longdouble)
    s = max(0, math.ceil(math.log2(float(np.max(np.sum(np.abs(A), axis=0))) / 0.25)))
    X = A / np.longdouble(2) ** s
    E = term = np.eye(len(A), dtype=np.longdouble)
    for k in range(1, 40):
        term = term @ X / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


def test_expm_random_every_pade_degree():
    rng = np.random.default_rng(20240601)
    degrees = set()
    for n in (2, 3, 5, 12, 19, 38):
        for norm in (1e-9, 1e-3, 0.01, 0.2, 0.5, 0.9, 1.5, 2.0, 4.0, 8.0, 30.0):
            for _ in range(3):
                A = rng.standard_normal((n, n))
                A *= norm / np.linalg.norm(A, 1)
                check_expm(A)
                degrees.add(c_pade(A))
    assert {m for m, _ in degrees} == {3, 5, 7, 9, 13}
    assert max(s for _, s in degrees) >= 3


def test_expm_special_structure():
    rng = np.random.default_rng(7)
    check_expm(np.array([[0.3]]))
    check_expm(np.diag(rng.standard_normal(6)))  # diagonal: exp of the diagonal
    for tri in (np.triu, np.tril):  # triangular: Code Fragment 2.1 when squaring
        for norm in (0.1, 3.0, 40.0):
            A = tri(rng.standard_normal((7, 7)))
            A *= norm / np.linalg.norm(A, 1)
            check_expm(A)
    check_expm(np.array([[0.0, 1.0], [0.0, 0.0]]))  # nilpotent: |A|^k = 0
    check_expm(np.zeros((4, 4)))


def test_expm_plant_matrices():
    """F·τ and every Van Loan block [[−Fᵀ, Q_k], [0, F]]·τ of the default modes, every τ."""
    p = params_struct(GOLDEN["sets"]["default"]["params"])
    n = N_AUG
    for closed, gear in [(False, g) for g in range(5)] + [(True, g) for g in range(1, 5)]:
        m = ModeModel()
        LIB.camt_mode_model(p, int(closed), gear, ctypes.byref(m))
        F = np.ctypeslib.as_array(m.F).reshape(n, n).copy()
        Q = np.ctypeslib.as_array(m.Q).reshape(N_FLOW_ROWS, n, n).copy()
        for tau in GOLDEN["taus"]:
            rtol = LONG_TAU_EXPM_RTOL if tau == LONG_TAU else EXPM_RTOL
            check_expm(F * tau)
            phi = np.zeros((n, n))
            LIB.camt_mode_transition(ctypes.byref(m), tau, ptr(phi))
            assert norm1_err(phi, scipy.linalg.expm(F * tau)) <= EXPM_RTOL
            for k in range(N_FLOW_ROWS):
                block = np.zeros((2 * n, 2 * n))
                block[:n, :n], block[:n, n:], block[n:, n:] = -F.T, Q[k], F
                check_expm(block * tau, rtol)


@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18, reason="long double is double here")
def test_expm_long_tau_accuracy_is_scipys():
    """At τ = 0.02 the C and scipy errors against an 80-bit reference are of one size."""
    p = params_struct(GOLDEN["sets"]["default"]["params"])
    n = N_AUG
    m = ModeModel()
    LIB.camt_mode_model(p, 1, 3, ctypes.byref(m))
    F = np.ctypeslib.as_array(m.F).reshape(n, n).copy()
    Q = np.ctypeslib.as_array(m.Q).reshape(N_FLOW_ROWS, n, n).copy()
    for k in range(N_FLOW_ROWS):
        block = np.zeros((2 * n, 2 * n))
        block[:n, :n], block[:n, n:], block[n:, n:] = -F.T, Q[k], F
        block *= LONG_TAU
        exact = expm_long_double(block)
        err_c = float(norm1_err(c_expm(block).astype(np.longdouble), exact))
        err_scipy = float(norm1_err(scipy.linalg.expm(block).astype(np.longdouble), exact))
        assert err_c <= max(3.0 * err_scipy, 2e-13), (k, err_c, err_scipy)


# ------------------------------------------------------------------ consistent initial state


def c_initial(p, c) -> tuple[int, Initial, str]:
    out = Initial()
    msg = ctypes.create_string_buffer(1024)
    torque, speed = c["motor_torque"], c["motor_speed"]
    status = LIB.camt_consistent_initial_state(
        p, c["gear"], c["vehicle_speed"], torque is not None, torque or 0.0, c["road_grade"],
        speed is not None, speed or 0.0, ctypes.byref(out), msg,
    )  # fmt: skip
    return status, out, msg.value.decode()


def test_consistent_initial_state(case):
    _, s, p = case
    n_ok = 0
    for c in s["initial_states"]:
        status, out, msg = c_initial(p, c)
        if "error" in c:
            assert (status, msg) == (1, c["error"])
            continue
        n_ok += 1
        assert status == 0, msg
        # lstsq's SVD is accurate normwise only (small twists beside large accelerations,
        # cond ~1e6): C must be near the exact solution of the same system, and as near
        # Python as Python is to it
        x, exact = list(out.x), c["x_exact"]
        assert rel_err_z(x, exact) <= 1e-11, c
        assert rel_err_z(x, c["x"]) <= max(RTOL, 2 * rel_err_z(c["x"], exact)), c
        sl = out.sleeve
        assert [sl.position, sl.velocity, sl.side, sl.cone_locked, sl.meshed] == c["sleeve"]
        assert rel_err(out.motor_voltage, c["motor_voltage"], abs(c["motor_voltage"]) or 1) <= RTOL
        assert out.road_grade == c["road_grade_out"]
    assert n_ok >= 20


def test_initial_state_refuses_nonfinite_torque_and_speed():
    """Not in Python (a NaN reached lstsq there): the C core refuses them with a message."""
    p = params_struct(GOLDEN["sets"]["default"]["params"])
    base = {"gear": 1, "vehicle_speed": 10.0, "motor_torque": math.nan, "road_grade": 0.0,
            "motor_speed": None}  # fmt: skip
    assert c_initial(p, base)[::2] == (1, "initial motor_torque = nan is not finite")
    neutral = {**base, "gear": 0, "motor_torque": 0.0, "motor_speed": -math.inf}
    assert c_initial(p, neutral)[::2] == (1, "initial motor_speed = -inf is not finite")


@pytest.mark.parametrize(
    "value",
    [360.0, 600.0, 0.1, 1 / 3, 1e16, 1e15, 123456789012345678.0, 1e-4, 1e-5, 0.00012345, -2.5e-300,
     5e-324, 1.7976931348623157e308, -0.0, 0.0, 12.0, 1e22, 9.80665, 0.11344640137963143,
     math.inf, -math.inf, math.nan],
)  # fmt: skip
def test_format_double_is_python_repr(value):
    buf = ctypes.create_string_buffer(64)
    LIB.camt_format_double(buf, 64, value)
    assert buf.value.decode() == repr(value)


def test_format_double_random_round_trip():
    rng = np.random.default_rng(3)
    buf = ctypes.create_string_buffer(64)
    values = np.concatenate([rng.standard_normal(300) * 10.0 ** rng.integers(-30, 30, 300),
                             rng.integers(-(10**6), 10**6, 100).astype(float)])  # fmt: skip
    for v in values:
        LIB.camt_format_double(buf, 64, float(v))
        assert buf.value.decode() == repr(float(v))


# ------------------------------------------------------------------ the Python oracle itself

_REF_SCRIPT = r"""
import sys, numpy as np
sys.path.insert(0, sys.argv[1] + "/src")
from plant import driveline
from plant.discretization import Mode, ModeModel
from plant.parameters import PlantParameters
p = PlantParameters()
out = {}
for closed, gear in [(False, g) for g in range(5)] + [(True, g) for g in range(1, 5)]:
    m = ModeModel(p, Mode(closed, gear))
    A, B = driveline.linear_model(p, closed, m.ratio)
    out[f"A_{int(closed)}_{gear}"], out[f"B_{int(closed)}_{gear}"] = A, B
    for k, tau in enumerate((1e-4, 3.7e-5, 1e-7, 0.02)):
        out[f"S_{int(closed)}_{gear}_{k}"] = m.step_matrices(tau).combined
np.savez(sys.argv[2], **out)
"""


@pytest.mark.skipif(not (REF / "src" / "plant").is_dir(), reason="no pure-Python checkout")
def test_full_matrices_against_reference_checkout(tmp_path):
    """A, B, Φ and every W_k entry by entry (each on the scale of its matrix)."""
    out = tmp_path / "ref.npz"
    subprocess.run([sys.executable, "-c", _REF_SCRIPT, str(REF), str(out)], check=True)
    ref = np.load(out)
    p = params_struct(GOLDEN["sets"]["default"]["params"])
    n = N_AUG
    for closed, gear in [(False, g) for g in range(5)] + [(True, g) for g in range(1, 5)]:
        m = ModeModel()
        LIB.camt_mode_model(p, int(closed), gear, ctypes.byref(m))
        A, B = np.zeros((N_STATES, N_STATES)), np.zeros((N_STATES, N_INPUTS))
        LIB.camt_linear_model(p, int(closed), m.ratio, ptr(A), ptr(B))
        assert np.array_equal(A, ref[f"A_{int(closed)}_{gear}"])
        assert np.array_equal(B, ref[f"B_{int(closed)}_{gear}"])
        for k, tau in enumerate((1e-4, 3.7e-5, 1e-7, 0.02)):
            c = np.ctypeslib.as_array(step_matrices(m, tau).combined).reshape(-1, n)
            r = ref[f"S_{int(closed)}_{gear}_{k}"]
            for b in range(1 + N_FLOW_ROWS):
                block_c, block_r = c[b * n : (b + 1) * n], r[b * n : (b + 1) * n]
                tol = LONG_TAU_RTOL if tau == LONG_TAU else RTOL
                assert rel_err(block_c, block_r) <= tol, (closed, gear, tau, b)
