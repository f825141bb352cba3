"""The knobs of the opt-in imperfections, their presets, and the per-episode row the kernel reads.

:class:`Realism` holds every knob in physical units; all are off by default, and with all
of them off the env runs the ideal kernel of ``UnderactuatedPointing-v0`` unchanged. Any knob
on selects the realistic path (:mod:`ssap_env.realism.runtime`, kernel
:func:`ssap_env.realism.dynamics.propagate_realistic`). :data:`PRESETS` names the sets the env
accepts by name (``realism="realistic"``). :data:`REALISM` is the row :meth:`Realism.draw_row`
packs for the kernel.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.keywords import check_keywords
from ssap_env.layout import Field, Layout
from ssap_env.params import SpacecraftParams

__all__ = ["Realism", "PRESETS", "FAULTS", "KNOWLEDGE", "as_realism", "EARTH_MU", "EARTH_RADIUS",
           "ARCSEC", "RPM", "REALISM", "N_REALISM", "REALISTIC", "KNOBS"]

FloatArray = NDArray[np.float64]
ARCSEC = math.pi / (180.0 * 3600.0)  # rad
RPM = 2.0 * math.pi / 60.0  # rad/s
EARTH_MU = 3.986004418e14  # m^3/s^2 (WGS 84)
EARTH_RADIUS = 6_378_137.0  # m (WGS 84 equatorial)
FAULTS = {"none": 0, "torque_drop": 1, "stuck": 2}
KNOWLEDGE = ("drawn", "nominal")
#: the default linear band of the friction law through zero speed: Basilisk's omegaLimitCycle
BASILISK_OMEGA_LIMIT_CYCLE = 1e-4  # rad/s


# ----------------------------------------------------------------------------- realism (actuators, environment, faults)
#: per-episode row of the realistic kernel (:mod:`ssap_env.realism.dynamics`); only that kernel reads it. A knob
#: that the kernel needs is one Field here, packed by :meth:`Realism.draw_row`
REALISM = Layout("realism row", [
    Field("friction_coulomb", 1, "Coulomb wheel friction f_c, N m"),
    Field("friction_viscous", 1, "viscous wheel friction c_v, N m s/rad"),
    Field("friction_linear_speed", 1, "friction is linear in the wheel speed below this (Basilisk omegaLimitCycle), "
                                      "rad/s"),
    Field("inv_max_wheel_speed", 1, "1 / wheel speed where the motor torque reaches 0, s/rad (0: no limit)"),
    Field("torque_body", 3, "constant external torque, body components, N m"),
    Field("torque_inertial", 3, "constant external torque, inertial components, N m"),
    Field("gravity_gradient", 1, "3 n^2 of the circular orbit (0: no gravity gradient), 1/s^2"),
    Field("orbit_rate", 1, "mean motion n, rad/s"),
    Field("orbit_axes", 6, "orbit plane axes a, b (N components): r/|r| = cos(u) a + sin(u) b"),
    Field("orbit_phase", 1, "argument of latitude u at t = 0, rad"),
    Field("fault_kind", 1, "0 none, 1 torque limit drop, 2 stuck wheel"),
    Field("fault_wheel", 1, "faulty wheel, 0 (e1) or 1 (e2)"),
    Field("fault_start", 1, "fault start time, s"),
    Field("fault_end", 1, "fault end time, s (inf: permanent)"),
    Field("fault_fraction", 1, "torque limit fraction left to the faulty wheel"),
])
N_REALISM = REALISM.size
R_FC = REALISM.at("friction_coulomb")
R_CV = REALISM.at("friction_viscous")
R_WLC = REALISM.at("friction_linear_speed")
R_IWMAX = REALISM.at("inv_max_wheel_speed")
R_TB = REALISM.at("torque_body")
R_TN = REALISM.at("torque_inertial")
R_GG = REALISM.at("gravity_gradient")
R_ORATE = REALISM.at("orbit_rate")
R_OAXES = REALISM.at("orbit_axes")
R_OPHASE = REALISM.at("orbit_phase")
R_FKIND = REALISM.at("fault_kind")
R_FWHEEL = REALISM.at("fault_wheel")
R_FSTART = REALISM.at("fault_start")
R_FEND = REALISM.at("fault_end")
R_FFRAC = REALISM.at("fault_fraction")


def _nonneg(name: str, value: Any, unit: str, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"realism.{name} must be a real number in {unit}, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and 0.0 <= v <= high):
        raise ValueError(f"realism.{name} must be in [0, {high:g}] {unit}, got {value!r}")
    return v


def _vec3(name: str, value: Any, unit: str) -> tuple[float, float, float]:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        v = np.full(1, np.nan)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"realism.{name} must be three finite numbers in {unit}, got {value!r}")
    return float(v[0]), float(v[1]), float(v[2])


@dataclass(frozen=True)
class Realism:
    """Sensor, actuator, environment and fault models; every knob off (0 / None / "none") by default.

    Sensors (the observation is built from the measured state; ``info`` has both):
        star_tracker_noise_arcsec: attitude noise, 1 sigma per body axis, arcsec (white, per sample).
        gyro_noise_rad_s_sqrt_hz: gyro angle random walk N, rad/s/sqrt(Hz) (= rad/sqrt(s)); a rate
            sample averaged over the control period dt has 1 sigma N / sqrt(dt) per axis.
        gyro_bias_rad_s: 1 sigma per axis of the gyro bias drawn at reset, rad/s.
        gyro_bias_walk_rad_s_sqrt_s: bias random walk K, rad/s/sqrt(s): the bias moves by
            K sqrt(dt) (1 sigma per axis) each control period.
        sensor_delay_s: the measurement is of the state this long ago, s (a multiple of the
            integration step; before t = 0 the initial state).
    Actuators:
        command_delay_s: an action starts to act this long after it is given, s (a multiple
            of the integration step); before the first action the wheels hold (torque 0, or
            the initial wheel momentum in momentum mode).
        friction_coulomb_nm, friction_viscous_nms_rad: wheel friction -(f_c sgn(Omega) + c_v Omega),
            N m and N m s/rad, linear through zero below ``friction_linear_speed_rad_s``
            (Basilisk ``reactionWheelStateEffector`` without Stribeck, its omegaLimitCycle default),
            widened to 2 f_c dt / Jw (dt the integration step) so that the fixed step does not chatter.
        max_wheel_speed_rpm: the torque that speeds a wheel up falls linearly from g_max at rest
            to 0 at this speed (back-EMF), rpm; None: no limit.
        torque_noise_nm: motor torque error, 1 sigma per wheel, N m, drawn each integration step.
    Environment:
        external_torque_body_nm, external_torque_inertial_nm: constant external torque, N m.
        gravity_gradient_altitude_km: circular orbit of this altitude, km (None: no gravity
            gradient); orbit plane normal to ``orbit_normal`` (inertial), phase drawn at reset.
    Faults (one per episode, at a time drawn uniformly in ``fault_window_s``, default the episode):
        fault: "none", "torque_drop" (the wheel's torque limit drops to ``fault_torque_fraction``
            g_max for good) or "stuck" (the wheel's speed relative to the body freezes for
            ``fault_duration_s``); fault_wheel: 0 (e1), 1 (e2) or None (drawn).
    Knowledge:
        parameter_knowledge: "drawn" (the observation's parameter entries show the episode's
            drawn J, |H|, g_max) or "nominal" (what a flight controller knows: the nominal ones).
    """

    star_tracker_noise_arcsec: float = 0.0
    gyro_noise_rad_s_sqrt_hz: float = 0.0
    gyro_bias_rad_s: float = 0.0
    gyro_bias_walk_rad_s_sqrt_s: float = 0.0
    sensor_delay_s: float = 0.0
    command_delay_s: float = 0.0
    friction_coulomb_nm: float = 0.0
    friction_viscous_nms_rad: float = 0.0
    friction_linear_speed_rad_s: float = BASILISK_OMEGA_LIMIT_CYCLE
    max_wheel_speed_rpm: float | None = None
    torque_noise_nm: float = 0.0
    external_torque_body_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    external_torque_inertial_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gravity_gradient_altitude_km: float | None = None
    orbit_normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fault: str = "none"
    fault_wheel: int | None = None
    fault_window_s: tuple[float, float] | None = None
    fault_torque_fraction: float = 0.0
    fault_duration_s: float = math.inf
    parameter_knowledge: str = "drawn"

    def __post_init__(self) -> None:
        for name, unit in (("star_tracker_noise_arcsec", "arcsec"), ("gyro_noise_rad_s_sqrt_hz", "rad/s/sqrt(Hz)"),
                           ("gyro_bias_rad_s", "rad/s"), ("gyro_bias_walk_rad_s_sqrt_s", "rad/s/sqrt(s)"),
                           ("sensor_delay_s", "s"), ("command_delay_s", "s"), ("friction_coulomb_nm", "N m"),
                           ("friction_viscous_nms_rad", "N m s/rad"), ("torque_noise_nm", "N m")):
            object.__setattr__(self, name, _nonneg(name, getattr(self, name), unit))
        if not _nonneg("friction_linear_speed_rad_s", self.friction_linear_speed_rad_s, "rad/s") > 0:
            raise ValueError(f"realism.friction_linear_speed_rad_s must be in (0, inf) rad/s, "
                             f"got {self.friction_linear_speed_rad_s!r}")
        if self.max_wheel_speed_rpm is not None:
            v = _nonneg("max_wheel_speed_rpm", self.max_wheel_speed_rpm, "rpm")
            if v <= 0:
                raise ValueError(f"realism.max_wheel_speed_rpm must be None (no limit) or in (0, inf) rpm, got {v!r}")
            object.__setattr__(self, "max_wheel_speed_rpm", v)
        object.__setattr__(self, "external_torque_body_nm", _vec3("external_torque_body_nm",
                                                                  self.external_torque_body_nm, "N m"))
        object.__setattr__(self, "external_torque_inertial_nm", _vec3("external_torque_inertial_nm",
                                                                      self.external_torque_inertial_nm, "N m"))
        if self.gravity_gradient_altitude_km is not None:
            alt = _nonneg("gravity_gradient_altitude_km", self.gravity_gradient_altitude_km, "km", 1e6)
            object.__setattr__(self, "gravity_gradient_altitude_km", alt)
        normal = _vec3("orbit_normal", self.orbit_normal, "(a direction)")
        if math.hypot(*normal) < 1e-12:
            raise ValueError(f"realism.orbit_normal must be a nonzero 3-vector, got {self.orbit_normal!r}")
        object.__setattr__(self, "orbit_normal", normal)
        if self.fault not in FAULTS:
            raise ValueError(f"realism.fault must be one of {sorted(FAULTS)}, got {self.fault!r}")
        if self.fault_wheel is not None and (isinstance(self.fault_wheel, bool) or self.fault_wheel not in (0, 1)):
            raise ValueError(f"realism.fault_wheel must be 0 (e1), 1 (e2) or None (drawn), got {self.fault_wheel!r}")
        if self.fault_window_s is not None:
            w = self.fault_window_s
            if (not isinstance(w, (tuple, list)) or len(w) != 2 or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in w)
                    or not 0.0 <= w[0] <= w[1]):
                raise ValueError(f"realism.fault_window_s must be (start, end) in s with 0 <= start <= end, got {w!r}")
            object.__setattr__(self, "fault_window_s", (float(w[0]), float(w[1])))
        frac = _nonneg("fault_torque_fraction", self.fault_torque_fraction, "(fraction of g_max)")
        if frac >= 1.0:
            raise ValueError(f"realism.fault_torque_fraction must be in [0, 1) (fraction of g_max left), "
                             f"got {self.fault_torque_fraction!r}")
        dur = self.fault_duration_s
        if isinstance(dur, bool) or not isinstance(dur, (int, float)) or math.isnan(dur) or dur <= 0:
            raise ValueError(f"realism.fault_duration_s must be in (0, inf] s, got {dur!r}")
        if self.parameter_knowledge not in KNOWLEDGE:
            raise ValueError(f"realism.parameter_knowledge must be one of {KNOWLEDGE}, "
                             f"got {self.parameter_knowledge!r}")

    # ------------------------------------------------------------------ what is on
    @property
    def is_ideal(self) -> bool:
        """Every knob off: the env runs the ideal (v0) kernel."""
        return self == Realism(friction_linear_speed_rad_s=self.friction_linear_speed_rad_s,
                               orbit_normal=self.orbit_normal, fault_wheel=self.fault_wheel,
                               fault_window_s=self.fault_window_s, fault_torque_fraction=self.fault_torque_fraction,
                               fault_duration_s=self.fault_duration_s)

    @property
    def changes_momentum(self) -> bool:
        """An external torque is on, so H changes and the pointing geometry follows it."""
        return (any(self.external_torque_body_nm) or any(self.external_torque_inertial_nm)
                or self.gravity_gradient_altitude_km is not None)

    @property
    def has_sensor_noise(self) -> bool:
        return bool(self.star_tracker_noise_arcsec or self.gyro_noise_rad_s_sqrt_hz or self.gyro_bias_rad_s
                    or self.gyro_bias_walk_rad_s_sqrt_s)

    def replace(self, **changes: Any) -> Realism:
        """A copy with some knobs changed (validated again; unknown names get a did-you-mean)."""
        check_keywords("Realism", changes, KNOBS)
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ checks against the spacecraft
    def check(self, params: SpacecraftParams, control_period: float, time_limit: float,
              spread: Mapping[str, float]) -> None:
        """Checks that need the spacecraft and the episode: delays, holding H at rest, the fault window."""
        dt = params.integration_step
        for name in ("sensor_delay_s", "command_delay_s"):
            v = getattr(self, name)
            k = round(v / dt)
            if abs(k * dt - v) > 1e-9 * max(dt, v):
                raise ValueError(f"realism.{name} must be a multiple of params.integration_step = {dt:g} s "
                                 f"(0, {dt:g}, {2 * dt:g}, ...), got {v!r}")
        h_rest = params.residual_momentum * (1.0 + spread.get("residual_momentum", 0.0))
        g_min = params.max_torque * (1.0 - spread.get("max_torque", 0.0))
        speed = h_rest / params.wheel_inertia  # the fastest a wheel spins at rest, rad/s
        g_avail = g_min
        if self.max_wheel_speed_rpm is not None:
            g_avail = g_min * max(0.0, 1.0 - speed / (self.max_wheel_speed_rpm * RPM))
            if g_avail <= 0:
                raise ValueError(
                    f"realism.max_wheel_speed_rpm = {self.max_wheel_speed_rpm:g} rpm is below the "
                    f"{speed / RPM:.6g} rpm a wheel needs to hold |H| = {h_rest:g} N m s at rest; "
                    f"allowed range (> {speed / RPM:.6g}) rpm")
        friction = self.friction_coulomb_nm + self.friction_viscous_nms_rad * speed
        if friction >= g_avail:
            raise ValueError(
                f"realism friction (friction_coulomb_nm = {self.friction_coulomb_nm:g}, friction_viscous_nms_rad = "
                f"{self.friction_viscous_nms_rad:g}) needs {friction:.6g} N m to hold a wheel at {speed / RPM:.6g} rpm "
                f"(|H| = {h_rest:g} N m s at rest), but the motor has {g_avail:.6g} N m there; allowed range: "
                f"f_c + c_v Omega < {g_avail:.6g} N m")
        if self.fault != "none":
            lo, hi = self.fault_window_s if self.fault_window_s is not None else (0.0, time_limit)
            if hi > time_limit:
                raise ValueError(f"realism.fault_window_s = {self.fault_window_s} ends after the episode; allowed "
                                 f"range: 0 <= start <= end <= time_limit = {time_limit:g} s")
        del control_period

    # ------------------------------------------------------------------ per-episode row
    def draw_row(self, rng: np.random.Generator, params: SpacecraftParams, time_limit: float) -> FloatArray:
        """The episode's :data:`~ssap_env.layout.REALISM` row; draws the orbit phase, then the fault (if on)."""
        r = np.zeros(N_REALISM)
        r[REALISM["friction_coulomb"]] = self.friction_coulomb_nm
        r[REALISM["friction_viscous"]] = self.friction_viscous_nms_rad
        # A Coulomb switch inside one fixed RK4 step would chatter by f_c dt / Jw about zero speed; the
        # linear band is at least 2 f_c dt / Jw wide, which keeps its slope resolved by the step (|z| <= 1/2).
        band = 2.0 * self.friction_coulomb_nm * params.integration_step / params.wheel_inertia
        r[REALISM["friction_linear_speed"]] = max(self.friction_linear_speed_rad_s, band)
        if self.max_wheel_speed_rpm is not None:
            r[REALISM["inv_max_wheel_speed"]] = 1.0 / (self.max_wheel_speed_rpm * RPM)
        r[REALISM["torque_body"]] = self.external_torque_body_nm
        r[REALISM["torque_inertial"]] = self.external_torque_inertial_nm
        if self.gravity_gradient_altitude_km is not None:
            radius = EARTH_RADIUS + 1e3 * self.gravity_gradient_altitude_km
            n = math.sqrt(EARTH_MU / radius**3)
            normal = np.array(self.orbit_normal) / np.linalg.norm(self.orbit_normal)
            ref = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            a = ref - normal * (ref @ normal)
            a /= np.linalg.norm(a)
            b = np.cross(normal, a)
            r[REALISM["gravity_gradient"]] = 3.0 * n * n
            r[REALISM["orbit_rate"]] = n
            r[REALISM["orbit_axes"]] = np.concatenate([a, b])
            r[REALISM["orbit_phase"]] = 2.0 * math.pi * rng.random()
        r[REALISM["fault_start"]] = math.inf
        r[REALISM["fault_end"]] = math.inf
        if self.fault != "none":
            lo, hi = self.fault_window_s if self.fault_window_s is not None else (0.0, time_limit)
            d = rng.random(2)
            wheel = self.fault_wheel if self.fault_wheel is not None else int(d[0] < 0.5)
            start = lo + (hi - lo) * d[1]
            r[REALISM["fault_kind"]] = FAULTS[self.fault]
            r[REALISM["fault_wheel"]] = wheel
            r[REALISM["fault_start"]] = start
            r[REALISM["fault_end"]] = start + self.fault_duration_s if self.fault == "stuck" else math.inf
            r[REALISM["fault_fraction"]] = self.fault_torque_fraction
        r.setflags(write=False)
        return r


#: every knob's name (for did-you-mean on unknown ones)
KNOBS = tuple(f.name for f in dataclasses.fields(Realism))

#: A 10 kg m^2 class spacecraft with small-satellite hardware (docs/realism.md gives each value's source).
REALISTIC = Realism(
    star_tracker_noise_arcsec=6.0,
    gyro_noise_rad_s_sqrt_hz=4.4e-5,
    gyro_bias_rad_s=4.8e-6,
    gyro_bias_walk_rad_s_sqrt_s=1.0e-7,
    sensor_delay_s=0.1,
    command_delay_s=0.05,
    friction_coulomb_nm=2.5e-4,
    friction_viscous_nms_rad=3.0e-7,
    max_wheel_speed_rpm=24_000.0,
    torque_noise_nm=1.0e-4,
    external_torque_body_nm=(1.0e-6, -1.0e-6, 5.0e-7),
    gravity_gradient_altitude_km=500.0,
    parameter_knowledge="nominal",
)
PRESETS: dict[str, Realism] = {"ideal": Realism(), "realistic": REALISTIC}


def as_realism(value: Realism | Mapping[str, Any] | str | None) -> Realism:
    """The env's ``realism`` keyword: a :class:`Realism`, a mapping of knobs, a preset name, or None (ideal)."""
    if value is None:
        return Realism()
    if isinstance(value, Realism):
        return value
    if isinstance(value, str):
        if value not in PRESETS:
            raise ValueError(f"realism must be one of the presets {sorted(PRESETS)}, a Realism or a mapping of "
                             f"knobs, got {value!r}")
        return PRESETS[value]
    if isinstance(value, Mapping):
        check_keywords("Realism", value, KNOBS)
        return Realism(**value)
    raise TypeError(f"realism must be a Realism, a mapping of knobs, a preset name {sorted(PRESETS)} or None, "
                    f"got {type(value).__name__}")
