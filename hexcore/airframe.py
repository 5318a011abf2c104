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
from dataclasses import dataclass, field, fields, is_dataclass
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
    "builtin_airframes",
    "builtin_airframe_path",
    "DEFAULT_AIRFRAME",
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
    rotor_inertia_kg_m2: float  # spinning parts (propeller + bell), for gyroscopic terms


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

_TOP_KEYS = {"schema", "name", "description", "gravity_m_s2", "body", "motor", "aero",
             "sensors", "rotor"}
_SENSOR_KEYS = {"imu", "mag", "baro", "gps", "rpm"}


class _Ctx:
    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, problem: str):
        raise AirframeError(f"{self.source}: {key}: {problem}")


def _as_float(ctx: _Ctx, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        ctx.fail(key, f"must be a number (got {v!r})")
    v = float(v)
    if not math.isfinite(v):
        ctx.fail(key, f"must be finite (got {v})")
    return v


def _read_section(ctx: _Ctx, prefix: str, table: Any, schema_name: str | None = None) -> dict:
    spec = _SECTION_FIELDS[schema_name or prefix]
    if not isinstance(table, dict):
        ctx.fail(prefix, f"must be a table (got {type(table).__name__})")
    known = {k for k, _, _ in spec}
    nested = {s.split(".", 1)[1] for s in _SECTION_FIELDS if s.startswith(prefix + ".")}
    for k in table:
        if k not in known and k not in nested:
            ctx.fail(f"{prefix}.{k}", f"unknown key (known: {', '.join(sorted(known | nested))})")
    out: dict[str, Any] = {}
    for key, kind, check in spec:
        full = f"{prefix}.{key}"
        optional = isinstance(kind, str) and kind.endswith("?")
        if key not in table:
            if optional:
                out[key] = 0.0
                continue
            ctx.fail(full, "missing")
        v = table[key]
        base = kind.rstrip("?") if isinstance(kind, str) else kind
        if base == "float":
            v = _as_float(ctx, full, v)
            vals = [v]
        elif base == "bool":
            if not isinstance(v, bool):
                ctx.fail(full, f"must be true or false (got {v!r})")
            vals = []
        elif base == "str":
            if not isinstance(v, str):
                ctx.fail(full, f"must be a string (got {v!r})")
            vals = [v]
        else:
            n = base[1]
            if not isinstance(v, list) or len(v) != n:
                ctx.fail(full, f"must be a list of {n} numbers (got {v!r})")
            v = tuple(_as_float(ctx, f"{full}[{i}]", x) for i, x in enumerate(v))
            vals = list(v)
        if check is not None:
            pred, desc = check
            for x in vals:
                if not pred(x):
                    ctx.fail(full, f"{desc} (got {v!r})")
        out[key] = v
    return out


def _parse(data: dict, source: str) -> Airframe:
    ctx = _Ctx(source)
    for k in data:
        if k not in _TOP_KEYS:
            ctx.fail(k, f"unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    for k in ("schema", "name", "gravity_m_s2", "body", "motor", "aero", "sensors", "rotor"):
        if k not in data:
            ctx.fail(k, "missing")
    if data["schema"] != 1:
        ctx.fail("schema", f"unsupported schema version {data['schema']!r} (this hexftc reads 1)")
    name = data["name"]
    if not isinstance(name, str) or not name:
        ctx.fail("name", "must be a non-empty string")
    description = data.get("description", "")
    if not isinstance(description, str):
        ctx.fail("description", "must be a string")
    g = _as_float(ctx, "gravity_m_s2", data["gravity_m_s2"])
    if not 0 < g < 100:
        ctx.fail("gravity_m_s2", f"must be in (0, 100) (got {g})")

    body_t = _read_section(ctx, "body", data["body"])
    if "inertia_kg_m2" not in data["body"]:
        ctx.fail("body.inertia_kg_m2", "missing")
    inertia = _read_section(ctx, "body.inertia_kg_m2", data["body"]["inertia_kg_m2"])
    I = (inertia["xx"], inertia["yy"], inertia["zz"], inertia["xy"], inertia["xz"], inertia["yz"])
    body = Body(mass_kg=body_t["mass_kg"], inertia_kg_m2=I)
    eig = np.linalg.eigvalsh(body.inertia_B_kg_m2)
    if eig.min() <= 0:
        ctx.fail("body.inertia_kg_m2", "inertia matrix must be positive definite")
    a, b, c = sorted(eig)
    if c > a + b + 1e-12:
        ctx.fail("body.inertia_kg_m2", "violates the triangle inequality of principal moments")

    motor = Motor(**_read_section(ctx, "motor", data["motor"]))
    if motor.omega_max_rpm <= motor.omega_min_rpm:
        ctx.fail("motor.omega_max_rpm",
                 f"must exceed omega_min_rpm ({motor.omega_max_rpm} <= {motor.omega_min_rpm})")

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
    if len(rotors_t) > 12:
        ctx.fail("rotor", f"at most 12 rotors supported (got {len(rotors_t)})")
    rotors = []
    for i, rt in enumerate(rotors_t):
        r = _read_section(ctx, f"rotor[{i + 1}]", rt, schema_name="rotor")
        rotors.append(Rotor(number=i + 1, **r))
    pos = np.array([r.position_B_m for r in rotors])
    for i in range(len(rotors)):
        for j in range(i):
            if np.linalg.norm(pos[i] - pos[j]) < 1e-3:
                ctx.fail(f"rotor[{i + 1}].position_B_m",
                         f"duplicates the position of rotor[{j + 1}] {tuple(pos[j])}")
    if np.any(np.hypot(pos[:, 0], pos[:, 1]) < 1e-3):
        ctx.fail("rotor", "a rotor sits on the z axis through the centre of mass")

    af = Airframe(name=name, description=description, source=source, gravity_m_s2=g,
                  body=body, motor=motor, aero=aero, sensors=sensors, rotors=tuple(rotors))
    if af.max_thrust_N <= af.weight_N:
        ctx.fail("motor.omega_max_rpm",
                 f"all rotors at omega_max give {af.max_thrust_N:.2f} N, not more than the "
                 f"weight {af.weight_N:.2f} N: the vehicle cannot hover")
    return af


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


def load_airframe(path_or_name: str | Path | None = None) -> Airframe:
    """Load and validate an airframe: a path to a TOML file, or a built-in name.

    ``None`` loads the default seed 000 hexarotor.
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
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise AirframeError(f"{p}: not valid TOML: {e}") from None
    except OSError as e:
        raise AirframeError(f"{p}: cannot read: {e.strerror}") from None
    return _parse(data, str(p))


def airframe_to_dict(obj: Any) -> Any:
    """Plain-data view of an airframe (for JSON reports)."""
    if is_dataclass(obj):
        return {f.name: airframe_to_dict(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, tuple):
        return [airframe_to_dict(x) for x in obj]
    return obj
