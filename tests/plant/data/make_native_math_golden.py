"""Pin the pure-Python plant math (commit 46c2e2d) as the oracle of the C port (plant_math.c).

Writes ``native_math_golden.json`` next to this script from a checkout of the last pure-Python
implementation, for ``tests/plant/test_native_math.py``:

    git worktree add /work/ref-python 46c2e2d      # once
    .venv/bin/python tests/plant/data/make_native_math_golden.py --ref /work/ref-python

Per parameter set (the defaults, a perturbed five-gear set, a Ke != KT set with zero losses):
total ratios, cone torques, J5/J7, the road load on a grid of speeds and grades, element and
coupling torques, lock momentum and stored energy on fixed states, every mode's F (sparse)
and flow matrices (sparse), the coupling rows, and z(τ) with every flow integral from
``StepMatrices.advance_with_flows`` for fixed z at several τ; consistent initial states for
every gear, torque given or None, grades, and the error cases with their messages. The
inputs are deterministic (fixed seeds), so a re-run reproduces the file byte for byte.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE / "native_math_golden.json"

TAUS = (1e-4, 3.7e-5, 1e-7, 0.02)
FORCES = (0.0, 1.0, 250.0, 1234.5)
SPEEDS = (0.0, 1e-3, -2e-3, 0.5, 5.0, -10.0, 4.0, 30.0, 45.5)
GRADES = (0.0, 0.1, -0.05)

PARAMETER_SETS = {
    "default": {},
    "perturbed": {
        "V_dc": 400.5, "Ke": 0.55, "KT": 0.55, "I_max": 650.0, "R": 0.03, "L": 3.1e-4,
        "c_m": 0.003, "J1": 0.06, "J2": 0.012, "K1": 8.0e3, "C1": 1.5, "Jeq": 0.17,
        "C_T": 0.2, "K2": 1.1e4, "C2": 25.0, "K4": 0.9e4, "C4": 18.0, "J4": 1.2, "J6": 0.9,
        "K3": 1.3e4, "C3": 170.0, "K5": 1.6e4, "C5": 230.0,
        "gear_ratios": (3.3, 2.1, 1.5, 1.05, 0.8), "final_drive": 3.9,
        "mu_dynamic": 0.09, "mu_static": 0.13, "cone_radius": 0.045, "cone_angle": 0.12,
        "M": 1800.0, "r_t": 0.32, "C_R": 0.015, "C_D": 0.28, "A_V": 2.4, "rho": 1.18,
        "g": 9.80665, "rolling_speed_scale": 0.02,
    },
    "mismatch": {"Ke": 0.5, "KT": 0.6, "allow_ke_kt_mismatch": True, "c_m": 0.0, "C_T": 0.0},
}  # fmt: skip


def _sparse(a):
    import numpy as np

    idx = np.argwhere(a != 0.0)
    return [[*map(int, ij), float(a[tuple(ij)])] for ij in idx]


def _z(rng, n_states, n_inputs):
    """A z = [x, u, s] with physical magnitudes: current, speeds, twists, inputs, slope."""
    x = [200 * rng.uniform(-1, 1), *(100 * rng.uniform(-1, 1, 7))]
    x += [*(1e-2 * rng.uniform(-1, 1, 5)), 100 * rng.uniform(-1, 1)]
    u = [300 * rng.uniform(-1, 1), 60 * rng.uniform(-1, 1), 150 * rng.uniform(-1, 1)]
    u += [40 * rng.uniform(-1, 1), 20 * rng.uniform(-1, 1)]
    assert len(x) == n_states and len(u) == n_inputs + 1
    return [float(v) for v in x + u]


def _state(rng, n_states):
    return [float(v) for v in _z(rng, n_states, 4)[:n_states]]


def _exact_solve(M, t):
    """The exact solution (rational arithmetic) of the square regular float system M s = t."""
    from fractions import Fraction

    n = M.shape[1]
    assert M.shape[0] == n
    a = [
        [Fraction(float(v)) for v in row] + [Fraction(float(b))]
        for row, b in zip(M, t, strict=True)
    ]
    for c in range(n):
        piv = next(r for r in range(c, n) if a[r][c] != 0)
        a[c], a[piv] = a[piv], a[c]
        for r in range(n):
            if r != c and a[r][c] != 0:
                f = a[r][c] / a[c][c]
                a[r] = [x - f * y for x, y in zip(a[r], a[c], strict=True)]
    return [float(a[i][n] / a[i][i]) for i in range(n)]


def _initial_states(p, consistent_initial_state, ParameterError) -> list:
    """Consistent initial states for every gear, and the error cases, of parameters p."""
    import numpy as np

    cases = []
    solved = {}
    lstsq = np.linalg.lstsq

    def spy(M, target, rcond=None):
        solved["exact"] = _exact_solve(M, target)
        return lstsq(M, target, rcond=rcond)

    def case(gear, v, torque=0.0, grade=0.0, motor_speed=None):
        c = {"gear": gear, "vehicle_speed": v, "motor_torque": torque, "road_grade": grade,
             "motor_speed": motor_speed}  # fmt: skip
        solved.clear()
        np.linalg.lstsq = spy
        try:
            init = consistent_initial_state(p, gear, v, torque, grade, motor_speed)
        except ParameterError as e:
            c["error"] = str(e)
        else:
            c["x"] = list(map(float, init.state))
            # lstsq (SVD) is accurate normwise only: the small wheel-side twists beside
            # large accelerations (cond ~1e6) carry relative errors up to ~1e-9; pin the
            # exact solution of the same float system as well
            unknowns = [8, 9, 10, 11, 12] + ([0] if torque is None else [])
            exact = list(c["x"])
            for k, j in enumerate(unknowns):
                exact[j] = solved["exact"][k]
            c["x_exact"] = exact
            c["sleeve"] = [float(init.sleeve.position), float(init.sleeve.velocity),
                           int(init.sleeve.side), int(init.sleeve.cone_locked),
                           int(init.sleeve.meshed)]  # fmt: skip
            c["motor_voltage"] = init.motor_voltage
            c["road_grade_out"] = init.road_grade
        finally:
            np.linalg.lstsq = lstsq
        cases.append(c)

    for g in range(p.n_gears + 1):
        for v, torque, grade in (
            (10.0, 200.0, 0.0),
            (3.0, -50.0, 0.05),
            (25.0, None, 0.03),
            (0.0, 0.0, 0.0),
            (15.0, None, -0.02),
            (8.0, 120.0, 0.1),
        ):
            if g == 0 and torque is None:
                continue
            case(g, v, torque, grade)
    case(0, 10.0, 30.0, 0.0, 50.0)
    case(0, 10.0, 0.0, 0.02, -20.0)
    # errors
    case(1, math.nan)
    case(1, math.inf)
    case(1, 10.0, 0.0, -math.inf)
    case(1, 10.0, 0.0, math.nan)
    case(-1, 10.0)
    case(p.n_gears + 1, 10.0)
    case(0, 10.0, None)
    case(1, 100.0, 0.0)  # beyond V_dc
    case(4, 10.0, 400.0)  # beyond I_max
    case(1, 60.0, None, 0.2)
    return cases


def golden(ref: Path) -> dict:
    sys.path.insert(0, str(ref / "src"))
    import numpy as np
    from plant.discretization import Mode, ModeModel, row_of

    import plant
    from plant import driveline, energy, road_load
    from plant.errors import ParameterError
    from plant.initial_state import consistent_initial_state
    from plant.parameters import PlantParameters
    from plant.state import N_INPUTS, N_STATES

    assert Path(plant.__file__).resolve().is_relative_to(ref.resolve()), plant.__file__
    out: dict = {"commit": "46c2e2d", "taus": list(TAUS), "sets": {}}
    for name, overrides in PARAMETER_SETS.items():
        p = PlantParameters.from_mapping(overrides)
        rng = np.random.default_rng(sum(map(ord, name)))
        gears = range(1, p.n_gears + 1)
        ratios = [0.0] + [p.total_ratio(g) for g in gears]
        s: dict = {"params": {k: v for k, v in p.as_dict().items()}}
        s["params"]["gear_ratios"] = list(p.gear_ratios)
        s["total_ratio"] = ratios[1:]
        s["cone"] = [[f, p.cone_torque_dynamic(f), p.cone_torque_static(f)] for f in FORCES]
        s["J5_J7"] = [p.J5, p.J7]
        s["road"] = [
            [v, gr, road_load.grade_torque(p, gr), road_load.resistance_torque(p, v, gr),
             road_load.resistance_torque_slope(p, v, gr)]
            for v in SPEEDS for gr in GRADES
        ]  # fmt: skip
        states = []
        for _ in range(4):
            x = np.array(_state(rng, N_STATES))
            states.append({
                "x": list(map(float, x)),
                "element_torques": list(map(float, driveline.element_torques(p, x))),
                "coupling_torque": [float(driveline.coupling_torque(p, x, r)) for r in ratios],
                "lock_momentum": [list(map(float, driveline.lock_momentum(p, x, r)))
                                  for r in ratios],
                "stored_energy": list(map(float, energy.stored_energy(p, x))),
            })  # fmt: skip
        s["states"] = states
        s["coupling_rows"] = [
            list(map(float, row_of(p, lambda x, r=r, p=p: driveline.coupling_torque(p, x, r))))
            for r in ratios
        ]
        s["flows"] = [
            [_sparse(q) for q in ModeModel(p, Mode(False, g)).Q] for g in range(len(ratios))
        ]
        modes = [(False, g) for g in range(p.n_gears + 1)] + [(True, g) for g in gears]
        if name == "mismatch":
            modes = [(False, 0), (False, 2), (True, 2)]
        taus = TAUS if name != "mismatch" else (1e-4, 0.02)
        n_z = 2 if name == "default" else 1
        s["modes"] = []
        for closed, g in modes:
            m = ModeModel(p, Mode(closed, g))
            entry = {"closed": closed, "gear": g, "ratio": m.ratio, "F": _sparse(m.F), "steps": []}
            for tau in taus:
                sm = m.step_matrices(tau)
                for _ in range(n_z):
                    z = np.array(_z(rng, N_STATES, N_INPUTS))
                    z_out, flows = sm.advance_with_flows(z)
                    entry["steps"].append({"tau": tau, "z": list(map(float, z)),
                                           "z_out": list(map(float, z_out)),
                                           "flows": list(map(float, flows))})  # fmt: skip
            s["modes"].append(entry)
        s["initial_states"] = _initial_states(p, consistent_initial_state, ParameterError)
        out["sets"][name] = s
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ref", type=Path, default=Path("/work/ref-python"),
                        help="checkout of the pure-Python implementation (46c2e2d)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    text = json.dumps(golden(args.ref), separators=(",", ":"))
    args.out.write_text(text + "\n")
    print(f"wrote {args.out} ({len(text) / 1024:.0f} kB)")


if __name__ == "__main__":
    main()
