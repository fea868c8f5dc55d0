"""Physical parameters of the clutchless-AMT electric vehicle, in SI units.

The paper's Table 1 is lost; the defaults are the engineering estimates of PHYSICS.md
section 4 (tag [E]) except where the paper states a value (tag [P]). Every field carries its
unit, a one-line description, its source and its allowed range in the dataclass metadata;
:func:`parameter_table` renders them for the docs and the FMU port declarations.

Angles are in radians (the cone angle of 6.5° is stored as 0.11345 rad).
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .errors import ParameterError

_PHYSICS = "PHYSICS.md §4"


def _param(
    default: float,
    unit: str,
    description: str,
    source: str = f"[E] {_PHYSICS}",
    *,
    minimum: float = 0.0,
    maximum: float = math.inf,
    min_inclusive: bool = False,
) -> Any:
    """A scalar parameter field with its unit, source and allowed range (min exclusive)."""
    return field(
        default=default,
        metadata={
            "unit": unit,
            "description": description,
            "source": source,
            "minimum": minimum,
            "maximum": maximum,
            "min_inclusive": min_inclusive,
        },
    )


@dataclass(frozen=True)
class PlantParameters:
    """All plant parameters. Construct with defaults, keywords, or :meth:`from_mapping`.

    Symbols follow the paper (eqs 1–15) and PHYSICS.md: index 1 motor rotor, 2 synchronizer
    element on the motor side (the paper's J2a), eq transmission at differential speed, 4/6
    wheel hubs, 5/7 the halves of the vehicle-equivalent inertia (J5 = J7 = M r_t²/2).
    """

    # --- DC-equivalent motor (eqs 1–2) ---
    V_dc: float = _param(360.0, "V", "DC supply voltage; the motor voltage obeys |V| <= V_dc")
    Ke: float = _param(0.5, "V.s/rad", "back-EMF constant (must equal KT in SI units)")
    KT: float = _param(0.5, "N.m/A", "torque constant (must equal Ke in SI units)")
    I_max: float = _param(600.0, "A", "motor current limit; |I| <= I_max")
    R: float = _param(0.025, "Ohm", "armature (line) resistance")
    L: float = _param(0.25e-3, "H", "armature (line) inductance; L/R = 10 ms")
    c_m: float = _param(0.002, "N.m.s/rad", "motor bearing and windage loss", min_inclusive=True)
    J1: float = _param(0.05, "kg.m2", "motor rotor inertia")

    # --- driveline (eqs 5–13) ---
    J2: float = _param(0.01, "kg.m2", "synchronizer-side inertia on the motor shaft (J2a)")
    K1: float = _param(1.0e4, "N.m/rad", "motor shaft stiffness")
    C1: float = _param(1.0, "N.m.s/rad", "motor shaft damping", min_inclusive=True)
    Jeq: float = _param(0.15, "kg.m2", "transmission inertia referred to differential speed")
    C_T: float = _param(
        0.1, "N.m.s/rad", "transmission viscous loss at differential speed", min_inclusive=True
    )
    K2: float = _param(1.0e4, "N.m/rad", "left half-shaft stiffness")
    C2: float = _param(20.0, "N.m.s/rad", "left half-shaft damping", min_inclusive=True)
    K4: float = _param(1.0e4, "N.m/rad", "right half-shaft stiffness")
    C4: float = _param(20.0, "N.m.s/rad", "right half-shaft damping", min_inclusive=True)
    J4: float = _param(1.0, "kg.m2", "left hub + wheel + tyre inertia")
    J6: float = _param(1.0, "kg.m2", "right hub + wheel + tyre inertia")
    K3: float = _param(1.5e4, "N.m/rad", "left tyre torsional stiffness (equivalent)")
    C3: float = _param(200.0, "N.m.s/rad", "left tyre torsional damping", min_inclusive=True)
    K5: float = _param(1.5e4, "N.m/rad", "right tyre torsional stiffness (equivalent)")
    C5: float = _param(200.0, "N.m.s/rad", "right tyre torsional damping", min_inclusive=True)

    # --- gearbox ---
    gear_ratios: tuple[float, ...] = field(
        default=(3.0, 2.0, 1.4, 1.0),
        metadata={
            "unit": "1",
            "description": "gearbox ratios i1(g), gear 1 first; strictly decreasing",
            "source": f"[E] {_PHYSICS} (Walker's ratio study not recoverable)",
            "minimum": 0.0,
            "maximum": math.inf,
            "min_inclusive": False,
        },
    )
    final_drive: float = _param(4.2, "1", "final drive ratio i2")

    # --- synchronizer (eq 14 and PHYSICS.md §2–3) ---
    mu_dynamic: float = _param(0.10, "1", "cone friction coefficient, sliding (mu_D)", maximum=1.0)
    mu_static: float = _param(0.12, "1", "cone friction coefficient, static (mu_S)", maximum=1.0)
    cone_radius: float = _param(0.040, "m", "mean cone radius R_C")
    cone_angle: float = _param(
        math.radians(6.5), "rad", "cone half angle alpha (6.5 deg)", maximum=math.pi / 2
    )
    free_fly_gap: float = _param(3.0e-3, "m", "sleeve travel from neutral to cone contact")
    mesh_position: float = _param(
        6.0e-3, "m", "sleeve position at which the dog teeth start to carry torque"
    )
    sleeve_travel: float = _param(9.0e-3, "m", "total sleeve travel, neutral to fully engaged")
    t_free_fly: float = _param(0.030, "s", "duration of the free fly, neutral to cone contact")
    t_hub: float = _param(
        0.020, "s", "ring release + hub engagement: 95 % of the rest of the travel after lock"
    )
    t_disengage: float = _param(
        0.030, "s", "sleeve return to neutral: 95 % of the travel (minimum disengage time)"
    )
    dog_release_torque: float = _param(
        5.0, "N.m", "dog-clutch torque below which the sleeve can be pulled out of gear"
    )
    lock_slip_tolerance: float = _param(
        1.0e-3, "rad/s", "slip below which a pressed cone locks at once (if the torque holds)"
    )
    neutral_tolerance: float = _param(
        0.1e-3, "m", "sleeve position at or below which the sleeve is in neutral"
    )

    # --- vehicle and road (eq 15) ---
    M: float = _param(1500.0, "kg", "vehicle mass")
    r_t: float = _param(0.30, "m", "tyre rolling radius")
    C_R: float = _param(0.012, "1", "rolling-resistance coefficient", min_inclusive=True)
    C_D: float = _param(0.30, "1", "aerodynamic drag coefficient", min_inclusive=True)
    A_V: float = _param(2.2, "m2", "frontal area", min_inclusive=True)
    rho: float = _param(1.2, "kg/m3", "air density", min_inclusive=True)
    g: float = _param(9.81, "m/s2", "gravitational acceleration")
    rolling_speed_scale: float = _param(
        0.01, "m/s", "speed scale of the tanh that makes rolling resistance sign-correct at rest"
    )

    # --- force engagement model (PHYSICS.md §7; used when engagement_model = 1) ---
    engagement_model: float = _param(
        1.0,
        "1",
        "sleeve and dog engagement: 0 = kinematic (timed servos, PHYSICS.md §3), "
        "1 = force (actuator, sleeve mass, teeth angles, PHYSICS.md §7)",
        "PHYSICS.md §7",
        maximum=1.0,
        min_inclusive=True,
    )
    sleeve_mass: float = _param(0.3, "kg", "sleeve + fork mass m_s", "[E] PHYSICS.md §7")
    sleeve_damping: float = _param(
        5.0, "N.s/m", "sleeve + fork viscous damping c_s", "[E] PHYSICS.md §7", min_inclusive=True
    )
    actuator_stiffness: float = _param(
        1.92e5,
        "N/m",
        "shift actuator position gain k_a (critically damped with actuator_damping for m_s; "
        "stall force k_a·error >= sleeve_force up to 768 N at the teeth tips)",
        "[E] camt choice, PHYSICS.md §7",
    )
    actuator_damping: float = _param(
        480.0,
        "N.s/m",
        "shift actuator velocity gain c_a (2·sqrt(k_a m_s): critically damped)",
        "[E] camt choice, PHYSICS.md §7",
        min_inclusive=True,
    )
    detent_force: float = _param(
        60.0, "N", "neutral detent force amplitude F_d", "[E] PHYSICS.md §7", min_inclusive=True
    )
    detent_width: float = _param(1.0e-3, "m", "neutral detent half width x_d", "[E] PHYSICS.md §7")
    teeth_position: float = _param(
        5.0e-3, "m", "sleeve position x_t where the engagement-teeth tips meet", "[E] PHYSICS.md §7"
    )
    teeth_count: float = _param(
        36.0, "1", "number of engagement teeth N (pitch 2π/N)", "[E] PHYSICS.md §7"
    )
    teeth_radius: float = _param(
        0.045, "m", "mean radius r_t,e of the engagement teeth", "[E] PHYSICS.md §7"
    )
    teeth_backlash: float = _param(
        math.radians(1.5),
        "rad",
        "engaged backlash b = width of the entry window (1.5 deg)",
        "[E] PHYSICS.md §7",
    )
    chamfer_angle: float = _param(
        math.radians(57.5),
        "rad",
        "chamfer roof half-angle gamma from the axial (57.5 deg)",
        "[E] PHYSICS.md §7",
        maximum=math.pi / 2,
    )
    flat_tip_width: float = _param(
        math.radians(0.8),
        "rad",
        "flat tip zone f where the tips block (tooth-on-tooth, 0.8 deg)",
        "[E] PHYSICS.md §7",
        min_inclusive=True,
    )
    mu_dog: float = _param(
        0.10, "1", "flank friction coefficient of the dog teeth", "[E] PHYSICS.md §7",
        maximum=1.0, min_inclusive=True,
    )  # fmt: skip
    back_taper: float = _param(
        math.radians(3.0),
        "rad",
        "back-taper angle beta of the dog flanks (3 deg)",
        "[E] PHYSICS.md §7",
        maximum=math.pi / 2,
        min_inclusive=True,
    )
    dog_angle_initial: float = _param(
        0.0,
        "rad",
        "relative angle delta_g of every gear's engagement teeth at the start (0 = aligned with "
        "the entry window; pitch/2 = tooth-on-tooth)",
        "camt choice, PHYSICS.md §7",
        maximum=2.0 * math.pi,
        min_inclusive=True,
    )

    allow_ke_kt_mismatch: bool = field(
        default=False,
        metadata={
            "unit": "",
            "description": "accept Ke != KT (breaks the energy balance; for negative tests only)",
            "source": "PHYSICS.md §6 invariant 2",
        },
    )

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name == "gear_ratios":
                object.__setattr__(self, f.name, _check_ratios(getattr(self, f.name)))
            elif f.name == "allow_ke_kt_mismatch":
                if not isinstance(self.allow_ke_kt_mismatch, bool):
                    raise ParameterError(
                        f"parameter 'allow_ke_kt_mismatch' must be true or false, "
                        f"got {self.allow_ke_kt_mismatch!r}"
                    )
            else:
                object.__setattr__(self, f.name, _check_scalar(f, getattr(self, f.name)))
        self._check_relations()

    def _check_relations(self) -> None:
        if not self.allow_ke_kt_mismatch and not math.isclose(
            self.Ke, self.KT, rel_tol=1e-12, abs_tol=0.0
        ):
            raise ParameterError(
                f"parameters 'Ke' = {self.Ke!r} V.s/rad and 'KT' = {self.KT!r} N.m/A must be "
                "equal in SI units (energy conservation of the motor, PHYSICS.md §2); "
                "set allow_ke_kt_mismatch=True only to study an inconsistent motor"
            )
        if self.mu_static < self.mu_dynamic:
            raise ParameterError(
                f"parameter 'mu_static' = {self.mu_static!r} must be >= 'mu_dynamic' = "
                f"{self.mu_dynamic!r} (static friction is never below sliding friction)"
            )
        if not self.free_fly_gap < self.mesh_position < self.sleeve_travel:
            raise ParameterError(
                "sleeve geometry must satisfy 0 < free_fly_gap < mesh_position < sleeve_travel, "
                f"got free_fly_gap = {self.free_fly_gap!r} m, mesh_position = "
                f"{self.mesh_position!r} m, sleeve_travel = {self.sleeve_travel!r} m"
            )
        if self.engagement_model not in (0.0, 1.0):
            raise ParameterError(
                f"parameter 'engagement_model' = {self.engagement_model!r} must be 0 (kinematic) "
                "or 1 (force)"
            )
        if self.engagement_model == 1.0:
            self._check_force_model()
        if self.neutral_tolerance >= self.free_fly_gap:
            raise ParameterError(
                f"parameter 'neutral_tolerance' = {self.neutral_tolerance!r} m must be below "
                f"'free_fly_gap' = {self.free_fly_gap!r} m"
            )

    def _check_force_model(self) -> None:
        """PHYSICS.md §7 geometry: x_c < x_t < x_e, whole teeth, window + flat tip < pitch."""
        if not self.free_fly_gap < self.teeth_position < self.sleeve_travel:
            raise ParameterError(
                "sleeve geometry must satisfy free_fly_gap < teeth_position < sleeve_travel, got "
                f"free_fly_gap = {self.free_fly_gap!r} m, teeth_position = "
                f"{self.teeth_position!r} m, sleeve_travel = {self.sleeve_travel!r} m"
            )
        if self.teeth_count != math.floor(self.teeth_count):
            raise ParameterError(
                f"parameter 'teeth_count' = {self.teeth_count!r} must be a whole number"
            )
        pitch = 2.0 * math.pi / self.teeth_count
        if not self.teeth_backlash + self.flat_tip_width < pitch:
            raise ParameterError(
                f"teeth_backlash + flat_tip_width = "
                f"{self.teeth_backlash + self.flat_tip_width!r} rad must be below the pitch "
                f"2*pi/teeth_count = {pitch!r} rad"
            )
        if self.detent_width >= self.free_fly_gap:
            raise ParameterError(
                f"parameter 'detent_width' = {self.detent_width!r} m must be below "
                f"'free_fly_gap' = {self.free_fly_gap!r} m"
            )

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_mapping(cls, overrides: Mapping[str, Any] | None = None) -> PlantParameters:
        """Defaults with `overrides` applied; every name, type, value and range is checked.

        Raises :class:`ParameterError` naming the field, the value and the allowed range.
        """
        overrides = dict(overrides or {})
        known = {f.name for f in dataclasses.fields(cls)}
        for name in overrides:
            if not isinstance(name, str) or name not in known:
                close = difflib.get_close_matches(str(name), sorted(known), n=3)
                hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
                raise ParameterError(f"unknown plant parameter {name!r}{hint}")
        return cls(**overrides)

    def replace(self, **changes: Any) -> PlantParameters:
        """A copy with `changes` applied and validated (like :func:`dataclasses.replace`)."""
        return PlantParameters.from_mapping({**self.as_dict(), **changes})

    def as_dict(self) -> dict[str, Any]:
        """Field name → value (gear ratios as a tuple)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    # ----------------------------------------------------------------- derived values
    @property
    def n_gears(self) -> int:
        """Number of forward gears."""
        return len(self.gear_ratios)

    def total_ratio(self, gear: int) -> float:
        """i = i1(g)·i2 for gear `gear` in 1..n_gears (ω2 = i·ω3 when engaged)."""
        if isinstance(gear, bool) or not isinstance(gear, int) or not 1 <= gear <= self.n_gears:
            raise ParameterError(f"gear must be an integer in 1..{self.n_gears}, got {gear!r}")
        return self.gear_ratios[gear - 1] * self.final_drive

    @property
    def J5(self) -> float:
        """Left half of the vehicle-equivalent inertia, M·r_t²/2 [kg·m²]."""
        return 0.5 * self.M * self.r_t**2

    @property
    def J7(self) -> float:
        """Right half of the vehicle-equivalent inertia, M·r_t²/2 [kg·m²]."""
        return 0.5 * self.M * self.r_t**2

    def cone_torque_dynamic(self, axial_force: float) -> float:
        """Sliding cone torque T_c = μ_D R_C P / sin α [N·m] (eq 14) for axial force P [N]."""
        return self.mu_dynamic * self.cone_radius * axial_force / math.sin(self.cone_angle)

    def cone_torque_static(self, axial_force: float) -> float:
        """Static cone capacity μ_S R_C P / sin α [N·m] for axial force P [N]."""
        return self.mu_static * self.cone_radius * axial_force / math.sin(self.cone_angle)

    def effective_vehicle_inertia(self, gear: int) -> float:
        """i²(J1+J2) + Jeq + J4 + J6 + J5 + J7 [kg·m²] referred to the wheel (M_eff·r_t²)."""
        i = self.total_ratio(gear)
        return i**2 * (self.J1 + self.J2) + self.Jeq + self.J4 + self.J6 + self.J5 + self.J7


def _check_scalar(f: dataclasses.Field, value: Any) -> float:
    meta = f.metadata
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(
            f"parameter {f.name!r} must be a real number in {meta['unit'] or '1'}, "
            f"got {value!r} of type {type(value).__name__}"
        )
    value = float(value)
    lo, hi, lo_incl = meta["minimum"], meta["maximum"], meta["min_inclusive"]
    allowed = f"{'[' if lo_incl else '('}{lo:g}, {hi:g}{']' if math.isfinite(hi) else ')'}"
    if not math.isfinite(value):
        raise ParameterError(f"parameter {f.name!r} = {value!r} is not finite (allowed {allowed})")
    if value < lo or (value == lo and not lo_incl) or value > hi:
        raise ParameterError(
            f"parameter {f.name!r} = {value!r} {meta['unit']} is out of range: allowed {allowed}"
        )
    return value


def _check_ratios(value: Any) -> tuple[float, ...]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence) or len(value) == 0:
        raise ParameterError(
            f"parameter 'gear_ratios' must be a non-empty list of positive numbers, got {value!r}"
        )
    ratios = []
    for k, r in enumerate(value):
        if isinstance(r, bool) or not isinstance(r, int | float) or not math.isfinite(r) or r <= 0:
            raise ParameterError(
                f"parameter 'gear_ratios'[{k}] (gear {k + 1}) = {r!r} must be a finite number > 0"
            )
        ratios.append(float(r))
    if any(b >= a for a, b in itertools.pairwise(ratios)):
        raise ParameterError(
            f"parameter 'gear_ratios' = {ratios!r} must be strictly decreasing (gear 1 lowest)"
        )
    return tuple(ratios)


def parameter_table() -> list[dict[str, Any]]:
    """One row per parameter: name, default, unit, description, source, allowed range."""
    rows = []
    for f in dataclasses.fields(PlantParameters):
        rows.append({"name": f.name, "default": f.default, **dict(f.metadata)})
    return rows
