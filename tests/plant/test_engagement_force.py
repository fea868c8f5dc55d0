"""The force engagement model (PHYSICS.md §7, engagement_model = 1) against its invariants
and analytic cases: the energy account with every new term, the flank impact's loss, the
pull-out force balance, the cone phase and the chamfer indexing time for a known δ, a
tooth-on-tooth block freed by the slip, and save/restore.

The analytic cases run a lossless driveline (no road load, no bearing or transmission loss,
a motor with negligible KT = Ke so that it neither drives nor brakes): then the cone and the
chamfer torques are the only torques between the two sides and the slip obeys
(ω2 − i ω3)' = −T_SYN (1/(J1 + J2) + i²/J_out) while the shafts move rigidly (their modes,
≥ 25 Hz, are fast against the phases timed here).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from plant_runs import run_scripted

from camt.plant import Plant, PlantInputs, PlantParameters, consistent_initial_state

H = 1e-4
FORCE = PlantParameters(engagement_model=1.0)


def _hold_factor(p: PlantParameters) -> float:
    """(μ_dog + tan β)/r_t,e [1/m]: the flank hold is this times |λ| (PHYSICS.md §7)."""
    return (p.mu_dog + math.tan(p.back_taper)) / p.teeth_radius


def _residual(o) -> float:
    return o.energy_input - o.energy_stored - o.energy_dissipated - o.energy_road_work


@pytest.fixture(scope="module")
def force_run():
    """Upshift 1→2 then downshift 2→1 on a 3 % grade with the force model."""
    return run_scripted(FORCE, grade=math.atan(0.03))


def test_force_shift_engages_both_gears_through_the_teeth(force_run):
    kinds = [e.kind for e in force_run.plant.events]
    for kind in ("pull_out", "unmesh", "neutral", "contact", "lock", "tips", "impact"):
        assert kind in kinds, kind
    gears = force_run.series("engaged_gear")
    assert gears[0] == 1 and 2 in gears and gears[-1] == 1
    # the kinematic model's release rule is gone: the sleeve leaves under load
    pull = [e for e in force_run.plant.events if e.kind == "pull_out"]
    assert max(abs(e.detail) for e in pull) > 5.0 * FORCE.dog_release_torque


def test_energy_closes_with_the_sleeve_chamfer_friction_and_impact_terms(force_run):
    outs = force_run.outputs
    scale = max(max(abs(o.energy_input), abs(o.energy_stored)) for o in outs)
    assert max(abs(_residual(o)) for o in outs) <= 1e-6 * scale
    assert outs[-1].energy_impact > 0.0
    # every dissipation >= 0 (the chamfer's work is booked as input, not as a loss)
    diss = force_run.series("energy_dissipated")
    assert np.all(np.diff(diss) >= -1e-12 * scale)
    assert np.all(np.diff(force_run.series("energy_impact")) >= 0.0)


def test_impact_loss_is_the_momentum_conserving_formula(force_run):
    """ΔE_impact = ½ J2 Jeq/(Jeq + i² J2)·slip² (PHYSICS.md §2 lock, §7): the booked sum of the
    impacts equals the formula at the logged slips."""
    p = FORCE
    total = 0.0
    for e in force_run.plant.events:
        if e.kind == "impact":
            i = p.total_ratio(e.gear)
            total += 0.5 * p.J2 * p.Jeq / (p.Jeq + i * i * p.J2) * e.detail**2
    assert total > 0.0
    assert force_run.outputs[-1].energy_impact == pytest.approx(total, rel=1e-12)


@pytest.mark.parametrize("torque", [120.0, 220.0])
@pytest.mark.parametrize("fraction", [0.90, 0.97])
def test_pull_out_happens_exactly_at_the_force_balance(torque, fraction):
    """Engaged under load, asked to neutral with F_lim below what |λ| holds: the sleeve stays
    until |λ| (falling as the back-EMF grows at a held voltage) reaches F_lim/(μ+tanβ)·r."""
    p = FORCE
    plant = Plant(p, consistent_initial_state(p, 1, 8.0, torque))
    V = plant.snapshot().motor_voltage
    lam0 = plant.outputs.dog_torque
    force = fraction * _hold_factor(p) * abs(lam0)
    limit = force / _hold_factor(p)
    positions = []
    for k in range(600):
        out = plant.step(k * H, H, PlantInputs(V, 0, force, 0.0))
        positions.append(out.sleeve_position)
        if any(e.kind == "pull_out" for e in plant.events):
            break
    pulls = [e for e in plant.events if e.kind == "pull_out"]
    assert len(pulls) == 1
    assert abs(pulls[0].detail) == pytest.approx(limit, rel=1e-9)
    assert pulls[0].time > 2 * H  # it held first
    assert all(x == p.sleeve_travel for x in positions[:-1])


def test_pull_out_is_immediate_above_the_balance_and_never_below_it():
    p = FORCE
    init = consistent_initial_state(p, 1, 8.0, 200.0)
    lam0 = Plant(p, init).outputs.dog_torque
    for factor, leaves in ((1.02, True), (0.5, False)):
        plant = Plant(p, init)
        V = init.motor_voltage
        force = factor * _hold_factor(p) * abs(lam0)
        out = None
        for k in range(300):
            out = plant.step(k * H, H, PlantInputs(V, 0, force, 0.0))
        assert (out.engaged_gear == 0) == leaves
        pulls = [e.time for e in plant.events if e.kind == "pull_out"]
        assert pulls == ([0.0] if leaves else [])


def _lossless(**changes) -> PlantParameters:
    """A lossless driveline with stiff shafts and tyres (1e6 N·m/rad): the nominal ones let
    the light transmission inertia Jeq ring against the half shafts (~58 Hz, ±20 rad/s of
    i·ω3 under the cone's torque), which the rigid estimates below do not describe."""
    stiff = {name: 1.0e6 for name in ("K1", "K2", "K3", "K4", "K5")}
    return PlantParameters(
        engagement_model=1.0, Ke=1e-6, KT=1e-6, c_m=0.0, C_T=0.0, C_R=0.0, C_D=0.0,
        **{**stiff, **changes},
    )  # fmt: skip


def _engage_from_neutral(p, slip, seconds, gear=2, force=500.0, dv=None):
    """Neutral at 10 m/s with the motor side `slip` rad/s above gear `gear`'s synchronous
    speed, then the sleeve commanded toward `gear`. dv(t) → extra voltage (the test's
    'controller')."""
    i = p.total_ratio(gear)
    w3 = 10.0 / p.r_t
    init = consistent_initial_state(p, 0, 10.0, 0.0, motor_speed=i * w3 + slip)
    plant = Plant(p, init)
    outs = []
    for k in range(round(seconds / H)):
        t = k * H
        V = init.motor_voltage + (dv(t, outs) if dv else 0.0)
        outs.append(plant.step(t, H, PlantInputs(V, gear, force, 0.0)))
    return plant, outs


def _rigid_slip_inertia(p, gear) -> float:
    """1/(1/(J1+J2) + i²/J_out) [kg·m²]: the slip's inertia with rigid shafts."""
    i = p.total_ratio(gear)
    J_out = p.Jeq + p.J4 + p.J6 + p.J5 + p.J7
    return 1.0 / (1.0 / (p.J1 + p.J2) + i * i / J_out)


def _event(plant, kind):
    return next(e for e in plant.events if e.kind == kind)


def test_cone_phase_scales_with_the_actuator_force():
    """T_c = μ_D R_C P / sin α with P = F_lim: the slip falls linearly, contact → lock takes
    slip·J_slip/T_c; halving F_lim doubles it."""
    p = _lossless(dog_angle_initial=0.0)
    durations = {}
    for force in (500.0, 250.0):
        plant, _ = _engage_from_neutral(p, 10.0, 0.2, force=force)
        t_cone = _event(plant, "lock").time - _event(plant, "contact").time
        durations[force] = t_cone
        T_c = p.cone_torque_dynamic(force)
        # the slip at contact: 10 rad/s (nothing acts on it before)
        assert t_cone == pytest.approx(10.0 * _rigid_slip_inertia(p, 2) / T_c, rel=0.01)
    assert durations[250.0] / durations[500.0] == pytest.approx(2.0, rel=0.005)


@pytest.mark.parametrize("u0_deg", [2.5, -4.0])
def test_indexing_time_is_the_analytic_estimate(u0_deg):
    """At the tips on a chamfer with zero slip: u'' = −sgn(u)·T_idx/(i1²·J_slip) with
    T_idx = F r_t,e / tan γ, so the window edge b/2 is reached after sqrt(2(|u0| − b/2)/a)."""
    p = _lossless(dog_angle_initial=math.radians(u0_deg) % (2.0 * math.pi))
    plant, outs = _engage_from_neutral(p, 0.0, 0.15)
    start, enter = _event(plant, "indexing"), _event(plant, "enter")
    assert start.detail == pytest.approx(math.radians(u0_deg), abs=1e-9)
    i1 = p.gear_ratios[1]
    T_idx = 500.0 * p.teeth_radius / math.tan(p.chamfer_angle)
    a = T_idx / (i1 * i1 * _rigid_slip_inertia(p, 2))
    expected = math.sqrt(2.0 * (abs(math.radians(u0_deg)) - 0.5 * p.teeth_backlash) / a)
    assert enter.time - start.time == pytest.approx(expected, rel=0.01)
    assert outs[-1].engaged_gear == 2
    states = {o.engagement_state for o in outs}
    assert {2, 3} <= states  # indexing, then engaged


def test_tooth_on_tooth_blocks_until_the_slip_frees_it():
    """δ on the flat tips with zero slip: blocked (nothing turns the gear). A small motor
    voltage offset after 30 ms (what the controller's policy does) makes slip; the gear turns
    off the flat zone onto a chamfer, is indexed into the window and engages."""
    p = PlantParameters(engagement_model=1.0, C_R=0.0, C_D=0.0, C_T=0.0, c_m=0.0)
    pitch = 2.0 * math.pi / p.teeth_count
    p = p.replace(dog_angle_initial=0.5 * pitch)

    def offset(t, outs):
        return 2.0 if t >= 0.03 else 0.0

    plant, outs = _engage_from_neutral(p, 0.0, 0.12, dv=offset)
    blocked = _event(plant, "tooth_on_tooth")
    assert blocked.time < 0.03
    states = np.array([o.engagement_state for o in outs])
    times = np.array([o.time for o in outs])
    assert np.all(states[(times > blocked.time + H) & (times < 0.03)] == 1)
    freed = next(e for e in plant.events if e.kind == "indexing" and e.time > blocked.time)
    assert freed.time > 0.03
    assert outs[-1].engaged_gear == 2
    assert max(abs(_residual(o)) for o in outs) <= 1e-6 * max(abs(o.energy_input) for o in outs)


def test_save_restore_is_bit_for_bit_in_the_force_model(force_run):
    p = FORCE
    run = run_scripted(p, gears=(2,), seconds=0.30)
    plant = run.plant
    saved = plant.get_state()
    y0 = plant.outputs
    u = run.driver.inputs(plant.time, y0)
    a = [plant.step(plant.time, H, u) for _ in range(40)]
    plant.set_state(saved)
    b = [plant.step(plant.time, H, u) for _ in range(40)]
    assert a == b


def test_generalized_momentum_is_conserved_through_cone_chamfer_and_flank_impact():
    """With the transmission cut loose from the motor and the wheels (shafts of 1e-12 N·m/rad,
    no damping, no losses, no road load), only internal torques act on J2 and Jeq: the
    cone's, the chamfer's and the impact's. Then Jeq ω3 + i J2 ω2 (PHYSICS.md §2) stays
    constant to round-off through the whole engagement, the flank impact included."""
    tiny = 1e-12
    p = PlantParameters(
        engagement_model=1.0, K1=tiny, C1=0.0, K2=tiny, C2=0.0, K4=tiny, C4=0.0, C_T=0.0,
        C_R=0.0, C_D=0.0, c_m=0.0, dog_angle_initial=math.radians(3.0),
    )  # fmt: skip
    i = p.total_ratio(2)
    init = consistent_initial_state(p, 0, 10.0, 0.0, motor_speed=i * 10.0 / p.r_t + 3.0)
    plant = Plant(p, init)

    def momentum(x):
        return p.Jeq * x[3] + i * p.J2 * x[2]

    p0 = momentum(plant.state)
    worst = 0.0
    for k in range(200):
        plant.step(k * H, H, PlantInputs(init.motor_voltage, 2, 500.0, 0.0))
        worst = max(worst, abs(momentum(plant.state) - p0))
    kinds = [e.kind for e in plant.events]
    for kind in ("contact", "lock", "ring_index", "tips", "indexing", "enter", "impact"):
        assert kind in kinds, kind
    impact = _event(plant, "impact")
    assert abs(impact.detail) > 0.1  # a real impact: the speeds jumped at it
    assert plant.outputs.energy_impact > 0.0
    assert worst <= 1e-12 * abs(p0)


@pytest.mark.parametrize(
    "u0_deg",
    [0.3, 2.5, 5.0],
    ids=["entry window", "chamfer then flat tip", "flat tip then chamfer"],
)
def test_force_model_agrees_with_the_scipy_reference(u0_deg):
    """The core (RK4 sleeve, exact driveline, angle rows, Illinois) against
    continuous_reference.ForceReferencePlant (everything in one DOP853 state, solve_ivp's
    event location), identical inputs: an engagement of gear 2 from neutral with 3 rad/s of
    slip through contact, cone, lock, ring, the pass with the cone (slip-out), the tips and
    whatever δ decides there, up to the engaged sleeve sticking. Measured: event times within
    1.4e-9 s, driveline states within 1e-9 of their scale (the sleeve's RK4 grid of 10 µs)."""
    from camt.plant.continuous_reference import ForceReferencePlant

    p = PlantParameters(engagement_model=1.0, dog_angle_initial=math.radians(u0_deg))
    i = p.total_ratio(2)
    init = consistent_initial_state(p, 0, 10.0, 0.0, motor_speed=i * 10.0 / p.r_t + 3.0)
    plant, ref = Plant(p, init), ForceReferencePlant(p, init)
    u = PlantInputs(init.motor_voltage, 2, 500.0, 0.0)
    for k in range(800):
        plant.step(k * H, H, u)
        ref.advance(k * H, (k + 1) * H, u)
    assert [e.kind for e in plant.events] == [e.kind for e in ref.events]
    assert {"tips", "cone_slip"} <= {e.kind for e in ref.events}
    for a, b in zip(plant.events, ref.events, strict=True):
        assert a.time == pytest.approx(b.time, abs=1e-8), a.kind
    x, xr = plant.state[:13], ref.state[:13]
    assert np.max(np.abs(x - xr)) <= 1e-8 * np.max(np.abs(xr))
    assert plant.sleeve.position == pytest.approx(ref.sleeve[0], abs=1e-9)


@pytest.mark.parametrize("torque, fraction", [(100.0, None), (200.0, 0.9)],
                         ids=["pulled at once", "held, then pulled"])  # fmt: skip
def test_pull_out_agrees_with_the_scipy_reference(torque, fraction):
    """Engaged in gear 1 under load, asked to neutral: at 500 N the sleeve leaves at once
    and returns to the detent; at 0.9 of the force that holds |λ| it waits for λ to fall
    and then slides out against the flank friction. Measured: event times within 5e-10 s,
    states within 5e-10 of their scale."""
    from camt.plant.continuous_reference import ForceReferencePlant

    p = FORCE
    init = consistent_initial_state(p, 1, 8.0, torque)
    lam0 = Plant(p, init).outputs.dog_torque
    force = 500.0 if fraction is None else fraction * _hold_factor(p) * abs(lam0)
    plant, ref = Plant(p, init), ForceReferencePlant(p, init)
    u = PlantInputs(init.motor_voltage, 0, force, 0.0)
    for k in range(600):
        plant.step(k * H, H, u)
        ref.advance(k * H, (k + 1) * H, u)
    assert [e.kind for e in plant.events] == [e.kind for e in ref.events]
    assert "pull_out" in {e.kind for e in ref.events}
    for a, b in zip(plant.events, ref.events, strict=True):
        assert a.time == pytest.approx(b.time, abs=1e-8), a.kind
    x, xr = plant.state[:13], ref.state[:13]
    assert np.max(np.abs(x - xr)) <= 1e-8 * np.max(np.abs(xr))
    assert plant.sleeve.position == pytest.approx(ref.sleeve[0], abs=1e-9)
