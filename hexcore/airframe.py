"""Airframe description: frozen dataclasses and a validating TOML loader.

One airframe file is the single source of physical parameters for the plant (truth
physics, sensors) and the companion (design model). Keys carry their units
(``mass_kg``, ``omega_max_rpm``); every value is range-checked; unknown keys are rejected.
Errors name the file, the key and the problem::

    AirframeError: hex.toml: body.mass_kg: must be > 0 (got -2.0)

Conventions (see docs/ARCHITECTURE.md): body frame FRD, rotor positions in metres in FRD,
``spin`` as seen from above ("cw" or "ccw"), thrust ``kF·ω²`` along -z_B and reaction
torque ``kM·ω²`` about z_B opposite to the spin, with ω in rpm as in seed 000.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hexcore.errors import AirframeError

__all__ = [
    "Airframe",
    "Body",
    "Motor",
    "Rotor",
    "Aero",
    "ImuSpec",
    "MagSpec",
    "BaroSpec",
    "GpsSpec",
    "RpmSpec",
    "Sensors",
    "load_airframe",
    "check_airframe",
    "builtin_airframes",
    "builtin_airframe_path",
    "DEFAULT_AIRFRAME",
    "PHYSICS_RATE_HZ",
    "CONTROL_RATE_HZ",
    "STEPS_PER_TIME_SCALE",
    "MAX_ROTORS",
]

DEFAULT_AIRFRAME = "hex-seed000"


# --------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class Body:
    mass_kg: float
    inertia_kg_m2: tuple[float, float, float, float, float, float]  # xx, yy, zz, xy, xz, yz

    @property
    def inertia_B_kg_m2(self) -> np.ndarray:
        """3×3 inertia matrix about the centre of mass, FRD axes."""
        xx, yy, zz, xy, xz, yz = self.inertia_kg_m2
        return np.array([[xx, -xy, -xz], [-xy, yy, -yz], [-xz, -yz, zz]])


@dataclass(frozen=True)
class Motor:
    omega_min_rpm: float  # idle speed of a running motor (an ESC can also stop it: 0 rpm)
    omega_max_rpm: float
    time_constant_s: float  # first-order lag of the speed to its command
    rotor_inertia_kg_m2: float  # spinning parts (propeller + bell): J_r of the motor ODE, gyroscopic terms
    #: the ESC's torque limit (N m); None: derived (:meth:`Airframe.motor_torque_max_Nm`)
    torque_max_Nm: float | None = None
    #: the largest braking (negative) torque the ESC applies, N m (active braking); 0: none,
    #: a rotor slows by its drag alone (seed 003: no regenerative braking)
    brake_torque_max_Nm: float = 0.0


@dataclass(frozen=True)
class Rotor:
    number: int  # 1-based, as in seed 000 fig. 3
    position_B_m: tuple[float, float, float]
    spin: str  # "cw" or "ccw" seen from above
    kf_N_per_rpm2: float
    km_Nm_per_rpm2: float

    @property
    def yaw_sign(self) -> float:
        """Sign of the reaction torque about +z_B (down): a cw rotor yaws the body ccw (-1)."""
        return -1.0 if self.spin == "cw" else 1.0


@dataclass(frozen=True)
class Aero:
    air_density_kg_m3: float
    drag_area_m2: tuple[float, float, float]  # projected area per body axis (seed 003 eq. 35)
    drag_coefficient: tuple[float, float, float]
    yaw_damping_Nm_s_per_rad: float  # aerodynamic damping of the body yaw rate
    rotor_drag_N_s_per_m_per_rpm: float  # blade-flapping/induced drag: F = -k·ω·v_perp per rotor


@dataclass(frozen=True)
class ImuSpec:
    rate_hz: float
    gyro_noise_density_rad_s_rthz: float
    gyro_bias_random_walk_rad_s2_rthz: float
    gyro_bias_initial_rad_s: float  # 1-sigma turn-on bias per axis
    accel_noise_density_m_s2_rthz: float
    accel_bias_random_walk_m_s3_rthz: float
    accel_bias_initial_m_s2: float


@dataclass(frozen=True)
class MagSpec:
    rate_hz: float
    noise_gauss: float
    field_intensity_gauss: float
    inclination_deg: float
    declination_deg: float


@dataclass(frozen=True)
class BaroSpec:
    rate_hz: float
    noise_m: float
    bias_random_walk_m_rthz: float


@dataclass(frozen=True)
class GpsSpec:
    rate_hz: float
    latency_s: float
    horizontal_noise_m: float
    vertical_noise_m: float
    drift_sigma_m: float  # Gauss-Markov position error, 1-sigma per axis
    drift_time_constant_s: float
    velocity_noise_m_s: float


@dataclass(frozen=True)
class RpmSpec:
    enabled: bool  # per-motor rpm telemetry (off by default: detection must work from the IMU)
    rate_hz: float
    noise_fraction: float
    latency_s: float


@dataclass(frozen=True)
class Sensors:
    imu: ImuSpec
    mag: MagSpec
    baro: BaroSpec
    gps: GpsSpec
    rpm: RpmSpec


@dataclass(frozen=True)
class Airframe:
    name: str
    description: str
    source: str  # path of the file it was loaded from
    gravity_m_s2: float
    body: Body
    motor: Motor
    aero: Aero
    sensors: Sensors
    rotors: tuple[Rotor, ...] = field(default_factory=tuple)
    #: Non-empty: the file reproduces a paper whose body is outside the physical bounds of
    #: :func:`check_airframe` (which bound, and why it is kept), e.g. seed 004's 1.24 kg·m²
    #: on a 0.1 m arm. Only ``"gyration"`` is recognised; every other bound still applies.
    paper_exemption: str = ""

    @property
    def n_rotors(self) -> int:
        return len(self.rotors)

    @property
    def mass_kg(self) -> float:
        return self.body.mass_kg

    @property
    def weight_N(self) -> float:
        return self.body.mass_kg * self.gravity_m_s2

    @property
    def kf_N_per_rpm2(self) -> np.ndarray:
        return np.array([r.kf_N_per_rpm2 for r in self.rotors])

    @property
    def km_Nm_per_rpm2(self) -> np.ndarray:
        return np.array([r.km_Nm_per_rpm2 for r in self.rotors])

    @property
    def positions_B_m(self) -> np.ndarray:
        return np.array([r.position_B_m for r in self.rotors])

    @property
    def yaw_signs(self) -> np.ndarray:
        return np.array([r.yaw_sign for r in self.rotors])

    @property
    def motor_torque_max_Nm(self) -> float:
        """The motors' torque limit τ_max (N m): ``motor.torque_max_Nm``, or when the file has
        none the least torque with which today's first-order lag is never limited from above:
        the drag torque at top speed plus the torque of the lag's largest acceleration,
        ``max kM · ω_max² + J_r · ω_max[rad/s] / τ`` (docs/plant.md, "Motors")."""
        mo = self.motor
        if mo.torque_max_Nm is not None:
            return float(mo.torque_max_Nm)
        w = mo.omega_max_rpm
        return float(np.max(self.km_Nm_per_rpm2) * w * w
                     + mo.rotor_inertia_kg_m2 * w * (2.0 * math.pi / 60.0) / mo.time_constant_s)

    @property
    def max_thrust_N(self) -> float:
        return float(np.sum(self.kf_N_per_rpm2) * self.motor.omega_max_rpm**2)

    @property
    def thrust_to_weight(self) -> float:
        return self.max_thrust_N / self.weight_N

    def check_motor_numbers(self, motors, what: str = "motor") -> tuple[int, ...]:
        """Validate 1-based motor numbers: in range, no repeats. Returns them sorted."""
        out = []
        for m in motors:
            if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or float(m) != int(m):
                raise AirframeError(f"{what} number {m!r} is not an integer")
            m = int(m)
            if not 1 <= m <= self.n_rotors:
                raise AirframeError(
                    f"{what} {m} out of range: airframe {self.name!r} has motors 1..{self.n_rotors}"
                )
            if m in out:
                raise AirframeError(f"{what} {m} given twice")
            out.append(m)
        return tuple(sorted(out))


# --------------------------------------------------------------------------- validation
# Each field: (key, kind, check) where kind is "float", "int", "bool", "str", ("vec", n)
# and check is a (predicate, description) pair or None.
_POS = (lambda v: v > 0, "must be > 0")
_NONNEG = (lambda v: v >= 0, "must be >= 0")
_FRAC = (lambda v: 0 <= v < 1, "must be in [0, 1)")


def _inrange(lo, hi):
    return (lambda v: lo <= v <= hi, f"must be in [{lo}, {hi}]")


_SECTION_FIELDS: dict[str, list[tuple[str, Any, Any]]] = {
    "body": [("mass_kg", "float", _POS)],
    "body.inertia_kg_m2": [
        ("xx", "float", _POS),
        ("yy", "float", _POS),
        ("zz", "float", _POS),
        ("xy", "float?", None),
        ("xz", "float?", None),
        ("yz", "float?", None),
    ],
    "motor": [
        ("omega_min_rpm", "float", _NONNEG),
        ("omega_max_rpm", "float", _POS),
        ("time_constant_s", "float", _POS),
        ("rotor_inertia_kg_m2", "float", _NONNEG),
        ("torque_max_Nm", "float*", _POS),  # optional: absent = derived from the other keys
        ("brake_torque_max_Nm", "float?", _NONNEG),  # optional: absent = 0, no braking
    ],
    "aero": [
        ("air_density_kg_m3", "float", _POS),
        ("drag_area_m2", ("vec", 3), _NONNEG),
        ("drag_coefficient", ("vec", 3), _NONNEG),
        ("yaw_damping_Nm_s_per_rad", "float", _NONNEG),
        ("rotor_drag_N_s_per_m_per_rpm", "float", _NONNEG),
    ],
    "sensors.imu": [
        ("rate_hz", "float", _inrange(1, 10000)),
        ("gyro_noise_density_rad_s_rthz", "float", _NONNEG),
        ("gyro_bias_random_walk_rad_s2_rthz", "float", _NONNEG),
        ("gyro_bias_initial_rad_s", "float", _NONNEG),
        ("accel_noise_density_m_s2_rthz", "float", _NONNEG),
        ("accel_bias_random_walk_m_s3_rthz", "float", _NONNEG),
        ("accel_bias_initial_m_s2", "float", _NONNEG),
    ],
    "sensors.mag": [
        ("rate_hz", "float", _inrange(0.1, 1000)),
        ("noise_gauss", "float", _NONNEG),
        ("field_intensity_gauss", "float", _POS),
        ("inclination_deg", "float", _inrange(-90, 90)),
        ("declination_deg", "float", _inrange(-180, 180)),
    ],
    "sensors.baro": [
        ("rate_hz", "float", _inrange(0.1, 1000)),
        ("noise_m", "float", _NONNEG),
        ("bias_random_walk_m_rthz", "float", _NONNEG),
    ],
    "sensors.gps": [
        ("rate_hz", "float", _inrange(0.1, 100)),
        ("latency_s", "float", _inrange(0, 2)),
        ("horizontal_noise_m", "float", _NONNEG),
        ("vertical_noise_m", "float", _NONNEG),
        ("drift_sigma_m", "float", _NONNEG),
        ("drift_time_constant_s", "float", _POS),
        ("velocity_noise_m_s", "float", _NONNEG),
    ],
    "sensors.rpm": [
        ("enabled", "bool", None),
        ("rate_hz", "float", _inrange(1, 10000)),
        ("noise_fraction", "float", _FRAC),
        ("latency_s", "float", _inrange(0, 1)),
    ],
    "rotor": [
        ("position_B_m", ("vec", 3), None),
        ("spin", "str", (lambda v: v in ("cw", "ccw"), 'must be "cw" or "ccw"')),
        ("kf_N_per_rpm2", "float", _POS),
        ("km_Nm_per_rpm2", "float", _POS),
    ],
}

#: Seeds that give rotor speeds in rad/s (seed 003) may write these keys instead of the rpm
#: ones; the loader converts them once, on reading (ω_rpm = ω_rad_s · 60/2π,
#: k_per_rpm² = k_per_(rad/s)² · (2π/60)²), so everything downstream stays in rpm. Giving both
#: spellings of one key is an error.
_RAD_S_ALIASES: dict[str, dict[str, tuple[str, float]]] = {
    "motor": {"omega_min_rad_s": ("omega_min_rpm", 30.0 / math.pi),
              "omega_max_rad_s": ("omega_max_rpm", 30.0 / math.pi)},
    "rotor": {"kf_N_s2_per_rad2": ("kf_N_per_rpm2", (math.pi / 30.0) ** 2),
              "km_Nm_s2_per_rad2": ("km_Nm_per_rpm2", (math.pi / 30.0) ** 2)},
}
#: Most rotors an airframe may have (seed 003's vehicle A has 16).
MAX_ROTORS = 16

_TOP_KEYS = {"schema", "name", "description", "gravity_m_s2", "body", "motor", "aero",
             "sensors", "rotor", "paper_exemption"}
_SENSOR_KEYS = ("imu", "mag", "baro", "gps", "rpm")


class _Ctx:
    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, problem: str):
        raise AirframeError(f"{self.source}: {key}: {problem}")


def _as_float(ctx: _Ctx, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        ctx.fail(key, f"must be a number (got {v!r})")
    v = float(v)
    if not math.isfinite(v):
        ctx.fail(key, f"must be finite (got {v})")
    return v


def _read_section(ctx: _Ctx, prefix: str, table: Any, schema_name: str | None = None) -> dict:
    """A TOML table as typed values (numbers finite floats); unknown and missing keys fail.

    The range checks of each key are :func:`_check_section`'s, run on the built airframe."""
    spec = _SECTION_FIELDS[schema_name or prefix]
    if not isinstance(table, dict):
        ctx.fail(prefix, f"must be a table (got {type(table).__name__})")
    table = _convert_rad_s(ctx, prefix, table, _RAD_S_ALIASES.get(schema_name or prefix, {}))
    known = {k for k, _, _ in spec}
    nested = {s.split(".", 1)[1] for s in _SECTION_FIELDS if s.startswith(prefix + ".")}
    for k in table:
        if k not in known and k not in nested:
            ctx.fail(f"{prefix}.{k}", f"unknown key (known: {', '.join(sorted(known | nested))})")
    out: dict[str, Any] = {}
    for key, kind, _check in spec:
        if key not in table:
            if isinstance(kind, str) and kind.endswith("?"):
                out[key] = 0.0
                continue
            if isinstance(kind, str) and kind.endswith("*"):
                out[key] = None  # optional with a derived default
                continue
            ctx.fail(f"{prefix}.{key}", "missing")
        out[key] = _typed(ctx, f"{prefix}.{key}", kind, table[key])
    return out


def _convert_rad_s(ctx: _Ctx, prefix: str, table: dict, aliases: dict) -> dict:
    """``table`` with its rad/s keys (:data:`_RAD_S_ALIASES`) replaced by the rpm ones."""
    if not any(k in table for k in aliases):
        return table
    out = dict(table)
    for alias, (key, factor) in aliases.items():
        if alias not in out:
            continue
        if key in out:
            ctx.fail(f"{prefix}.{alias}", f"given together with {prefix}.{key}: give one")
        out[key] = _as_float(ctx, f"{prefix}.{alias}", out.pop(alias)) * factor
    return out


def _typed(ctx: _Ctx, full: str, kind: Any, v: Any) -> Any:
    if v is None and isinstance(kind, str) and kind.endswith("*"):
        return None
    base = kind.rstrip("?*") if isinstance(kind, str) else kind
    if base == "float":
        return _as_float(ctx, full, v)
    if base == "bool":
        if not isinstance(v, (bool, np.bool_)):
            ctx.fail(full, f"must be true or false (got {v!r})")
        return bool(v)
    if base == "str":
        if not isinstance(v, str):
            ctx.fail(full, f"must be a string (got {v!r})")
        return v
    n = base[1]
    if not isinstance(v, (list, tuple)) or len(v) != n:
        ctx.fail(full, f"must be a list of {n} numbers (got {v!r})")
    return tuple(_as_float(ctx, f"{full}[{i}]", x) for i, x in enumerate(v))


def _check_section(ctx: _Ctx, prefix: str, values: dict, schema_name: str | None = None) -> None:
    """Types and per-key ranges of one section (also for an airframe built in code)."""
    for key, kind, check in _SECTION_FIELDS[schema_name or prefix]:
        full = f"{prefix}.{key}"
        v = _typed(ctx, full, kind, values[key])
        if check is None or v is None:
            continue
        pred, desc = check
        for x in (v if isinstance(v, tuple) else (v,)):
            if not pred(x):
                ctx.fail(full, f"{desc} (got {v!r})")


def _sections(af: Airframe):
    """(prefix, schema, values) of every section of an airframe, as the file spells them."""
    xx, yy, zz, xy, xz, yz = af.body.inertia_kg_m2
    yield "body", None, {"mass_kg": af.body.mass_kg}
    yield "body.inertia_kg_m2", None, {"xx": xx, "yy": yy, "zz": zz, "xy": xy, "xz": xz,
                                       "yz": yz}
    yield "motor", None, asdict(af.motor)
    yield "aero", None, asdict(af.aero)
    for name in _SENSOR_KEYS:
        yield f"sensors.{name}", None, asdict(getattr(af.sensors, name))
    for r in af.rotors:
        yield f"rotor[{r.number}]", "rotor", {"position_B_m": r.position_B_m, "spin": r.spin,
                                              "kf_N_per_rpm2": r.kf_N_per_rpm2,
                                              "km_Nm_per_rpm2": r.km_Nm_per_rpm2}


def _parse(data: dict, source: str, physics_rate_hz: float | None,
           control_rate_hz: float | None) -> Airframe:
    ctx = _Ctx(source)
    for k in data:
        if k not in _TOP_KEYS:
            ctx.fail(k, f"unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    for k in ("schema", "name", "gravity_m_s2", "body", "motor", "aero", "sensors", "rotor"):
        if k not in data:
            ctx.fail(k, "missing")
    if isinstance(data["schema"], bool) or data["schema"] != 1:
        ctx.fail("schema", f"unsupported schema version {data['schema']!r} (this hexftc reads 1)")
    name = data["name"]
    if not isinstance(name, str) or not name:
        ctx.fail("name", "must be a non-empty string")
    description = data.get("description", "")
    if not isinstance(description, str):
        ctx.fail("description", "must be a string")
    g = _as_float(ctx, "gravity_m_s2", data["gravity_m_s2"])
    exemption = data.get("paper_exemption", "")
    if not isinstance(exemption, str) or (exemption and not exemption.startswith("gyration:")):
        ctx.fail("paper_exemption", 'must be "gyration: <why>" (the only bound a paper may '
                 "lift) or absent")

    body_t = _read_section(ctx, "body", data["body"])
    if "inertia_kg_m2" not in data["body"]:
        ctx.fail("body.inertia_kg_m2", "missing")
    inertia = _read_section(ctx, "body.inertia_kg_m2", data["body"]["inertia_kg_m2"])
    I = (inertia["xx"], inertia["yy"], inertia["zz"], inertia["xy"], inertia["xz"], inertia["yz"])
    body = Body(mass_kg=body_t["mass_kg"], inertia_kg_m2=I)
    motor = Motor(**_read_section(ctx, "motor", data["motor"]))
    aero = Aero(**_read_section(ctx, "aero", data["aero"]))

    sens_t = data["sensors"]
    if not isinstance(sens_t, dict):
        ctx.fail("sensors", "must be a table")
    for k in sens_t:
        if k not in _SENSOR_KEYS:
            ctx.fail(f"sensors.{k}", f"unknown key (known: {', '.join(sorted(_SENSOR_KEYS))})")
    for k in _SENSOR_KEYS:
        if k not in sens_t:
            ctx.fail(f"sensors.{k}", "missing")
    sensors = Sensors(
        imu=ImuSpec(**_read_section(ctx, "sensors.imu", sens_t["imu"])),
        mag=MagSpec(**_read_section(ctx, "sensors.mag", sens_t["mag"])),
        baro=BaroSpec(**_read_section(ctx, "sensors.baro", sens_t["baro"])),
        gps=GpsSpec(**_read_section(ctx, "sensors.gps", sens_t["gps"])),
        rpm=RpmSpec(**_read_section(ctx, "sensors.rpm", sens_t["rpm"])),
    )

    rotors_t = data["rotor"]
    if not isinstance(rotors_t, list) or len(rotors_t) < 4:
        ctx.fail("rotor", "must be an array of at least 4 [[rotor]] tables")
    if len(rotors_t) > MAX_ROTORS:
        ctx.fail("rotor", f"at most {MAX_ROTORS} rotors supported (got {len(rotors_t)})")
    rotors = tuple(Rotor(number=i + 1, **_read_section(ctx, f"rotor[{i + 1}]", rt, "rotor"))
                   for i, rt in enumerate(rotors_t))
    af = Airframe(name=name, description=description, source=source, gravity_m_s2=g,
                  body=body, motor=motor, aero=aero, sensors=sensors, rotors=rotors,
                  paper_exemption=exemption)
    check_airframe(af, physics_rate_hz, control_rate_hz)
    return af


# --------------------------------------------------------------------------- physical bounds
#: The plant's default RK4 rate and control rate (``sitl_plant.config.PlantConfig``). The
#: loader checks every airframe at these rates; the plant checks again at the rates it runs.
PHYSICS_RATE_HZ = 1000.0
CONTROL_RATE_HZ = 250.0
#: Fewest RK4 steps any linear time scale of the plant may span (derivation in
#: :func:`check_airframe`).
STEPS_PER_TIME_SCALE = 4
#: The strongest mean wind the plant accepts (``sitl_plant.config.WindConfig``), m/s.
WIND_MAX_M_S = 60.0
#: Band of the body's principal radii of gyration, in arm lengths (see :func:`check_airframe`).
GYRATION_BAND = (0.05, 2.0)
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
#: Measurement ranges of the sensor classes the airframes model. The plant's noise is not
#: clipped, so a 1-sigma beyond the range describes no real sensor (and a huge one poisons
#: the autopilot's estimate): ±2000 °/s and ±16 g (ICM-42688-P, BMI088), ±8 G (HMC5883L),
#: a 30 km span (MS5611: 10-1200 mbar), u-blox's default 100 m position-accuracy mask (a
#: worse fix is not reported) and its 500 m/s velocity limit. Random walks are judged over
#: one hour of flight.
SENSOR_RANGES = {"gyro_rad_s": math.radians(2000.0), "accel_m_s2": 16 * 9.80665,
                 "mag_gauss": 8.0, "baro_m": 30000.0, "gps_m": 100.0, "gps_m_s": 500.0}
RANDOM_WALK_HORIZON_S = 3600.0


def check_airframe(af: Airframe, physics_rate_hz: float | None = PHYSICS_RATE_HZ,
                   control_rate_hz: float | None = CONTROL_RATE_HZ, *, imu: bool = True) -> None:
    """Reject an airframe that is physically impossible or that the plant cannot integrate.

    Raises :class:`AirframeError` ``"<file>: <key>: <problem>"`` for the first problem found.
    The loader runs this at the plant's default rates; ``sitl_plant.physics.Physics`` and
    ``Vehicle`` again at theirs (``None`` skips the checks that depend on a rate; ``imu=False``
    skips the IMU-rate check, for a plant given its own IMU rate). The bounds (docs/plant.md,
    "The airframe file: what the loader accepts and why"):

    * **Integrator.** The plant integrates with fixed-step RK4 at ``dt = 1/physics_rate_hz``.
      On a linear mode ``ẋ = λx`` one step multiplies ``x`` by ``R(z) = 1 + z + z²/2 + z³/6 +
      z⁴/24``, ``z = λ dt``: it diverges for real ``z < -2.785`` (a 0.3 ms motor lag at 1 kHz:
      ``z = -3.3``) and is inaccurate long before (at ``z = -1`` the step response of a lag is
      0.7 % off). Every linear(ised) time scale of the plant must therefore span at least
      ``STEPS_PER_TIME_SCALE = 4`` steps, ``|λ| dt <= 1/4``: the response is then within
      1.5e-5 of the step, and RK4 has an 11x margin to its stability limit. The time scales:
      the motor lag ``τ``; translational rotor drag ``m / (n k_rd ω_max)``; rotational
      damping ``I_min / (c_yaw + k_rd ω_max Σ|r_i|²)``; body drag at the largest airspeed,
      ``m / (ρ C_D A (v_t + v_wind))`` with ``v_t`` the terminal speed diving at full thrust
      and ``v_wind = WIND_MAX_M_S``; the gyroscopic coupling ``I_min / Σ J_r ω_max``; and a
      torqueless rotor's spin-down by its own drag, ``J_r / (2 kM ω_max)`` (ω in rad/s), which
      also rejects ``J_r = 0`` (the motor ODE ``J_r ω̇ = τ_m − kM ω²`` needs a rotor inertia).
    * **Physics.** Mass and inertia positive and finite, the inertia matrix positive definite
      with principal moments that satisfy the triangle inequality; every principal radius of
      gyration ``√(I/m)`` within ``GYRATION_BAND`` arm lengths ``L`` (the largest rotor
      distance from the z axis): above ``2 L`` there would be mass beyond any propeller tip,
      below ``0.05 L`` less than 0.5 % of the mass at the rotor hubs (motors alone weigh more);
      all rotors at ``ω_max`` lift more than the weight (it can hover) and at idle less (it can
      descend); a rotor's torque-to-thrust ratio ``kM/kF`` (a length) shorter than ``L`` (a
      blade's drag is smaller than its lift and acts inside the propeller radius); the rotors'
      spin inertia ``n J_r`` at most the body's ``I_zz`` (it is part of it); a given motor
      torque limit ``motor.torque_max_Nm`` positive and above the drag torque ``kM ω_max²`` of
      every rotor (else ``ω_max`` is out of reach).
    * **Sensors.** Noise and random walks finite, ``>= 0`` and within the measurement range
      of the sensor class (:data:`SENSOR_RANGES`: per sample, after an hour for random
      walks); the IMU rate divides the
      physics rate (a sample is a whole number of steps); mag, baro, GPS and rpm rates at most
      the control rate (a sensor frame carries one sample of each per tick).
    """
    ctx = _Ctx(af.source or af.name)
    g = _as_float(ctx, "gravity_m_s2", af.gravity_m_s2)
    if not 0 < g < 100:
        ctx.fail("gravity_m_s2", f"must be in (0, 100) (got {g})")
    for prefix, schema, values in _sections(af):
        _check_section(ctx, prefix, values, schema)

    body, mo = af.body, af.motor
    m = body.mass_kg
    I_B = body.inertia_B_kg_m2
    eig = np.linalg.eigvalsh(I_B)
    if eig.min() <= 0:
        ctx.fail("body.inertia_kg_m2", "inertia matrix must be positive definite")
    a, b, c = sorted(eig)
    if c > a + b + 1e-12 * c:
        ctx.fail("body.inertia_kg_m2", "violates the triangle inequality of principal moments")
    if mo.omega_max_rpm <= mo.omega_min_rpm:
        ctx.fail("motor.omega_max_rpm",
                 f"must exceed omega_min_rpm ({mo.omega_max_rpm} <= {mo.omega_min_rpm})")

    # geometry
    pos = af.positions_B_m
    for i in range(len(pos)):
        for j in range(i):
            if np.linalg.norm(pos[i] - pos[j]) < 1e-3:
                ctx.fail(f"rotor[{i + 1}].position_B_m",
                         f"duplicates the position of rotor[{j + 1}] {tuple(pos[j])}")
    arms = np.hypot(pos[:, 0], pos[:, 1])
    if np.any(arms < 1e-3):
        ctx.fail("rotor", "a rotor sits on the z axis through the centre of mass")
    i_arm = int(np.argmax(arms))
    L = float(arms[i_arm])
    arm_key = f"rotor[{i_arm + 1}].position_B_m"

    # body: a plausible radius of gyration about every principal axis
    lo, hi = GYRATION_BAND
    k = np.sqrt(eig / m)
    exempt = getattr(af, "paper_exemption", "").startswith("gyration:")
    if not exempt and not (k.min() >= lo * L and k.max() <= hi * L):
        bad = k.min() if k.min() < lo * L else k.max()
        ctx.fail(f"body.inertia_kg_m2 / body.mass_kg / {arm_key}",
                 f"radius of gyration sqrt(I/m) = {bad:.3g} m is {bad / L:.3g} arm lengths "
                 f"(L = {L:.3g} m); a multirotor's lies in [{lo:g}, {hi:g}] L "
                 f"(mass {m:.3g} kg, principal moments {', '.join(f'{e:.3g}' for e in eig)})")

    # thrust: it can hover and it can descend
    n = af.n_rotors
    kf = af.kf_N_per_rpm2
    W = m * g
    t_max = float(np.sum(kf)) * mo.omega_max_rpm * mo.omega_max_rpm  # inf, not OverflowError
    if not math.isfinite(t_max):
        ctx.fail("motor.omega_max_rpm", f"thrust at {mo.omega_max_rpm:g} rpm is not finite")
    if t_max <= W:
        ctx.fail("motor.omega_max_rpm / body.mass_kg",
                 f"all {n} rotors at {mo.omega_max_rpm:g} rpm give {t_max:.4g} N, not more "
                 f"than the weight {W:.4g} N of {m:g} kg: the vehicle cannot hover")
    t_idle = float(np.sum(kf)) * mo.omega_min_rpm * mo.omega_min_rpm
    if t_idle >= W:
        ctx.fail("motor.omega_min_rpm / body.mass_kg",
                 f"all {n} rotors at idle ({mo.omega_min_rpm:g} rpm) give {t_idle:.4g} N, not "
                 f"less than the weight {W:.4g} N of {m:g} kg: the vehicle cannot descend")
    for r in af.rotors:
        if r.km_Nm_per_rpm2 / r.kf_N_per_rpm2 > L:
            ctx.fail(f"rotor[{r.number}].km_Nm_per_rpm2",
                     f"kM/kF = {r.km_Nm_per_rpm2 / r.kf_N_per_rpm2:.3g} m exceeds the arm length "
                     f"{L:.3g} m: a propeller's torque-to-thrust ratio is shorter than its radius")
    if mo.torque_max_Nm is not None:
        km_max = float(np.max(af.km_Nm_per_rpm2))
        drag_max = km_max * mo.omega_max_rpm * mo.omega_max_rpm
        if mo.torque_max_Nm <= drag_max:
            ctx.fail("motor.torque_max_Nm",
                     f"{mo.torque_max_Nm:.4g} N m does not exceed the rotor drag torque "
                     f"kM omega_max^2 = {drag_max:.4g} N m at {mo.omega_max_rpm:g} rpm: the "
                     f"motor could never reach omega_max_rpm")
    j_sum = n * mo.rotor_inertia_kg_m2
    if j_sum > I_B[2, 2]:
        ctx.fail("motor.rotor_inertia_kg_m2",
                 f"{n} rotors x {mo.rotor_inertia_kg_m2:.3g} kg m^2 exceed the body's I_zz "
                 f"{I_B[2, 2]:.3g} kg m^2, which includes them")

    _check_sensor_ranges(ctx, af.sensors)
    if physics_rate_hz is not None:
        _check_integrable(ctx, af, float(physics_rate_hz), t_max + W, L, float(eig.min()), imu)
    if control_rate_hz is not None:
        cr = float(control_rate_hz)
        for s in ("mag", "baro", "gps", "rpm"):
            rate = getattr(af.sensors, s).rate_hz
            if rate > cr * (1 + 1e-9):
                ctx.fail(f"sensors.{s}.rate_hz",
                         f"{rate:g} Hz exceeds the {cr:g} Hz control rate: a sensor frame "
                         f"carries at most one sample per tick")


def _check_sensor_ranges(ctx: _Ctx, s: Sensors) -> None:
    """Every noise 1-sigma (per sample), random-walk drift (over an hour) and turn-on bias
    within the measurement range of its sensor class (:data:`SENSOR_RANGES`)."""
    R = SENSOR_RANGES
    hz = math.sqrt(RANDOM_WALK_HORIZON_S)
    imu_rt = math.sqrt(s.imu.rate_hz)  # white-noise density -> 1-sigma per sample
    checks = (
        ("sensors.imu.gyro_noise_density_rad_s_rthz", s.imu.gyro_noise_density_rad_s_rthz * imu_rt,
         R["gyro_rad_s"], "rad/s per sample"),
        ("sensors.imu.gyro_bias_random_walk_rad_s2_rthz",
         s.imu.gyro_bias_random_walk_rad_s2_rthz * hz, R["gyro_rad_s"], "rad/s in an hour"),
        ("sensors.imu.gyro_bias_initial_rad_s", s.imu.gyro_bias_initial_rad_s, R["gyro_rad_s"],
         "rad/s"),
        ("sensors.imu.accel_noise_density_m_s2_rthz",
         s.imu.accel_noise_density_m_s2_rthz * imu_rt, R["accel_m_s2"], "m/s^2 per sample"),
        ("sensors.imu.accel_bias_random_walk_m_s3_rthz",
         s.imu.accel_bias_random_walk_m_s3_rthz * hz, R["accel_m_s2"], "m/s^2 in an hour"),
        ("sensors.imu.accel_bias_initial_m_s2", s.imu.accel_bias_initial_m_s2, R["accel_m_s2"],
         "m/s^2"),
        ("sensors.mag.noise_gauss", s.mag.noise_gauss, R["mag_gauss"], "gauss"),
        ("sensors.mag.field_intensity_gauss", s.mag.field_intensity_gauss, R["mag_gauss"],
         "gauss"),
        ("sensors.baro.noise_m", s.baro.noise_m, R["baro_m"], "m"),
        ("sensors.baro.bias_random_walk_m_rthz", s.baro.bias_random_walk_m_rthz * hz,
         R["baro_m"], "m in an hour"),
        ("sensors.gps.horizontal_noise_m", s.gps.horizontal_noise_m, R["gps_m"], "m"),
        ("sensors.gps.vertical_noise_m", s.gps.vertical_noise_m, R["gps_m"], "m"),
        ("sensors.gps.drift_sigma_m", s.gps.drift_sigma_m, R["gps_m"], "m"),
        ("sensors.gps.velocity_noise_m_s", s.gps.velocity_noise_m_s, R["gps_m_s"], "m/s"),
    )
    for key, value, limit, unit in checks:
        if value > limit:
            ctx.fail(key, f"gives {value:.3g} {unit}, beyond the {limit:.3g} {unit.split()[0]} "
                          f"range of the sensor class (the plant does not clip its noise)")


def _check_integrable(ctx: _Ctx, af: Airframe, rate_hz: float, f_dive_N: float, L: float,
                      i_min: float, imu: bool) -> None:
    """The time scales of :func:`check_airframe`'s integrator bound, at ``rate_hz``."""
    dt = 1.0 / rate_hz
    k = STEPS_PER_TIME_SCALE
    lam_max = 1.0 / (k * dt) * (1 + 1e-9)  # (a bound met exactly passes despite rounding)
    at = f"at least {k} RK4 steps of the {rate_hz:g} Hz plant ({k * dt:.3g} s)"
    mo, aero, m, n = af.motor, af.aero, af.body.mass_kg, af.n_rotors
    if mo.time_constant_s * lam_max < 1.0:
        ctx.fail("motor.time_constant_s",
                 f"{mo.time_constant_s:.3g} s is too short: the motor lag must span {at}; "
                 f"RK4 diverges below {dt / 2.785:.2g} s")
    w_max = mo.omega_max_rpm
    lam = n * aero.rotor_drag_N_s_per_m_per_rpm * w_max / m
    if lam > lam_max:
        ctx.fail("aero.rotor_drag_N_s_per_m_per_rpm",
                 f"rotor drag damps the velocity with time scale {1 / lam:.3g} s at omega_max "
                 f"(body.mass_kg {m:g} kg); it must be {at}")
    r2 = float(np.sum(af.positions_B_m**2))
    c_yaw = aero.yaw_damping_Nm_s_per_rad
    c_rot = aero.rotor_drag_N_s_per_m_per_rpm * w_max * r2
    lam = (c_yaw + c_rot) / i_min
    if lam > lam_max:
        key = ("aero.yaw_damping_Nm_s_per_rad" if c_yaw >= c_rot
               else "aero.rotor_drag_N_s_per_m_per_rpm")
        ctx.fail(key, f"rotational damping {c_yaw + c_rot:.3g} N m s/rad on the smallest "
                      f"principal moment {i_min:.3g} kg m^2 (body.inertia_kg_m2) has time scale "
                      f"{1 / lam:.3g} s; it must be {at}")
    for j in range(3):
        c = 0.5 * aero.air_density_kg_m3 * aero.drag_coefficient[j] * aero.drag_area_m2[j]
        if c <= 0:
            continue
        v_t = math.sqrt(f_dive_N / c)  # terminal speed diving at full thrust
        lam = 2.0 * c * (v_t + WIND_MAX_M_S) / m
        if lam > lam_max:
            ctx.fail(f"aero.drag_coefficient[{j}] x aero.drag_area_m2[{j}] x "
                     f"aero.air_density_kg_m3",
                     f"body drag 1/2 rho C_D A = {c:.3g} kg/m has time scale {1 / lam:.3g} s at "
                     f"{v_t + WIND_MAX_M_S:.3g} m/s airspeed (terminal dive {v_t:.3g} m/s + "
                     f"{WIND_MAX_M_S:g} m/s wind, body.mass_kg {m:g} kg); it must be {at}")
    # motor ODE J_r ω̇ = τ_m − kM ω²: with no torque (a stopped or failed motor) the rotor
    # slows by its drag alone, linearised rate 2 kM ω / J_r (ω in rad/s), largest at ω_max
    km_max = float(np.max(af.km_Nm_per_rpm2))
    j_r = mo.rotor_inertia_kg_m2
    lam = (2.0 * km_max * w_max / (j_r * RPM_TO_RAD_S)) if j_r > 0 else math.inf
    if lam > lam_max:
        ctx.fail("motor.rotor_inertia_kg_m2",
                 f"{j_r:.3g} kg m^2 is too small: a torqueless rotor slows by its drag "
                 f"(kM {km_max:.3g} N m/rpm^2) with time scale {1 / lam:.3g} s at "
                 f"{w_max:g} rpm; it must be {at}")
    h = n * mo.rotor_inertia_kg_m2 * w_max * RPM_TO_RAD_S
    if h / i_min > lam_max:
        ctx.fail("motor.rotor_inertia_kg_m2",
                 f"the rotors' angular momentum {h:.3g} N m s couples the body rates with time "
                 f"scale {i_min / h:.3g} s (smallest principal moment {i_min:.3g} kg m^2); it "
                 f"must be {at}")
    if imu:
        r = af.sensors.imu.rate_hz
        dec = rate_hz / r
        if dec < 1 - 1e-9 or abs(dec - round(dec)) > 1e-9:
            ctx.fail("sensors.imu.rate_hz",
                     f"{r:g} Hz must divide the {rate_hz:g} Hz physics rate (each IMU sample "
                     f"averages a whole number of RK4 steps)")


# --------------------------------------------------------------------------- loading
def builtin_airframes() -> list[str]:
    """Names of the airframes shipped inside the package."""
    root = resources.files("hexcore") / "airframes"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def builtin_airframe_path(name: str) -> Path:
    root = resources.files("hexcore") / "airframes"
    p = root / f"{name}.toml"
    if not p.is_file():
        raise AirframeError(
            f"{name}: no such airframe file, and no built-in airframe of that name "
            f"(built-in: {', '.join(builtin_airframes())})"
        )
    return Path(str(p))


def load_airframe(path_or_name: str | Path | None = None, *,
                  physics_rate_hz: float | None = PHYSICS_RATE_HZ,
                  control_rate_hz: float | None = CONTROL_RATE_HZ) -> Airframe:
    """Load and validate an airframe: a path to a TOML file, or a built-in name.

    ``None`` loads the default seed 000 hexarotor. Every key is checked (:func:`check_airframe`)
    at the plant's default rates, or at ``physics_rate_hz`` / ``control_rate_hz`` (``None``
    skips the checks that depend on them). Any problem is one :class:`AirframeError` line
    naming the file and the key.
    """
    if path_or_name is None:
        path_or_name = DEFAULT_AIRFRAME
    p = Path(path_or_name)
    if not p.is_file():
        if p.suffix == "" and "/" not in str(path_or_name):
            p = builtin_airframe_path(str(path_or_name))
        else:
            raise AirframeError(f"{path_or_name}: no such airframe file")
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise AirframeError(f"{p}: cannot read: {e.strerror or e}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise AirframeError(f"{p}: not UTF-8 text (byte 0x{raw[e.start]:02x} at offset "
                            f"{e.start}); an airframe file is TOML") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise AirframeError(f"{p}: not valid TOML: {e}") from None
    return _parse(data, str(p), physics_rate_hz, control_rate_hz)


def airframe_to_dict(obj: Any) -> Any:
    """Plain-data view of an airframe (for JSON reports)."""
    if is_dataclass(obj):
        return {f.name: airframe_to_dict(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, tuple):
        return [airframe_to_dict(x) for x in obj]
    return obj
