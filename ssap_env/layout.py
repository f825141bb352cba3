"""Every packed float row of the package, named once.

The compiled kernels work on flat float64 rows (a state, a parameter set, the per-episode
task constants, the reward configuration, the output terms) and the env hands out a flat
float32 observation. Each row's layout -- name, width, meaning, scaling and bound of every
entry -- is declared here and nowhere else; the kernels read the module-level integer
offsets below (numba freezes module globals into compile-time constants), Python code
reads named slices (``OBS["rates"]``), and the env manual's observation table, the
observation bounds and :func:`decode_observation` are derived from the same
declarations. The realism row is declared beside its knobs (:mod:`ssap_env.realism.knobs`),
so that a new imperfection is its knob, its row entry and its function in one package.
Adding an observation entry or a reward term means one line here and the lines that compute
it in :mod:`ssap_env.transition` (docs/extending.md).

Anchors: MuJoCo's ``observation_structure``, gymnax's ``EnvState``/``EnvParams``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Field", "Layout", "STATE", "PARAMS", "TASK", "REWARD_CONFIG", "TERMS", "OBS",
    "ObservationScales", "Observation", "decode_observation", "OBS_PRECISION", "OBSERVATIONS",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Field:
    """One entry of a packed row: ``size`` consecutive floats.

    For an observation entry, ``si`` names what turns it back into SI units: an attribute of
    :class:`ObservationScales`, ``"pi"``, or ``""`` (already in its units); ``unit`` is that SI unit and
    ``shape`` the per-observation shape of the decoded value. :func:`decode_observation` is driven by them.
    """

    name: str
    size: int
    doc: str
    scaling: str = "none"
    low: float = -math.inf
    high: float = math.inf
    si: str = ""
    unit: str = ""
    shape: tuple[int, ...] = ()


class Layout:
    """Ordered fields of one packed row; ``layout[name]`` is the field's slice."""

    def __init__(self, title: str, fields: list[Field], doc: str = "") -> None:
        self.title = title
        #: what the env manual says about the row (an observation layout's paragraph; ssap_env.env)
        self.doc = doc
        self.fields = tuple(fields)
        self.offsets: dict[str, int] = {}
        at = 0
        for f in self.fields:
            if f.name in self.offsets:
                raise ValueError(f"{title}: field {f.name!r} declared twice")
            self.offsets[f.name] = at
            at += f.size
        self.size = at

    def __getitem__(self, name: str) -> slice:
        f = self.field(name)
        start = self.offsets[name]
        return slice(start, start + f.size)

    def __contains__(self, name: object) -> bool:
        return name in self.offsets

    def field(self, name: str) -> Field:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(f"{self.title} has no field {name!r}; fields: {', '.join(self.offsets)}")

    def at(self, name: str) -> int:
        """First column of ``name`` (the column itself for a one-float field)."""
        self.field(name)
        return self.offsets[name]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    def bounds(self, dtype: Any = np.float32) -> tuple[NDArray[Any], NDArray[Any]]:
        """(low, high) arrays of the row, for a ``gymnasium.spaces.Box``."""
        low = np.concatenate([np.full(f.size, f.low) for f in self.fields]).astype(dtype)
        high = np.concatenate([np.full(f.size, f.high) for f in self.fields]).astype(dtype)
        return low, high

    def unpack(self, rows: NDArray[Any]) -> dict[str, NDArray[Any]]:
        """Views of ``rows[..., field]`` by name (a one-float field loses its last axis)."""
        out = {}
        for f in self.fields:
            sl = self[f.name]
            out[f.name] = rows[..., sl.start] if f.size == 1 else rows[..., sl]
        return out

    def markdown(self, first: int = 0) -> str:
        """The row as a Markdown table: index, quantity, scaling, bound (fields from number ``first`` on)."""
        lines = ["| index | quantity | scaling | bound |", "|---|---|---|---|"]
        for f in self.fields[first:]:
            a = self.offsets[f.name]
            idx = f"{a}" if f.size == 1 else f"{a}-{a + f.size - 1}"
            lines.append(f"| {idx} | {f.doc} | {f.scaling} | [{f.low:g}, {f.high:g}] |")
        return "\n".join(lines)


# ----------------------------------------------------------------------------- state
STATE = Layout("state", [
    Field("attitude", 4, "quaternion of B relative to N, scalar first"),
    Field("rates", 3, "body rate w_B, rad/s (body components)"),
    Field("wheel_momentum", 2, "wheel momenta h1, h2 relative to the body, N m s"),
])
STATE_SIZE = STATE.size
X_Q = STATE.at("attitude")
X_W = STATE.at("rates")
X_H = STATE.at("wheel_momentum")

# ----------------------------------------------------------------------------- parameters
PARAMS = Layout("parameter row", [
    Field("inertia", 3, "principal inertia J1, J2, J3, kg m^2"),
    Field("wheel_inertia", 1, "wheel spin inertia Jw, kg m^2"),
    Field("max_torque", 1, "motor torque limit g_max, N m"),
    Field("max_wheel_momentum", 1, "wheel momentum limit h_max, N m s"),
    Field("wheel_time_constant", 1, "wheel servo time constant tau_h, s"),
    Field("residual_momentum", 1, "nominal |H| = H0, N m s"),
    Field("integration_step", 1, "largest RK4 step, s"),
    # derived on the hot path: a multiply is cheaper than a divide
    Field("inv_coupled_inertia", 3, "1 / diag(J - Jw S S^T), 1/(kg m^2)"),
    Field("inv_inertia12", 2, "1 / J1, 1 / J2, 1/(kg m^2)"),
    Field("inv_wheel_time_constant", 1, "1 / tau_h, 1/s"),
    Field("inv_max_torque", 1, "1 / g_max, 1/(N m)"),
])
N_PARAMS = PARAMS.size
P_J = PARAMS.at("inertia")
P_JW = PARAMS.at("wheel_inertia")
P_GMAX = PARAMS.at("max_torque")
P_HMAX = PARAMS.at("max_wheel_momentum")
P_TAUH = PARAMS.at("wheel_time_constant")
P_H0 = PARAMS.at("residual_momentum")
P_DT = PARAMS.at("integration_step")
P_MINV = PARAMS.at("inv_coupled_inertia")
P_JINV = PARAMS.at("inv_inertia12")
P_ITAUH = PARAMS.at("inv_wheel_time_constant")
P_IGMAX = PARAMS.at("inv_max_torque")

# ----------------------------------------------------------------------------- per-episode task constants
TASK = Layout("task row", [
    Field("c_in", 9, "target frame F_I as rows in N components (v_I = C_IN v_N), row-major"),
    Field("rest_attitudes", 8, "the two Eq. 13 rest attitudes, quaternions of B relative to N"),
    Field("sensor_axis", 3, "sensor axis sigma_B, unit, body components"),
    Field("target", 3, "target tau in F_I components (cos alpha, 0, sin alpha)"),
    Field("param_obs", 5, "observed parameter entries (J1, J2, J3, |H|, g_max), scaled"),
    Field("w_scale", 1, "rate scale of the observation, rad/s"),
    Field("shown_inertia", 3, "J the observation is built with (the drawn one, or the nominal one under realism's "
                              "parameter_knowledge='nominal'), kg m^2"),
])
TASK_SIZE = TASK.size
K_CIN = TASK.at("c_in")
K_REST = TASK.at("rest_attitudes")
K_SIGMA = TASK.at("sensor_axis")
K_TAU = TASK.at("target")
K_POBS = TASK.at("param_obs")
K_WSCALE = TASK.at("w_scale")
K_JSHOWN = TASK.at("shown_inertia")

# ----------------------------------------------------------------------------- reward configuration
REWARD_CONFIG = Layout("reward configuration", [
    Field("attitude_weight", 1, "w_att, weight of Delta-theta / pi"),
    Field("rate_weight", 1, "w_rate, s/rad"),
    Field("effort_weight", 1, "w_eff, weight of |a|^2 / 2"),
    Field("success_bonus", 1, "bonus on the step that succeeds"),
    Field("success_angle", 1, "success attitude tolerance, rad"),
    Field("success_rate", 1, "success rate tolerance, rad/s"),
    Field("control_period", 1, "dt, s"),
    Field("time_penalty", 1, "w_time, 1/s"),
    Field("shaping_weight", 1, "w_shape, weight of the potential-based shaping term (0: none)"),
    Field("shaping_gamma", 1, "gamma of the shaping term, gamma Phi(s') - Phi(s)"),
])
N_REWARD_CONFIG = REWARD_CONFIG.size
RW_ATT = REWARD_CONFIG.at("attitude_weight")
RW_RATE = REWARD_CONFIG.at("rate_weight")
RW_EFFORT = REWARD_CONFIG.at("effort_weight")
RW_BONUS = REWARD_CONFIG.at("success_bonus")
RW_ANGLE = REWARD_CONFIG.at("success_angle")
RW_RATE_TOL = REWARD_CONFIG.at("success_rate")
RW_DT = REWARD_CONFIG.at("control_period")
RW_TIME = REWARD_CONFIG.at("time_penalty")
RW_SHAPE = REWARD_CONFIG.at("shaping_weight")
RW_SHAPE_GAMMA = REWARD_CONFIG.at("shaping_gamma")

# ----------------------------------------------------------------------------- output terms of a step
TERMS = Layout("step terms", [
    Field("reward", 1, "the reward (sum of the reward_* terms)"),
    Field("reward_attitude", 1, "-w_att Delta-theta / pi dt"),
    Field("reward_rate", 1, "-w_rate |w| dt"),
    Field("reward_effort", 1, "-w_eff |a|^2 / 2 dt"),
    Field("reward_success", 1, "bonus * success"),
    Field("attitude_error", 1, "Delta-theta to the nearer rest attitude, rad"),
    Field("pointing_error", 1, "angle(sigma, tau), rad"),
    Field("rate_norm", 1, "|w|, rad/s"),
    Field("is_success", 1, "1 when the success criterion holds"),
    Field("torque_limited", 1, "1 when a wheel was at its torque limit at some RK4 stage"),
    Field("momentum_limited", 1, "1 when a wheel at |h| >= h_max was stopped from going further"),
    Field("effort_abs_1", 1, "integral of |g1| dt over the step, N m s"),
    Field("effort_abs_2", 1, "integral of |g2| dt over the step, N m s"),
    Field("effort_sq", 1, "integral of |g|^2 dt over the step, N^2 m^2 s"),
    Field("reward_time", 1, "-w_time dt"),
    Field("reward_shaping", 1, "w_shape (gamma Phi(s') - Phi(s)), Phi = -ln(1 + Delta-theta / tol) - ln(1 + |w| / "
                               "tol_rate), Phi = 0 on success"),
])
TERM_SIZE = TERMS.size
TERM_NAMES = TERMS.names
T_REWARD = TERMS.at("reward")
T_R_ATT = TERMS.at("reward_attitude")
T_R_RATE = TERMS.at("reward_rate")
T_R_EFFORT = TERMS.at("reward_effort")
T_R_SUCCESS = TERMS.at("reward_success")
T_ATT = TERMS.at("attitude_error")
T_POINT = TERMS.at("pointing_error")
T_RATE = TERMS.at("rate_norm")
T_SUCCESS = TERMS.at("is_success")
T_TSAT = TERMS.at("torque_limited")
T_HSAT = TERMS.at("momentum_limited")
T_EFF1 = TERMS.at("effort_abs_1")
T_EFF2 = TERMS.at("effort_abs_2")
T_EFFSQ = TERMS.at("effort_sq")
T_R_TIME = TERMS.at("reward_time")
T_R_SHAPE = TERMS.at("reward_shaping")
#: the reward terms that sum to the reward (in ``info`` under these names)
REWARD_TERMS = ("reward_attitude", "reward_rate", "reward_effort", "reward_success", "reward_time", "reward_shaping")

# ----------------------------------------------------------------------------- observation
OBS = Layout("observation", [
    Field("c_ib", 9, "C_IB, body -> target frame F_I rotation matrix (row-major); F_I has o3 along H and tau "
                     "in the o1-o3 plane (paper Eq. 5)", "none", -1.0, 1.0, shape=(3, 3)),
    Field("rates", 3, "body rate w (body components)", "/ w_scale = 2.6 h_max / min J", -1.0, 1.0,
          si="w_scale", unit="rad/s"),
    Field("wheel_momentum", 2, "wheel momenta h1, h2", "/ h_max", -1.1, 1.1, si="max_wheel_momentum", unit="N m s"),
    Field("sensor_axis", 3, "sensor axis sigma (body)", "unit", -1.0, 1.0),
    Field("target", 3, "target tau (body)", "unit", -1.0, 1.0),
    Field("momentum_direction", 3, "direction of H (body)", "unit", -1.0, 1.0),
    Field("attitude_error", 1, "attitude error Delta-theta to the nearest rest attitude", "/ pi", 0.0, 1.0,
          si="pi", unit="rad"),
    Field("pointing_error", 1, "pointing error, angle between sigma and tau", "/ pi", 0.0, 1.0, si="pi", unit="rad"),
    Field("inertia", 3, "J1, J2, J3", "/ nominal", 0.0, 2.0, si="inertia", unit="kg m^2"),
    Field("residual_momentum", 1, "residual momentum H0", "/ h_max", 0.0, 1.0, si="max_wheel_momentum",
          unit="N m s"),
    Field("max_torque", 1, "torque limit g_max", "/ nominal", 0.0, 2.0, si="max_torque", unit="N m"),
])
OBS_SIZE = OBS.size
OBS_LOW, OBS_HIGH = OBS.bounds(np.float32)

# ----------------------------------------------------------------------------- the precision observation
#: ``symlog(x; x0, x_max) = sign(x) ln(1 + |x| / x0) / ln(1 + x_max / x0)``, saturated at +-1: linear below x0,
#: logarithmic above, so 0.1 deg is 0.28 of the attitude entries' range instead of 5.6e-4 of the error entry's
PRECISION_ANGLE_FLOOR = 1e-4  # rad (0.0057 deg)
PRECISION_RATE_FLOOR = 1e-5  # rad/s (5.7e-4 deg/s)
PRECISION_MOMENTUM_FLOOR = 1e-4  # N m s
#: ``observation="precision"``: the v0 entries, then entries that resolve the paper's 0.1 deg and 0.01 deg/s
OBS_PRECISION = Layout("precision observation", [
    *OBS.fields,
    Field("error_vector", 3, "rotation vector from the body to the nearer rest attitude, body components "
                             "(axis times Delta-theta)", "symlog(x; 1e-4 rad, pi)", -1.0, 1.0),
    Field("rates_fine", 3, "body rate w (body components)", "symlog(x; 1e-5 rad/s, w_scale)", -1.0, 1.0),
    Field("wheel_momentum_offset", 2, "h - h_rest: wheel momenta minus their values at rest in the nearer rest "
                                      "attitude (the H of the current state)", "symlog(x; 1e-4 N m s, 2.2 h_max)",
          -1.0, 1.0),
], doc="symlog(x; x0, x_max) = sign(x) ln(1 + |x| / x0) / ln(1 + x_max / x0), saturated at +-1, linear below x0. "
       "In the standard entries 0.1 deg is 5.6e-4 of the error entry's range and invisible in C_IB; here it is 0.28 "
       "of the error vector's.")
OBS_PRECISION_SIZE = OBS_PRECISION.size
OBS_PRECISION_LOW, OBS_PRECISION_HIGH = OBS_PRECISION.bounds(np.float32)
O_EVEC = OBS_PRECISION.at("error_vector")
O_WFINE = OBS_PRECISION.at("rates_fine")
O_HOFF = OBS_PRECISION.at("wheel_momentum_offset")
#: observation layouts by the env's ``observation`` keyword; each starts with the standard entries
OBSERVATIONS = {"standard": OBS, "precision": OBS_PRECISION}
assert all(layout.fields[:len(OBS.fields)] == OBS.fields for layout in OBSERVATIONS.values())
#: the kernels' code of each observation layout (0: the standard one, no entries beyond it)
OBSERVATION_CODES = {name: code for code, name in enumerate(OBSERVATIONS)}
assert OBSERVATION_CODES["standard"] == 0
O_CIB = OBS.at("c_ib")
O_W = OBS.at("rates")
O_H = OBS.at("wheel_momentum")
O_SIGMA = OBS.at("sensor_axis")
O_TAU = OBS.at("target")
O_HDIR = OBS.at("momentum_direction")
O_ATT = OBS.at("attitude_error")
O_POINT = OBS.at("pointing_error")
O_J = OBS.at("inertia")
O_H0 = OBS.at("residual_momentum")
O_GMAX = OBS.at("max_torque")
# the task's observed-parameter block is copied as is into the observation's parameter entries
assert OBS["inertia"].start + TASK.field("param_obs").size == OBS["max_torque"].stop


@dataclass(frozen=True)
class ObservationScales:
    """What turns observation entries back into SI quantities (fixed by the env's configuration)."""

    w_scale: float  # rad/s per unit of the rate entries
    max_wheel_momentum: float  # N m s per unit of the wheel and |H| entries
    inertia: tuple[float, float, float]  # nominal J, kg m^2
    max_torque: float  # nominal g_max, N m

    def as_row(self) -> FloatArray:
        """(w_scale, h_max, J1, J2, J3, g_max) for compiled decoders."""
        row: FloatArray = np.array([self.w_scale, self.max_wheel_momentum, *self.inertia, self.max_torque])
        return row


@dataclass(frozen=True)
class Observation:
    """A batch of observations in SI units (leading batch axis): :data:`OBS`'s entries, in its order."""

    c_ib: FloatArray  # (N, 3, 3) body -> F_I
    rates: FloatArray  # (N, 3) rad/s
    wheel_momentum: FloatArray  # (N, 2) N m s
    sensor_axis: FloatArray  # (N, 3) body
    target: FloatArray  # (N, 3) body
    momentum_direction: FloatArray  # (N, 3) body
    attitude_error: FloatArray  # (N,) rad
    pointing_error: FloatArray  # (N,) rad
    inertia: FloatArray  # (N, 3) kg m^2
    residual_momentum: FloatArray  # (N,) N m s
    max_torque: FloatArray  # (N,) N m

    @property
    def t_bi(self) -> FloatArray:
        """The paper's T_BI (F_I -> body) = C_IB^T, (N, 3, 3)."""
        return np.swapaxes(self.c_ib, -1, -2)

    @property
    def target_frame_target(self) -> FloatArray:
        """tau in F_I components, (N, 3)."""
        tau: FloatArray = np.einsum("nij,nj->ni", self.c_ib, self.target)
        return tau


# the decoder is driven by the table: one attribute per entry, and every entry's ``si`` factor exists
assert tuple(f.name for f in dataclasses.fields(Observation)) == OBS.names
assert all(f.si in ("", "pi") or f.si in ObservationScales.__dataclass_fields__ for f in OBS.fields)


def decode_observation(observations: Any, scales: ObservationScales, observation: str = "standard") -> Observation:
    """SI quantities of the standard entries from observations (N, size) of the named layout
    (:data:`OBSERVATIONS`; float32 or float64): every layout starts with :data:`OBS`'s entries."""
    layout = OBSERVATIONS.get(observation)
    if layout is None:
        raise ValueError(f"observation must be one of {sorted(OBSERVATIONS)}, got {observation!r}")
    o = np.asarray(observations, dtype=np.float64)
    if o.ndim != 2 or o.shape[1] != layout.size:
        raise ValueError(f"observations must have shape (N, {layout.size}) ({observation!r} observation), "
                         f"got {o.shape}")
    values: dict[str, FloatArray] = {}
    for f, raw in zip(OBS.fields, OBS.unpack(o[:, :OBS_SIZE]).values(), strict=True):
        if f.si:
            raw = raw * (math.pi if f.si == "pi" else np.asarray(getattr(scales, f.si)))
        values[f.name] = raw.reshape(-1, *f.shape) if f.shape else raw
    return Observation(**values)
