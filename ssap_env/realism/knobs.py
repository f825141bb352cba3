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
           "ARCSEC", "RPM", "REALISM", "N_REALISM", "REALISTIC", "KNOBS", "WHEEL_KNOBS", "Wheels", "wheels",
           "MIXTURES", "REALISTIC_WIDE", "SHARED_KNOBS", "as_realism_sets"]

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
    Field("friction_coulomb", 2, "Coulomb wheel friction f_c of each wheel (e1, e2), N m"),
    Field("friction_viscous", 2, "viscous wheel friction c_v of each wheel, N m s/rad"),
    Field("friction_linear_speed", 2, "friction is linear in the wheel speed below this (Basilisk omegaLimitCycle), "
                                      "each wheel, rad/s"),
    Field("friction_static", 2, "static (breakaway) friction f_s of each wheel, Stribeck branch only, N m"),
    Field("friction_stribeck_speed", 2, "Stribeck speed beta of each wheel (Basilisk betaStatic; <= 0: no Stribeck "
                                        "branch), rad/s"),
    Field("inv_max_wheel_speed", 2, "1 / wheel speed where the motor torque reaches 0, each wheel, s/rad "
                                    "(0: no limit)"),
    Field("torque_body", 3, "constant external torque, body components, N m"),
    Field("torque_inertial", 3, "constant external torque, inertial components, N m"),
    Field("gravity_gradient", 1, "3 n^2 of the circular orbit (0: no gravity gradient), 1/s^2"),
    Field("orbit_rate", 1, "mean motion n, rad/s"),
    Field("orbit_axes", 6, "orbit plane axes a, b (N components): r/|r| = cos(u) a + sin(u) b"),
    Field("orbit_phase", 1, "argument of latitude u at t = 0, rad"),
    Field("fault_kind", 2, "each wheel's fault: 0 none, 1 torque limit drop, 2 stuck wheel"),
    Field("fault_start", 2, "each wheel's fault start time, s (inf: no fault)"),
    Field("fault_end", 2, "each wheel's fault end time, s (inf: permanent)"),
    Field("fault_fraction", 2, "torque limit fraction left to each wheel in its torque-drop fault"),
])
N_REALISM = REALISM.size
R_FC = REALISM.at("friction_coulomb")
R_CV = REALISM.at("friction_viscous")
R_WLC = REALISM.at("friction_linear_speed")
R_FS = REALISM.at("friction_static")
R_BETA = REALISM.at("friction_stribeck_speed")
R_IWMAX = REALISM.at("inv_max_wheel_speed")
R_TB = REALISM.at("torque_body")
R_TN = REALISM.at("torque_inertial")
R_GG = REALISM.at("gravity_gradient")
R_ORATE = REALISM.at("orbit_rate")
R_OAXES = REALISM.at("orbit_axes")
R_OPHASE = REALISM.at("orbit_phase")
R_FKIND = REALISM.at("fault_kind")
R_FSTART = REALISM.at("fault_start")
R_FEND = REALISM.at("fault_end")
R_FFRAC = REALISM.at("fault_fraction")
#: a value for both wheels, or one for each (e1, e2)
Wheels = float | tuple[float, float]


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


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def _per_wheel(name: str, value: Any, unit: str, lo: float = 0.0, hi: float = math.inf, *, lo_open: bool = False,
               hi_open: bool = False, allow_inf: bool = False) -> Wheels:
    """A wheel-level knob: one number for both wheels or a pair (e1, e2), each finite (or inf if ``allow_inf``)
    in the interval; an equal pair is stored as the one number (it is the same knob value)."""
    span = _interval(lo, hi, lo_open, hi_open or (math.isinf(hi) and not allow_inf))
    form = f"a number in {span} {unit} (both wheels) or a pair (e1, e2) of them"
    items = list(value) if isinstance(value, (tuple, list)) or (isinstance(value, np.ndarray) and value.ndim == 1) \
        else [value]
    if isinstance(value, (tuple, list, np.ndarray)) and len(items) != 2:
        raise ValueError(f"realism.{name} must be {form}, got {value!r} ({len(items)} values)")
    out = []
    for v in items:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise TypeError(f"realism.{name} must be {form}, got {value!r}")
        f = float(v)
        inside = (lo < f if lo_open else lo <= f) and (f < hi if hi_open else f <= hi)
        if not inside or math.isnan(f) or (math.isinf(f) and not allow_inf):
            raise ValueError(f"realism.{name} must be {form}, got {value!r}")
        out.append(f)
    return out[0] if len(out) == 1 or out[0] == out[1] else (out[0], out[1])


def wheels(value: Wheels) -> tuple[float, float]:
    """A wheel-level knob's (e1, e2) values."""
    return (value, value) if isinstance(value, float) else value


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
    Actuators (each wheel-level knob takes one value for both wheels or a pair (e1, e2), one per wheel):
        command_delay_s: an action starts to act this long after it is given, s (a multiple
            of the integration step); before the first action the wheels hold (torque 0, or
            the initial wheel momentum in momentum mode).
        friction_coulomb_nm, friction_viscous_nms_rad: wheel friction -(f_c sgn(Omega) + c_v Omega),
            N m and N m s/rad, linear through zero below ``friction_linear_speed_rad_s`` (Basilisk
            ``reactionWheelStateEffector``'s law and its omegaLimitCycle default), the band widened to
            2 max(f_c, f_s) dt / Jw (dt the integration step) so that the fixed step does not chatter.
        friction_static_nm, friction_stribeck_speed_rad_s: Basilisk's Stribeck branch (fStatic,
            betaStatic; 0: off): a wheel that comes within a tenth of the linear band of rest feels
            the static friction hump f_s at the Stribeck speed while it speeds up again
            (:func:`~ssap_env.realism.actuators.friction_torque`), N m and rad/s.
        max_wheel_speed_rpm: the torque that speeds a wheel up falls linearly from g_max at rest
            to 0 at this speed (back-EMF), rpm; None: no limit.
        torque_noise_nm: motor torque error, 1 sigma, N m, drawn each integration step.
    Environment:
        external_torque_body_nm, external_torque_inertial_nm: constant external torque, N m.
        gravity_gradient_altitude_km: circular orbit of this altitude, km (None: no gravity
            gradient); orbit plane normal to ``orbit_normal`` (inertial), phase drawn at reset.
    Faults (at a time drawn uniformly in ``fault_window_s``, default the episode):
        fault: "none", "torque_drop" (the wheel's torque limit drops to ``fault_torque_fraction``
            g_max for good) or "stuck" (the wheel's speed relative to the body freezes for
            ``fault_duration_s``), for one wheel, ``fault_wheel``: 0 (e1), 1 (e2) or None (drawn);
            or a pair of them (e1, e2), one per wheel, each wheel's start drawn on its own
            (``fault_wheel`` None then). ``fault_torque_fraction`` and ``fault_duration_s`` are
            wheel-level knobs.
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
    friction_coulomb_nm: Wheels = 0.0
    friction_viscous_nms_rad: Wheels = 0.0
    friction_linear_speed_rad_s: Wheels = BASILISK_OMEGA_LIMIT_CYCLE
    friction_static_nm: Wheels = 0.0
    friction_stribeck_speed_rad_s: Wheels = 0.0
    max_wheel_speed_rpm: Wheels | None = None
    torque_noise_nm: Wheels = 0.0
    external_torque_body_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    external_torque_inertial_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gravity_gradient_altitude_km: float | None = None
    orbit_normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fault: str | tuple[str, str] = "none"
    fault_wheel: int | None = None
    fault_window_s: tuple[float, float] | None = None
    fault_torque_fraction: Wheels = 0.0
    fault_duration_s: Wheels = math.inf
    parameter_knowledge: str = "drawn"

    def __post_init__(self) -> None:
        for name, unit in (("star_tracker_noise_arcsec", "arcsec"), ("gyro_noise_rad_s_sqrt_hz", "rad/s/sqrt(Hz)"),
                           ("gyro_bias_rad_s", "rad/s"), ("gyro_bias_walk_rad_s_sqrt_s", "rad/s/sqrt(s)"),
                           ("sensor_delay_s", "s"), ("command_delay_s", "s")):
            object.__setattr__(self, name, _nonneg(name, getattr(self, name), unit))
        for name, unit in (("friction_coulomb_nm", "N m"), ("friction_viscous_nms_rad", "N m s/rad"),
                           ("friction_static_nm", "N m"), ("friction_stribeck_speed_rad_s", "rad/s"),
                           ("torque_noise_nm", "N m")):
            object.__setattr__(self, name, _per_wheel(name, getattr(self, name), unit))
        object.__setattr__(self, "friction_linear_speed_rad_s", _per_wheel(
            "friction_linear_speed_rad_s", self.friction_linear_speed_rad_s, "rad/s", lo_open=True))
        for fs, fc, beta in zip(wheels(self.friction_static_nm), wheels(self.friction_coulomb_nm),
                                wheels(self.friction_stribeck_speed_rad_s), strict=True):
            if beta > 0 and fs < fc:
                raise ValueError(f"realism.friction_static_nm must be >= friction_coulomb_nm on a wheel with a "
                                 f"Stribeck branch (friction_stribeck_speed_rad_s > 0), got f_s = {fs:g} < f_c = "
                                 f"{fc:g} N m")
        if self.max_wheel_speed_rpm is not None:
            object.__setattr__(self, "max_wheel_speed_rpm", _per_wheel(
                "max_wheel_speed_rpm", self.max_wheel_speed_rpm, "rpm (or None: no limit)", lo_open=True))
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
        form = f"one of {sorted(FAULTS)} (one wheel) or a pair (e1, e2) of them (one per wheel)"
        if isinstance(self.fault, (tuple, list)):
            if len(self.fault) != 2 or not all(isinstance(k, str) and k in FAULTS for k in self.fault):
                raise ValueError(f"realism.fault must be {form}, got {self.fault!r}")
            pair = (self.fault[0], self.fault[1])
            object.__setattr__(self, "fault", "none" if pair == ("none", "none") else pair)
            if self.fault_wheel is not None:
                raise ValueError(f"realism.fault_wheel must be None when fault is a pair (one kind per wheel), "
                                 f"got fault_wheel = {self.fault_wheel!r}")
        elif not isinstance(self.fault, str) or self.fault not in FAULTS:
            raise ValueError(f"realism.fault must be {form}, got {self.fault!r}")
        if self.fault_wheel is not None and (isinstance(self.fault_wheel, bool) or self.fault_wheel not in (0, 1)):
            raise ValueError(f"realism.fault_wheel must be 0 (e1), 1 (e2) or None (drawn), got {self.fault_wheel!r}")
        if self.fault_window_s is not None:
            w = self.fault_window_s
            if (not isinstance(w, (tuple, list)) or len(w) != 2 or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in w)
                    or not 0.0 <= w[0] <= w[1]):
                raise ValueError(f"realism.fault_window_s must be (start, end) in s with 0 <= start <= end, got {w!r}")
            object.__setattr__(self, "fault_window_s", (float(w[0]), float(w[1])))
        object.__setattr__(self, "fault_torque_fraction", _per_wheel(
            "fault_torque_fraction", self.fault_torque_fraction, "(fraction of g_max left)", hi=1.0, hi_open=True))
        object.__setattr__(self, "fault_duration_s", _per_wheel(
            "fault_duration_s", self.fault_duration_s, "s", lo_open=True, allow_inf=True))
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
                               friction_static_nm=self.friction_static_nm
                               if not any(wheels(self.friction_stribeck_speed_rad_s)) else 0.0,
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
        jw = params.wheel_inertia
        speed = h_rest / jw  # the fastest a wheel spins at rest, rad/s
        top = wheels(self.max_wheel_speed_rpm) if self.max_wheel_speed_rpm is not None else (math.inf, math.inf)
        for i in (0, 1):
            per_wheel = any(isinstance(v, tuple) for v in (self.friction_coulomb_nm, self.friction_viscous_nms_rad,
                                                           self.max_wheel_speed_rpm))
            on = f" (wheel e{i + 1})" if per_wheel else ""
            g_avail = g_min * max(0.0, 1.0 - speed / (top[i] * RPM))
            if g_avail <= 0:
                raise ValueError(
                    f"realism.max_wheel_speed_rpm = {top[i]:g} rpm{on} is below the "
                    f"{speed / RPM:.6g} rpm a wheel needs to hold |H| = {h_rest:g} N m s at rest; "
                    f"allowed range (> {speed / RPM:.6g}) rpm")
            fc, cv = wheels(self.friction_coulomb_nm)[i], wheels(self.friction_viscous_nms_rad)[i]
            friction = fc + cv * speed
            if friction >= g_avail:
                raise ValueError(
                    f"realism friction{on} (friction_coulomb_nm = {fc:g}, friction_viscous_nms_rad = "
                    f"{cv:g}) needs {friction:.6g} N m to hold a wheel at {speed / RPM:.6g} rpm "
                    f"(|H| = {h_rest:g} N m s at rest), but the motor has {g_avail:.6g} N m there; allowed range: "
                    f"f_c + c_v Omega < {g_avail:.6g} N m")
        if self.fault != "none":
            lo, hi = self.fault_window_s if self.fault_window_s is not None else (0.0, time_limit)
            if hi > time_limit:
                raise ValueError(f"realism.fault_window_s = {self.fault_window_s} ends after the episode; allowed "
                                 f"range: 0 <= start <= end <= time_limit = {time_limit:g} s")
        del control_period

    # ------------------------------------------------------------------ per-episode row
    def _band(self, i: int, params: SpacecraftParams) -> float:
        """Wheel ``i``'s linear friction band, rad/s: the knob, widened so that the fixed step resolves its slope."""
        # A Coulomb switch inside one fixed RK4 step would chatter by f dt / Jw about zero speed; a band at least
        # 2 f dt / Jw wide (f the larger of f_c and, with a Stribeck branch, f_s) keeps the band's slope resolved
        # by the step (slope dt / Jw <= 1/2), and with it the Stribeck branch's steepest slope outside the band
        # (at most 0.67 Jw / dt plus the viscous c_v, tests/test_realism_env.py; RK4 is stable below 2.78 Jw / dt).
        f = wheels(self.friction_coulomb_nm)[i]
        if wheels(self.friction_stribeck_speed_rad_s)[i] > 0:
            f = max(f, wheels(self.friction_static_nm)[i])
        band = 2.0 * f * params.integration_step / params.wheel_inertia
        return max(wheels(self.friction_linear_speed_rad_s)[i], band)

    def draw_row(self, rng: np.random.Generator, params: SpacecraftParams, time_limit: float) -> FloatArray:
        """The episode's :data:`~ssap_env.layout.REALISM` row; draws the orbit phase, then the fault (if on)."""
        r = np.zeros(N_REALISM)
        r[REALISM["friction_coulomb"]] = wheels(self.friction_coulomb_nm)
        r[REALISM["friction_viscous"]] = wheels(self.friction_viscous_nms_rad)
        r[REALISM["friction_linear_speed"]] = self._band(0, params), self._band(1, params)
        if any(wheels(self.friction_stribeck_speed_rad_s)):
            r[REALISM["friction_static"]] = wheels(self.friction_static_nm)
            r[REALISM["friction_stribeck_speed"]] = wheels(self.friction_stribeck_speed_rad_s)
        if self.max_wheel_speed_rpm is not None:
            r[REALISM["inv_max_wheel_speed"]] = [1.0 / (v * RPM) for v in wheels(self.max_wheel_speed_rpm)]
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
            if isinstance(self.fault, str):  # one wheel: d[0] picks it (unless given), d[1] its start
                wheel = self.fault_wheel if self.fault_wheel is not None else int(d[0] < 0.5)
                faulty = [(wheel, self.fault, lo + (hi - lo) * d[1])]
            else:  # one kind per wheel, each start drawn: d[i] for wheel i
                faulty = [(i, k, lo + (hi - lo) * d[i]) for i, k in enumerate(self.fault) if k != "none"]
            for wheel, kind, start in faulty:
                duration = wheels(self.fault_duration_s)[wheel]
                r[R_FKIND + wheel] = FAULTS[kind]
                r[R_FSTART + wheel] = start
                r[R_FEND + wheel] = start + duration if kind == "stuck" else math.inf
                r[R_FFRAC + wheel] = wheels(self.fault_torque_fraction)[wheel]
        r.setflags(write=False)
        return r


#: every knob's name (for did-you-mean on unknown ones)
KNOBS = tuple(f.name for f in dataclasses.fields(Realism))
#: the wheel-level knobs: one value for both wheels or a pair (e1, e2) (``fault`` also takes a pair of kinds)
WHEEL_KNOBS = ("friction_coulomb_nm", "friction_viscous_nms_rad", "friction_linear_speed_rad_s", "friction_static_nm",
               "friction_stribeck_speed_rad_s", "max_wheel_speed_rpm", "torque_noise_nm", "fault_torque_fraction",
               "fault_duration_s")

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


def _harsher(factor: float, **knobs: Any) -> Realism:
    """The realistic set with the named knobs (realistic values) made ``factor`` times larger."""
    return REALISTIC.replace(**{k: tuple(factor * t for t in v) if isinstance(v, tuple) else factor * v
                                for k, v in knobs.items()})


#: Domain randomization of the imperfections: each episode flies the realistic set (a quarter of the episodes) or
#: the realistic set with one knob 2.5 times as harsh (each of the nine others a twelfth), or with a wheel fault.
#: The delays are the realistic ones in every set: the delay lines are sized once per env. The wheel speed limit
#: goes to 14,000 rpm, not 24,000 / 2.5: the variant's largest |H| (1.275 N m s) needs 12,175 rpm at rest.
REALISTIC_WIDE: tuple[Realism, ...] = (
    REALISTIC, REALISTIC, REALISTIC,
    _harsher(2.5, star_tracker_noise_arcsec=6.0),
    _harsher(2.5, gyro_noise_rad_s_sqrt_hz=4.4e-5),
    _harsher(2.5, gyro_bias_rad_s=4.8e-6, gyro_bias_walk_rad_s_sqrt_s=1.0e-7),
    _harsher(2.5, friction_coulomb_nm=2.5e-4, friction_viscous_nms_rad=3.0e-7),
    _harsher(2.5, torque_noise_nm=1.0e-4),
    _harsher(2.5, external_torque_body_nm=(1.0e-6, -1.0e-6, 5.0e-7)),
    REALISTIC.replace(max_wheel_speed_rpm=14_000.0),
    REALISTIC.replace(fault="torque_drop", fault_window_s=(0.0, 300.0), fault_torque_fraction=0.2),
    REALISTIC.replace(fault="stuck", fault_window_s=(0.0, 300.0), fault_duration_s=75.0),
)
#: named mixtures of knob sets (``realism="realistic_wide"``): each episode draws one of the sets, uniformly
MIXTURES: dict[str, tuple[Realism, ...]] = {"realistic_wide": REALISTIC_WIDE}
#: knobs every set of a mixture must share: the delay lines and what the observation shows are sized per env
SHARED_KNOBS = ("sensor_delay_s", "command_delay_s", "parameter_knowledge")


def as_realism(value: Realism | Mapping[str, Any] | str | None) -> Realism:
    """The env's ``realism`` keyword: a :class:`Realism`, a mapping of knobs, a preset name, or None (ideal)."""
    if value is None:
        return Realism()
    if isinstance(value, Realism):
        return value
    if isinstance(value, str):
        if value not in PRESETS:
            raise ValueError(f"realism must be one of the presets {sorted(PRESETS)}, a mixture name "
                             f"{sorted(MIXTURES)}, a Realism, a mapping of knobs or a list of them, got {value!r}")
        return PRESETS[value]
    if isinstance(value, Mapping):
        check_keywords("Realism", value, KNOBS)
        return Realism(**value)
    raise TypeError(f"realism must be a Realism, a mapping of knobs, a preset name {sorted(PRESETS)}, a mixture "
                    f"name {sorted(MIXTURES)}, a list of knob sets or None, got {type(value).__name__}")


def as_realism_sets(value: Any) -> Realism | tuple[Realism, ...]:
    """The ``realism`` keyword, validated: one :class:`Realism`, or a mixture (a tuple of two or more sets, each
    episode drawing one uniformly; a list or tuple of knob sets or a :data:`MIXTURES` name). The sets of a mixture
    must agree on :data:`SHARED_KNOBS`; a list of one set is that set."""
    if isinstance(value, str) and value in MIXTURES:
        return MIXTURES[value]
    if not isinstance(value, (list, tuple)):
        return as_realism(value)
    if not value:
        raise ValueError("realism as a list of knob sets (a mixture) needs at least one set, got an empty list")
    sets = []
    for k, item in enumerate(value):
        if isinstance(item, (list, tuple)) or (isinstance(item, str) and item in MIXTURES):
            raise TypeError(f"realism[{k}] must be one knob set (a Realism, a mapping of knobs or a preset name), "
                            f"got {item!r}: mixtures do not nest")
        sets.append(as_realism(item))
    for name in SHARED_KNOBS:
        values = [getattr(r, name) for r in sets]
        if any(v != values[0] for v in values):
            raise ValueError(f"realism: every knob set of a mixture must have the same {name} (the delay lines and "
                             f"the observation are sized once per env), got {values}")
    return sets[0] if len(sets) == 1 else tuple(sets)
