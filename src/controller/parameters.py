"""Parameters of the shift controller, in SI units.

Two groups:

* the **motor/driveline model the controller assumes** (V_dc … final_drive): the loop gains
  and the feed-forward terms are computed from them. The defaults are the nominal plant of
  PHYSICS.md section 4; :meth:`ControllerParameters.from_plant` copies them from a plant
  parameter object (duck-typed, so that the controller package never imports the plant and
  its FMU packs without it). A mismatch between this model and the real plant is allowed:
  it is what a robustness study varies.
* the **control parameters**: loop bandwidths, stage durations, actuator command, exit
  tolerances, timeouts and the optional automatic shift schedule.

Every field carries its unit, a description, its source, the rationale of its default and
its allowed range in the dataclass metadata; :func:`parameter_table` renders them.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .errors import ControllerParameterError

_PHYSICS4 = "[E] PHYSICS.md §4"
_PHYSICS3 = "PHYSICS.md §3"

#: Name accepted by :meth:`ControllerParameters.from_mapping` that sets t_release, t_speed and
#: t_reinstate at once (the paper's single stage duration t_D).
T_D_ALIAS = "t_D"


def _param(
    default: float,
    unit: str,
    description: str,
    rationale: str,
    source: str = _PHYSICS4,
    *,
    minimum: float = 0.0,
    maximum: float = math.inf,
    min_inclusive: bool = False,
) -> Any:
    """A scalar field with unit, description, source, rationale and range (min exclusive)."""
    return field(
        default=default,
        metadata={
            "unit": unit,
            "description": description,
            "source": source,
            "rationale": rationale,
            "minimum": minimum,
            "maximum": maximum,
            "min_inclusive": min_inclusive,
        },
    )


def _tuple_param(
    default: tuple[float, ...], unit: str, description: str, rationale: str, source: str
) -> Any:
    """A tuple field with :func:`_param`'s metadata and its default range: every entry > 0."""
    return _param(default, unit, description, rationale, source)


@dataclass(frozen=True)
class ControllerParameters:
    """All shift-controller parameters. Construct with defaults, keywords, :meth:`from_mapping`
    or :meth:`from_plant`; every value is validated on construction.
    """

    # --- motor / driveline model the controller assumes (PHYSICS.md §4) ---
    V_dc: float = _param(
        360.0, "V", "DC supply voltage; the voltage command obeys |V| <= V_dc",
        "nominal plant supply",
    )  # fmt: skip
    I_max: float = _param(
        600.0, "A", "motor current limit; the current reference obeys |I_ref| <= I_max",
        "nominal plant limit (T_max = KT·I_max = 300 N·m)",
    )  # fmt: skip
    R: float = _param(
        0.025, "Ohm", "armature resistance (integral gain R·ω_c cancels the RL pole)",
        "nominal plant",
    )  # fmt: skip
    L: float = _param(
        0.25e-3, "H", "armature inductance (proportional gain L·ω_c)", "nominal plant"
    )
    Ke: float = _param(
        0.5, "V.s/rad", "back-EMF constant used for the voltage feed-forward Ke·ω1",
        "nominal plant",
    )  # fmt: skip
    KT: float = _param(
        0.5, "N.m/A", "torque constant: current reference I_ref = T_ref/KT", "nominal plant"
    )
    c_m: float = _param(
        0.002, "N.m.s/rad", "motor bearing/windage loss compensated by the speed loop (c_m·ω1)",
        "nominal plant", min_inclusive=True,
    )  # fmt: skip
    J_m: float = _param(
        0.06, "kg.m2", "inertia the speed loop accelerates in neutral, J1 + J2",
        "nominal plant: rotor 0.05 + synchronizer side 0.01 (rigid below the 170 Hz K1 mode)",
    )  # fmt: skip
    gear_ratios: tuple[float, ...] = _tuple_param(
        (3.0, 2.0, 1.4, 1.0), "1", "gearbox ratios i1(g), gear 1 first; strictly decreasing",
        "nominal 4-speed plant", _PHYSICS4,
    )  # fmt: skip
    final_drive: float = _param(
        4.2, "1", "final drive ratio i2 (synchronous speed ω1 = i1(g)·i2·ω_f)", "nominal plant"
    )

    # --- loops (PHYSICS.md §3) ---
    omega_c: float = _param(
        2000.0, "rad/s", "current (torque) loop bandwidth: I/I_ref = ω_c/(s + ω_c)",
        ">= 20/t_D,min = 1000 rad/s so that the 20 ms profiles are tracked; ω_c·h = 0.2 at "
        "the 0.1 ms communication step (limit max_omega_c_h)",
        _PHYSICS3,
    )  # fmt: skip
    omega_s: float = _param(
        150.0, "rad/s", "speed loop natural frequency (stage 3)",
        "13x below ω_c (the current loop looks ideal to it) and 7x below the 170 Hz K1 shaft "
        "mode, fast enough to reject a 1 N·m disturbance with < 0.1 rad/s error",
        _PHYSICS3,
    )  # fmt: skip
    zeta: float = _param(
        0.8, "1", "speed loop damping ratio", "little overshoot with a short settling time",
        _PHYSICS3, maximum=10.0,
    )  # fmt: skip
    max_omega_c_h: float = _param(
        0.3, "1", "largest ω_c·h stepped without a SampleRateWarning",
        "the discrete current PI with one sample of delay goes unstable near ω_c·h = 1; 0.3 "
        "keeps its damping (PHYSICS.md §3: 0.2–0.3)",
        _PHYSICS3, maximum=2.0,
    )  # fmt: skip

    # --- stage durations (paper's t_D) ---
    t_release: float = _param(
        0.2, "s", "stage 1 torque-release duration", "paper's t_D = 200 ms (shift < 1 s)",
        "[P] paper §3, Fig. 5",
    )  # fmt: skip
    t_speed: float = _param(
        0.2, "s", "stage 3 speed-sync profile duration", "paper's t_D = 200 ms",
        "[P] paper §3, Fig. 5",
    )  # fmt: skip
    t_reinstate: float = _param(
        0.2, "s", "stage 5 torque-reinstatement duration", "paper's t_D = 200 ms",
        "[P] paper §3, Fig. 5",
    )  # fmt: skip

    # --- synchronizer actuator and measurements ---
    sleeve_force_command: float = _param(
        500.0, "N", "axial actuator force commanded while the sleeve is to move or hold",
        "PHYSICS.md §4: P = 500 N gives a cone torque of 17.7 N·m",
    )  # fmt: skip
    wheel_filter_time_constant: float = _param(
        0.010, "s", "first-order filter on the wheel speed giving ω_f (0 = no filter)",
        "PHYSICS.md §3: attenuates the 25 Hz hub modes while lagging the slow vehicle speed "
        "by only 10 ms",
        _PHYSICS3, min_inclusive=True,
    )  # fmt: skip

    # --- stage exit conditions ---
    release_torque_tolerance: float = _param(
        5.0, "N.m", "stage 1 ends when s >= 1 and the measured |KT·I| is below this",
        "the dog-clutch torque below which the sleeve can be pulled (PHYSICS.md §2)",
    )  # fmt: skip
    sleeve_neutral_position: float = _param(
        0.1e-3, "m", "stage 2 ends when no gear is engaged and the sleeve is at or below this",
        "the plant's neutral detent (0.1 mm), 30x below the 3 mm cone contact",
        min_inclusive=True,
    )  # fmt: skip
    sync_slip_tolerance: float = _param(
        2.0, "rad/s", "stage 3 ends when s >= 1 and |ω1 − i_T·ω_f| is below this",
        "the 17.7 N·m cone removes 2 rad/s of motor-side slip in 7 ms (J_m = 0.06 kg·m²) "
        "with 0.12 J of friction work; the speed loop reaches it well inside the profile",
    )  # fmt: skip
    sleeve_engaged_position: float = _param(
        8.5e-3, "m", "stage 4 ends when the target gear is engaged and the sleeve is here",
        "94 % of the nominal 9 mm travel: the dog teeth (from 6 mm) are fully meshed",
    )  # fmt: skip

    # --- timeouts (each leads to the fault stage) ---
    release_timeout_margin: float = _param(
        0.1, "s", "stage 1 times out at t_release + this",
        "the current loop settles in ~2 ms; 100 ms only trips on a real current-loop fault",
    )  # fmt: skip
    disengage_timeout: float = _param(
        0.5, "s", "stage 2 times out after this",
        "the sleeve can only leave the dog teeth while |λ| < 5 N·m; after a fast (20 ms) "
        "release the 5.8 Hz shuffle mode of gear 1 rings at ~±130 N·m and the sleeve escapes "
        "only at zero crossings: 0.33 s with the nominal plant (0.19 s at t_D = 0.2 s); "
        "0.2 s fails every shift with t_D <= 0.1 s",
    )  # fmt: skip
    speed_sync_timeout_margin: float = _param(
        0.2, "s", "stage 3 times out at t_speed + this",
        "the speed loop settles in ~4/(ζω_s) = 33 ms after the profile ends",
    )  # fmt: skip
    engage_timeout: float = _param(
        0.3, "s", "stage 4 times out after this",
        "nominal 47 ms (30 ms free fly, < 1 ms of cone slip, 17 ms on to 8.5 mm); the cone "
        "alone needs J_m·Δω/T_c = 0.17 s for a 50 rad/s slip",
    )  # fmt: skip
    reinstate_timeout_margin: float = _param(
        0.1, "s", "stage 5 times out at t_reinstate + this (watchdog)",
        "stage 5 ends by time, so this only trips if the exit logic is broken",
    )  # fmt: skip

    # --- shift requests ---
    max_motor_speed: float = _param(
        680.0, "rad/s", "a shift whose synchronous motor speed i_T·ω_f exceeds this is rejected",
        "0.94·V_dc/Ke: above ~720 rad/s the back-EMF alone exceeds the supply",
    )  # fmt: skip
    auto_shift: bool = field(
        default=False,
        metadata={
            "unit": "",
            "description": "enable the speed-based automatic shift schedule",
            "source": "issue 3",
            "rationale": "off: scenarios request gears explicitly through gear_request",
        },
    )
    upshift_wheel_speeds: tuple[float, ...] = _tuple_param(
        (40.0, 60.0, 85.0), "rad/s",
        "automatic schedule: upshift g -> g+1 when ω_f exceeds entry g-1 (n_gears-1 entries)",
        "≈ 500 rad/s motor speed before and ≈ 340 rad/s after each nominal upshift "
        "(12, 18, 25.5 m/s at r_t = 0.3 m)", "[E] this module",
    )  # fmt: skip
    downshift_wheel_speeds: tuple[float, ...] = _tuple_param(
        (30.0, 45.0, 65.0), "rad/s",
        "automatic schedule: downshift g+1 -> g when ω_f falls below entry g-1",
        "hysteresis of 25 % of the upshift speed, so a shift cannot be undone by the "
        "vehicle-speed dip of the shift itself", "[E] this module",
    )  # fmt: skip

    # --- in-gear policies (issue 15; PHYSICS.md §7–8) ---
    anti_jerk_gain: float = _param(
        5.0, "N.m.s/rad",
        "anti-jerk active damping in gear: the torque reference gets −K·(ω1 − i_g·ω_wheel) "
        "while driving and in reinstatement (stage 2 has disengage_anti_jerk_gain); 0 = off",
        "a damper across the shuffle mode (motor vs. wheel speed through the ratio): no effect "
        "in steady state; 5 N·m·s/rad is about critical damping of gear 1's mode (motor side "
        "i²J_m + Jeq ≈ 9.7 kg·m² on the half-shafts' 2e4 N·m/rad: 2√(KJ)/i² ≈ 5.5); more "
        "overdamps it (the shafts then creep out of their twist and stage 2 waits longer)",
        "[E] issue 15; PHYSICS.md §8", min_inclusive=True,
    )  # fmt: skip
    disengage_damping: bool = field(
        default=False,
        metadata={
            "unit": "",
            "description": "stage 2 keeps the anti-jerk damping on while the gear is still "
            "engaged; false = the shafts unwind undamped",
            "source": "[E] issue 15; PHYSICS.md §8",
            "rationale": "undamped, the release's ringing carries λ through 0 a quarter "
            "shuffle period after the release and the sleeve leaves there (1→2 at t_D = 20 ms: "
            "stage 2 in 39 ms, rms jerk 64 m/s³ over the 0.3 s after stage 1, peak 179 m/s³); "
            "damped, λ creeps out of its twist instead: stage 2 takes 88 ms, the rms falls to "
            "47 m/s³ and the peak to 108 m/s³ (tests/controller/test_policies.py). The faster "
            "shift by default, the comfort on request",
        },
    )
    disengage_hold_time: float = _param(
        0.0, "s",
        "stage 2 keeps the gear selected this long (the anti-jerk damping the ringing that "
        "the torque release started) before it pulls the sleeve",
        "the force engagement model lets the sleeve leave under load (pull-out ≈ "
        "F r/(μ_dog + tan β)); opening on a ringing λ leaves the ringing in the wheels. 0 = "
        "pull at once", "[E] issue 15", min_inclusive=True,
    )  # fmt: skip
    overspeed_gain: float = _param(
        15.0, "N.m.s/rad",
        "in gear (driving and reinstatement) the torque reference is limited to "
        "K·(max_motor_speed − overspeed_margin − max(ω1, i_g·ω_wheel)), so the motor does "
        "not drive itself beyond max_motor_speed (the wheels' speed through the gear: ω1 "
        "lags it while the shafts unwind, and catches up when a shift releases them)",
        "200 N·m are cut back over the 13 rad/s below the margin: a sharper cut sets the "
        "shuffle mode ringing, whose swing (~3.5 rad/s at 15 N·m·s/rad from full torque) the "
        "margin absorbs; the golden traces (kinematic model, <= 655 rad/s) stay untouched; 0 = off",
        "[E] issue 15", min_inclusive=True,
    )  # fmt: skip
    disengage_torque: float = _param(
        5.0, "N.m",
        "stage 2 holds the gear while the estimated dog torque |KT·I − c_m ω1 − J_m ω1'| is "
        "not below this (then pulls; disengage_timeout still applies); 0 = pull at once",
        "the force engagement model lets the sleeve out below F r/(μ_dog + tan β) ≈ 148 N·m "
        "at 500 N; opening at a large λ is a jerk spike (1→2 at t_D = 20 ms: 611 m/s³ "
        "pulling at once). After the release of scenarios/paper_release_200ms.yaml (peak "
        "67 m/s³ in stage 1) opening at 20 N·m gives 104 m/s³, at 5 N·m 50 m/s³; after "
        "paper_release_400ms's (31.5 m/s³) 10 N·m gives 51 m/s³, 5 N·m 28.5 m/s³ (the "
        "undamped stage 2 of the defaults). So when to open is the controller's choice, and "
        "5 N·m keeps the slow releases' peak where PHYSICS.md §6 invariant 10 puts it",
        "[E] issue 15", min_inclusive=True,
    )  # fmt: skip
    block_detect_time: float = _param(
        0.010, "s",
        "stage 4: synchronized but the sleeve not advancing for this long is a blocked "
        "engagement (tooth-on-tooth); 0 = no detection",
        "the force engagement model blocks on the flat tips (PHYSICS.md §7); the sleeve "
        "otherwise stands still in stage 4 only while a chamfer indexes, which block_torque "
        "tells apart", "[E] issue 15",
        min_inclusive=True,
    )  # fmt: skip
    block_torque: float = _param(
        1.5, "N.m",
        "stage 4: the block timer restarts whenever the estimated torque on the motor side "
        "|KT·I − c_m ω1 − J_m ω1'| reaches this (something turns it: the sleeve waits on a "
        "chamfer, not on the flat tips)",
        "a chamfer turns the free side with F r_t,e/(i1 tan γ): 7.2 N·m at 500 N in gear 2, "
        "2.4 N·m at 250 N in gear 1, and takes up to sqrt(2(p/2 − f/2 − b/2) i1² J/T_idx) "
        "≈ 47 ms at 500 N into gear 2, far beyond block_detect_time; on the flat tips nothing "
        "acts (|λ̂| well below 1 N·m)",
        "[E] issue 15; PHYSICS.md §7", min_inclusive=True,
    )  # fmt: skip
    block_free_torque: float = _param(
        10.0, "N.m", "the motor torque pulse that frees a blocked engagement",
        "10 N·m for 10 ms turn the motor side 1.7 rad/s off synchronism: the flat tip zone "
        "(0.8°) is left within a few ms and the slip stays far below the clash range",
        "[E] issue 15",
    )  # fmt: skip
    block_free_time: float = _param(
        0.010, "s", "duration of a freeing pulse", "see block_free_torque", "[E] issue 15",
    )  # fmt: skip
    block_max_tries: float = _param(
        3.0, "1", "freeing pulses before a blocked engagement is a fault",
        "alternating pulses: two directions and one more", "[E] issue 15",
    )  # fmt: skip
    overspeed_margin: float = _param(
        5.0, "rad/s", "the overspeed limit acts up to max_motor_speed minus this",
        "the shuffle swing after the limit's torque cut", "[E] issue 15", min_inclusive=True,
    )  # fmt: skip
    engage_slip: float = _param(
        2.0, "rad/s",
        "the engagement slip s* = ±engage_slip (signed as the torque demand): stage 3's speed "
        "reference ends at i_T·ω_f + s* and stage 3 ends when |ω1 − i_T·ω_f − s*| < "
        "min(sync_slip_tolerance, engage_slip), i.e. in the window (0, 2 s*); in stage 4, "
        "once the sleeve is in the teeth gap (sleeve_position >= engage_slip_position) and no "
        "gear is engaged yet, a proportional speed loop (gain 2ζω_s·J_m) holds s* again; "
        "0 = synchronize to zero slip (window ±sync_slip_tolerance, no torque in stage 4)",
        "the sign decides on which flank the engaged backlash closes: signed as the torque "
        "to be reinstated, the teeth meet on the flank that then carries it (this plant keeps "
        "the flanks in contact once met, so here it sets the impact's direction only); the "
        "stage-4 hold measures the slip across the dog from output_speed, not from the "
        "filtered wheel speed, whose half-shaft ringing in neutral is several rad/s after a "
        "fast release. 2 rad/s: the flanks of a 1→2 at t_D = 0.2 s then meet with the "
        "demand's sign (1 rad/s does not: the shafts' residual ringing of ±3 rad/s wins); "
        "the window (0, 4) rad/s bounds the cone's work by ½·(J1+J2)·4² = 0.48 J",
        "[E] issue 15; PHYSICS.md §7", min_inclusive=True,
    )  # fmt: skip
    engage_slip_position: float = _param(
        5.5e-3, "m",
        "the sleeve position from which stage 4 holds engage_slip",
        "0.5 mm past the plant's engagement-teeth tips x_t = 5 mm (PHYSICS.md §7): in the "
        "gap, where no chamfer acts. At the tips the motor gives no torque, so the chamfer "
        "indexes freely (a slip held there would fight the chamfer on one side of the "
        "window) and a flat-tip block is left to block_detect_time's pulses",
        "[E] issue 15",
    )  # fmt: skip

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(f.default, bool):
                if not isinstance(value, bool):
                    raise ControllerParameterError(
                        f"controller parameter {f.name!r} must be true or false, got {value!r}"
                    )
            elif isinstance(f.default, tuple):
                object.__setattr__(self, f.name, _check_tuple(f, value))
            else:
                object.__setattr__(self, f.name, _check_scalar(f, value))
        self._check_relations()

    def _check_relations(self) -> None:
        ratios = self.gear_ratios
        if any(b >= a for a, b in itertools.pairwise(ratios)):
            raise ControllerParameterError(
                f"controller parameter 'gear_ratios' = {ratios!r} must be strictly decreasing "
                "(gear 1 lowest)"
            )
        if not self.omega_s < self.omega_c:
            raise ControllerParameterError(
                f"controller parameter 'omega_s' = {self.omega_s!r} rad/s must be below "
                f"'omega_c' = {self.omega_c!r} rad/s: the speed loop is cascaded on the current "
                "loop (a separation of >= 10x is recommended)"
            )
        if self.sleeve_neutral_position >= self.sleeve_engaged_position:
            raise ControllerParameterError(
                f"controller parameter 'sleeve_neutral_position' = "
                f"{self.sleeve_neutral_position!r} m must be below 'sleeve_engaged_position' = "
                f"{self.sleeve_engaged_position!r} m"
            )
        if self.auto_shift:
            self._check_schedule()

    def _check_schedule(self) -> None:
        n = len(self.gear_ratios) - 1
        up, down = self.upshift_wheel_speeds, self.downshift_wheel_speeds
        for name, speeds in (("upshift_wheel_speeds", up), ("downshift_wheel_speeds", down)):
            if len(speeds) != n:
                raise ControllerParameterError(
                    f"controller parameter {name!r} = {speeds!r} must have n_gears - 1 = {n} "
                    "entries when auto_shift is on"
                )
            if any(b <= a for a, b in itertools.pairwise(speeds)):
                raise ControllerParameterError(
                    f"controller parameter {name!r} = {speeds!r} must be strictly increasing"
                )
        for k, (u, d) in enumerate(zip(up, down, strict=True)):
            if not d < u:
                raise ControllerParameterError(
                    f"automatic schedule needs hysteresis: 'downshift_wheel_speeds'[{k}] = {d!r} "
                    f"must be below 'upshift_wheel_speeds'[{k}] = {u!r} rad/s "
                    f"(gears {k + 1} <-> {k + 2})"
                )

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_mapping(cls, overrides: Mapping[str, Any] | None = None) -> ControllerParameters:
        """Defaults with `overrides` applied; every name, type, value and range is checked.

        The extra name ``t_D`` [s] sets t_release, t_speed and t_reinstate together (the
        paper's single stage duration); combining it with any of those three is an error.
        Raises :class:`ControllerParameterError` naming the field, the value and the range.
        """
        overrides = dict(overrides or {})
        known = {f.name for f in dataclasses.fields(cls)}
        for name in overrides:
            if not isinstance(name, str) or (name not in known and name != T_D_ALIAS):
                close = difflib.get_close_matches(str(name), sorted(known | {T_D_ALIAS}), n=3)
                hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
                raise ControllerParameterError(f"unknown controller parameter {name!r}{hint}")
        if T_D_ALIAS in overrides:
            t_D = overrides.pop(T_D_ALIAS)
            clash = sorted({"t_release", "t_speed", "t_reinstate"} & overrides.keys())
            if clash:
                raise ControllerParameterError(
                    f"controller parameter 't_D' sets t_release, t_speed and t_reinstate; "
                    f"do not combine it with {', '.join(map(repr, clash))}"
                )
            overrides.update(t_release=t_D, t_speed=t_D, t_reinstate=t_D)
        return cls(**overrides)

    @classmethod
    def from_plant(cls, plant_params: Any, **overrides: Any) -> ControllerParameters:
        """Controller parameters whose motor/driveline model is copied from `plant_params`.

        `plant_params` is any object with attributes V_dc, I_max, R, L, Ke, KT, c_m, J1, J2,
        gear_ratios and final_drive (e.g. ``plant.PlantParameters``); J_m = J1 + J2. Keyword
        `overrides` (including ``t_D``) are applied on top, as in :meth:`from_mapping`.
        """
        copied: dict[str, Any] = {}
        for name in ("V_dc", "I_max", "R", "L", "Ke", "KT", "c_m", "gear_ratios", "final_drive"):
            copied[name] = _plant_attr(plant_params, name)
        copied["J_m"] = _plant_attr(plant_params, "J1") + _plant_attr(plant_params, "J2")
        copied["gear_ratios"] = tuple(copied["gear_ratios"])
        return cls.from_mapping({**copied, **overrides})

    def replace(self, **changes: Any) -> ControllerParameters:
        """A copy with `changes` applied and validated (``t_D`` allowed, as in from_mapping)."""
        current = self.as_dict()
        if T_D_ALIAS in changes:
            for name in ("t_release", "t_speed", "t_reinstate"):
                current.pop(name)
        return ControllerParameters.from_mapping({**current, **changes})

    def as_dict(self) -> dict[str, Any]:
        """Field name → value."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    # ----------------------------------------------------------------- derived values
    @property
    def n_gears(self) -> int:
        """Number of forward gears."""
        return len(self.gear_ratios)

    def total_ratio(self, gear: int) -> float:
        """i = i1(g)·i2 [-] of gear `gear` in 1..n_gears (synchronous speed ω1 = i·ω_f)."""
        if isinstance(gear, bool) or not isinstance(gear, int) or not 1 <= gear <= self.n_gears:
            raise ControllerParameterError(
                f"gear must be an integer in 1..{self.n_gears}, got {gear!r}"
            )
        return self.gear_ratios[gear - 1] * self.final_drive

    @property
    def max_torque(self) -> float:
        """Torque-reference limit KT·I_max [N·m]."""
        return self.KT * self.I_max

    @property
    def current_gains(self) -> tuple[float, float]:
        """(Kp [V/A], Ki [V/(A·s)]) = (L·ω_c, R·ω_c): the PI zero cancels the RL pole R/L."""
        return self.L * self.omega_c, self.R * self.omega_c

    @property
    def speed_gains(self) -> tuple[float, float]:
        """(Kp [N·m·s/rad], Ki [N·m/rad]) = (2ζω_s·J_m, ω_s²·J_m)."""
        return 2.0 * self.zeta * self.omega_s * self.J_m, self.omega_s**2 * self.J_m


def _plant_attr(plant_params: Any, name: str) -> Any:
    try:
        return getattr(plant_params, name)
    except AttributeError:
        raise ControllerParameterError(
            f"from_plant: the plant parameter object {type(plant_params).__name__} has no "
            f"attribute {name!r} (needs V_dc, I_max, R, L, Ke, KT, c_m, J1, J2, gear_ratios, "
            "final_drive)"
        ) from None


def _range_text(meta: Mapping[str, Any]) -> str:
    lo, hi, lo_incl = meta["minimum"], meta["maximum"], meta["min_inclusive"]
    return f"{'[' if lo_incl else '('}{lo:g}, {hi:g}{']' if math.isfinite(hi) else ')'}"


def _check_number(name: str, value: Any, meta: Mapping[str, Any]) -> float:
    unit = meta["unit"] or "1"
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ControllerParameterError(
            f"controller parameter {name} must be a real number in {unit}, "
            f"got {value!r} of type {type(value).__name__}"
        )
    value = float(value)
    lo, hi, lo_incl = meta["minimum"], meta["maximum"], meta["min_inclusive"]
    if not math.isfinite(value) or value < lo or (value == lo and not lo_incl) or value > hi:
        raise ControllerParameterError(
            f"controller parameter {name} = {value!r} {unit} is out of range: allowed "
            f"{_range_text(meta)}"
        )
    return value


def _check_scalar(f: dataclasses.Field, value: Any) -> float:
    return _check_number(repr(f.name), value, f.metadata)


def _check_tuple(f: dataclasses.Field, value: Any) -> tuple[float, ...]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence) or len(value) == 0:
        raise ControllerParameterError(
            f"controller parameter {f.name!r} must be a non-empty sequence of positive numbers "
            f"in {f.metadata['unit'] or '1'}, got {value!r}"
        )
    return tuple(_check_number(f"{f.name!r}[{k}]", v, f.metadata) for k, v in enumerate(value))


def parameter_table() -> list[dict[str, Any]]:
    """One row per parameter: name, default, unit, description, source, rationale, range."""
    return [
        {"name": f.name, "default": f.default, **dict(f.metadata)}
        for f in dataclasses.fields(ControllerParameters)
    ]
