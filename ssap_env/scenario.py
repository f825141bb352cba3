"""Episode set-up shared by the single and the vector env: configuration and reset draws.

A :class:`Scenario` validates the env keywords once and then, for each reset, draws
the parameters (domain randomization), the initial state and the target, and packs the
per-episode constants for the compiled transition (:mod:`ssap_env.transition`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.attitude import dcm_from_quat
from ssap_env.dynamics import MODES, momentum_body
from ssap_env.geometry import reference_axis, rest_attitudes, sample_admissible_targets, target_frame
from ssap_env.increment_shape import check_increment_linear
from ssap_env.initial_states import (
    H_DIRECTION,
    near_target_states,
    paper_states,
    rates_for_momentum,
    rest_states,
    shoemake_quaternions,
    state_from_parts,
)
from ssap_env.layout import (
    N_REWARD_CONFIG,
    OBSERVATIONS,
    RW_ANGLE,
    RW_ATT,
    RW_BONUS,
    RW_DT,
    RW_EFFORT,
    RW_RATE,
    RW_RATE_TOL,
    RW_SHAPE,
    RW_SHAPE_GAMMA,
    RW_TIME,
    STATE,
    Layout,
    ObservationScales,
)
from ssap_env.observation_extras import ObservationExtras, check_observation_extras, observation_layout
from ssap_env.params import SpacecraftParams
from ssap_env.realism import Realism, as_realism_sets
from ssap_env.transition import task_rows

__all__ = ["Scenario", "DEFAULT_CONTROL_PERIOD", "DEFAULT_TIME_LIMIT", "PAPER_SENSOR_ELEVATION",
           "PAPER_TARGET_ELEVATION", "RESET_OPTION_KEYS", "RANDOMIZABLE", "INITIAL_STATES", "NEAR_TARGET_DEG"]

FloatArray = NDArray[np.float64]
#: the env's default control period, s (see the manual: momentum mode at 0.5 s keeps the paper's law exact)
DEFAULT_CONTROL_PERIOD = 0.5
#: the default episode length, s (the paper's slowest Table 1 runs take about 1,000 s)
DEFAULT_TIME_LIMIT = 1500.0
PAPER_SENSOR_ELEVATION = math.pi / 9  # lambda, paper Section 4
PAPER_TARGET_ELEVATION = math.pi / 6  # alpha, paper Section 4
RESET_OPTION_KEYS = ("attitude", "rates", "wheel_momentum", "target")
_STATE_OPTIONS = RESET_OPTION_KEYS[:3]  # the reset options that give (part of) the initial state
RANDOMIZABLE = ("residual_momentum", "max_torque", "inertia")
TARGETS = ("paper", "random")
INITIAL_STATES = ("paper", "rest", "near_target")
#: the default range of a near-target start's pointing error, deg (the final capture: where agents park)
NEAR_TARGET_DEG = (0.2, 5.0)


def _real(name: str, value: Any, low: float, high: float, *, low_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    ok = math.isfinite(v) and (v > low if low_open else v >= low) and v <= high
    if not ok:
        lo = "(" if low_open else "["
        raise ValueError(f"{name} must be in {lo}{low:g}, {high:g}], got {value!r}")
    return v


def _vector3(name: str, value: Any) -> FloatArray:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be 3 real numbers, got {value!r}") from exc
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) < 1e-12:
        raise ValueError(f"{name} must be a finite 3-vector of nonzero length, got {value!r}")
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class Scenario:
    """Validated env configuration (see the env docstring for each keyword)."""

    params: SpacecraftParams = field(default_factory=SpacecraftParams)
    action_mode: str = "momentum"
    #: the linear share c of an increment action's step, s(a) = (1 - c) a^3 + c a (ssap_env.increment_shape)
    increment_linear: float = 0.0
    control_period: float = DEFAULT_CONTROL_PERIOD
    sensor_axis: Sequence[float] | None = None
    target: str | Sequence[float] = "paper"
    #: a start distribution of INITIAL_STATES, or a mixture {name: weight}: each episode draws one by weight
    initial_state: str | Mapping[str, float] = "paper"
    #: (low, high), deg: the pointing error a "near_target" start draws uniformly, at rest
    near_target_deg: tuple[float, float] = NEAR_TARGET_DEG
    randomize: Mapping[str, float] | None = None
    attitude_weight: float = 1.0
    rate_weight: float = 1.0
    effort_weight: float = 0.0
    success_bonus: float = 10.0
    time_penalty: float = 0.1
    success_angle_deg: float = 0.1
    success_rate_deg_s: float = 0.01
    #: observation layout: "standard" (v0's) or "precision" (v0's entries plus fine-scale ones; ssap_env.layout)
    observation: str = "standard"
    #: opt-in entries appended to the observation (ssap_env.observation_extras): none, a name or names
    observation_extras: Sequence[str] | str | None = ()
    #: weight and gamma of the potential-based shaping term (0: none; the env docstring's Rewards)
    shaping_weight: float = 0.0
    shaping_gamma: float = 0.995
    #: opt-in imperfections (ssap_env.realism): a Realism, a mapping of knobs, a preset name, or None (ideal); or a
    #: mixture (a list of knob sets or a mixture name): each episode draws one set
    realism: Realism | Mapping[str, Any] | str | Sequence[Realism | Mapping[str, Any] | str] | None = None
    # derived in __post_init__
    n_substeps: int = field(init=False, repr=False)
    sigma_b: FloatArray = field(init=False, repr=False)
    spread: dict[str, float] = field(init=False, repr=False)
    reward_config: FloatArray = field(init=False, repr=False)
    w_scale: float = field(init=False, repr=False)
    start_modes: tuple[str, ...] = field(init=False, repr=False)
    start_cdf: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.params, SpacecraftParams):
            raise TypeError(f"params must be a SpacecraftParams, got {type(self.params).__name__}")
        if self.action_mode not in MODES:
            raise ValueError(f"action_mode must be one of {sorted(MODES)}, got {self.action_mode!r}")
        object.__setattr__(self, "increment_linear", check_increment_linear(self.increment_linear, self.action_mode))
        dt = self.params.integration_step
        period = _real("control_period", self.control_period, 0.0, 3600.0, low_open=True)
        n_sub = round(period / dt)
        if n_sub < 1 or abs(n_sub * dt - period) > 1e-9 * period:
            raise ValueError(
                f"control_period must be a positive multiple of params.integration_step = {dt:g} s, got {period!r}"
            )
        object.__setattr__(self, "control_period", period)
        object.__setattr__(self, "n_substeps", n_sub)
        sigma = (np.array([math.cos(PAPER_SENSOR_ELEVATION), 0.0, math.sin(PAPER_SENSOR_ELEVATION)])
                 if self.sensor_axis is None else _vector3("sensor_axis", self.sensor_axis))
        object.__setattr__(self, "sigma_b", sigma)
        if isinstance(self.target, str):
            if self.target not in TARGETS:
                raise ValueError(f"target must be one of {TARGETS} or a unit 3-vector, got {self.target!r}")
        else:
            tau = _vector3("target", self.target)
            rest_attitudes(sigma, H_DIRECTION, tau)  # raises if infeasible for H along N3
            object.__setattr__(self, "target", tuple(tau))
        self._check_initial_state()
        if self.randomize is not None and not isinstance(self.randomize, Mapping):
            raise TypeError(f"randomize must be a mapping of {RANDOMIZABLE} to relative spreads in [0, 0.9], "
                            f"got {self.randomize!r}")
        spread = dict(self.randomize or {})
        unknown = set(spread) - set(RANDOMIZABLE)
        if unknown:
            raise ValueError(f"randomize keys must be among {RANDOMIZABLE}, got {sorted(unknown)}")
        for k, v in spread.items():
            spread[k] = _real(f"randomize[{k!r}]", v, 0.0, 0.9)
        self._check_randomization(spread)
        object.__setattr__(self, "spread", spread)
        for name in ("attitude_weight", "rate_weight", "effort_weight", "success_bonus", "time_penalty"):
            _real(name, getattr(self, name), 0.0, 1e6)
        _real("shaping_weight", self.shaping_weight, 0.0, 1e6)
        _real("shaping_gamma", self.shaping_gamma, 0.0, 1.0)
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {sorted(OBSERVATIONS)}, got {self.observation!r}")
        object.__setattr__(self, "observation_extras", check_observation_extras(self.observation_extras))
        _real("success_angle_deg", self.success_angle_deg, 0.0, 180.0, low_open=True)
        _real("success_rate_deg_s", self.success_rate_deg_s, 0.0, 1e3, low_open=True)
        rw = np.zeros(N_REWARD_CONFIG)
        rw[RW_ATT], rw[RW_RATE], rw[RW_EFFORT] = self.attitude_weight, self.rate_weight, self.effort_weight
        rw[RW_BONUS] = self.success_bonus
        rw[RW_ANGLE] = math.radians(self.success_angle_deg)
        rw[RW_RATE_TOL] = math.radians(self.success_rate_deg_s)
        rw[RW_DT] = period
        rw[RW_TIME] = self.time_penalty
        rw[RW_SHAPE] = self.shaping_weight
        rw[RW_SHAPE_GAMMA] = self.shaping_gamma
        rw.setflags(write=False)
        object.__setattr__(self, "reward_config", rw)
        jmin = min(self.params.inertia) * (1.0 - spread.get("inertia", 0.0))
        object.__setattr__(self, "w_scale", 2.6 * self.params.max_wheel_momentum / jmin)
        object.__setattr__(self, "realism", as_realism_sets(self.realism))

    @property
    def observation_layout(self) -> Layout:
        """The observation's layout (``observation`` keyword, then the ``observation_extras``)."""
        return observation_layout(self.observation, tuple(self.observation_extras or ()))

    @property
    def extras(self) -> ObservationExtras:
        """What writes the ``observation_extras`` entries, after the ``observation`` layout's own."""
        return ObservationExtras(tuple(self.observation_extras or ()), OBSERVATIONS[self.observation].size)

    @property
    def realism_knobs(self) -> Realism:
        """The validated :class:`~ssap_env.realism.Realism` of a single knob set (``realism`` after
        ``__post_init__``); a mixture has several: :attr:`realism_sets`."""
        if not isinstance(self.realism, Realism):
            raise TypeError(f"realism is a mixture of {len(self.realism_sets)} knob sets; use realism_sets")
        return self.realism

    @property
    def realism_sets(self) -> tuple[Realism, ...]:
        """The knob sets an episode draws from: one, or a mixture's (each episode draws one uniformly)."""
        if isinstance(self.realism, Realism):
            return (self.realism,)
        assert isinstance(self.realism, tuple)  # __post_init__ made it one Realism or a tuple of them
        return self.realism

    @property
    def observation_scales(self) -> ObservationScales:
        """What turns this configuration's observations into SI units (:func:`ssap_env.layout.decode_observation`)."""
        p = self.params
        return ObservationScales(w_scale=self.w_scale, max_wheel_momentum=p.max_wheel_momentum, inertia=p.inertia,
                                 max_torque=p.max_torque)

    def _check_initial_state(self) -> None:
        start = self.initial_state
        if isinstance(start, Mapping):
            if not start or set(start) - set(INITIAL_STATES):
                raise ValueError(f"initial_state as a mixture must map names among {INITIAL_STATES} to weights, "
                                 f"got {dict(start)!r}")
            weights = np.array([_real(f"initial_state[{k!r}]", v, 0.0, 1e6) for k, v in start.items()])
            if weights.sum() <= 0.0:
                raise ValueError(f"initial_state weights must not all be 0, got {dict(start)!r}")
            modes = tuple(start)
            cdf = np.cumsum(weights) / weights.sum()
        elif isinstance(start, str) and start in INITIAL_STATES:
            modes, cdf = (start,), np.ones(1)
        else:
            raise ValueError(f"initial_state must be one of {INITIAL_STATES} or a mapping of them to weights, "
                             f"got {start!r}")
        cdf.setflags(write=False)
        object.__setattr__(self, "start_modes", modes)
        object.__setattr__(self, "start_cdf", cdf)
        rng_deg = self.near_target_deg
        if isinstance(rng_deg, (str, bytes)) or not isinstance(rng_deg, Sequence) or len(rng_deg) != 2:
            raise ValueError(f"near_target_deg must be (low, high) in deg, got {rng_deg!r}")
        lo = _real("near_target_deg[0]", rng_deg[0], 0.0, 90.0)
        hi = _real("near_target_deg[1]", rng_deg[1], 0.0, 90.0)
        if lo > hi:
            raise ValueError(f"near_target_deg must have low <= high, both in [0, 90] deg, got {rng_deg!r}")
        object.__setattr__(self, "near_target_deg", (lo, hi))

    def _check_randomization(self, spread: Mapping[str, float]) -> None:
        p = self.params
        r_h = spread.get("residual_momentum", 0.0)
        if p.residual_momentum * (1 + r_h) >= p.max_wheel_momentum:
            raise ValueError(
                f"randomize['residual_momentum'] = {r_h:g} lets H0 reach {p.residual_momentum * (1 + r_h):g} N m s, "
                f"not below max_wheel_momentum = {p.max_wheel_momentum:g}; allowed range [0, "
                f"{p.max_wheel_momentum / p.residual_momentum - 1:.4g})"
            )
        r_j = spread.get("inertia", 0.0)
        j = np.array(p.inertia)
        for i in range(3):
            if j[i] * (1 + r_j) > (j.sum() - j[i]) * (1 - r_j):
                raise ValueError(f"randomize['inertia'] = {r_j:g} can break the triangle inequality of J = {p.inertia}")
        if p.wheel_inertia > 0.05 * min(j[:2]) * (1 - r_j):
            raise ValueError(f"randomize['inertia'] = {r_j:g} makes wheel_inertia too large against J")

    # ------------------------------------------------------------------ per-episode draws
    def draw_params(self, rng: np.random.Generator) -> SpacecraftParams:
        """Parameters of one episode: nominal, or uniformly spread (3 + 1 + 1 draws)."""
        if not self.spread:
            return self.params
        p = self.params
        d = rng.random(5) * 2.0 - 1.0
        changes: dict[str, Any] = {}
        if "inertia" in self.spread:
            changes["inertia"] = tuple(float(v) for v in np.array(p.inertia) * (1 + self.spread["inertia"] * d[:3]))
        if "residual_momentum" in self.spread:
            changes["residual_momentum"] = p.residual_momentum * (1 + self.spread["residual_momentum"] * d[3])
        if "max_torque" in self.spread:
            changes["max_torque"] = p.max_torque * (1 + self.spread["max_torque"] * d[4])
        return p.replace(**changes)

    def draw_start_mode(self, rng: np.random.Generator) -> str:
        """The episode's start distribution: the one named, or one of a mixture's (one draw, by weight)."""
        if len(self.start_modes) == 1:
            return self.start_modes[0]
        return self.start_modes[min(int(np.searchsorted(self.start_cdf, rng.random(), side="right")),
                                    len(self.start_modes) - 1)]

    def draw_state(self, rng: np.random.Generator, params: SpacecraftParams,
                   options: Mapping[str, Any], mode: str = "paper") -> FloatArray:
        """Initial state row (9,) of a "paper" or "rest" start: explicit parts from ``options``, the rest drawn."""
        j = np.array(params.inertia)
        h0 = params.residual_momentum
        explicit = [k for k in _STATE_OPTIONS if k in options]
        if not explicit:
            if mode == "rest":
                row: FloatArray = rest_states(rng, 1, self.sigma_b, h0)[0]
            else:
                row = paper_states(rng, 1, j, h0)[0]
            return row
        # Draw what is missing the way the paper's distribution would.
        draws = rng.random(5)
        q = options.get("attitude")
        if q is None:
            q = shoemake_quaternions(draws[None, 0:3])[0]
        h = options.get("wheel_momentum")
        if h is None:
            h = (2.0 * draws[3:5] - 1.0) * h0
        w = options.get("rates")
        if w is None:
            q_unit = state_from_parts(q, np.zeros(3), np.zeros(2))[STATE["attitude"]]
            w = rates_for_momentum(q_unit, np.asarray(h, dtype=np.float64), h0 * H_DIRECTION, j)
        return state_from_parts(q, w, h)

    def draw_target(self, rng: np.random.Generator, h_n: FloatArray, options: Mapping[str, Any]) -> FloatArray:
        """Target tau_N: explicit (options or keyword), the paper's alpha, or admissible random."""
        if "target" in options:
            return _vector3("reset option 'target'", options["target"])
        if isinstance(self.target, tuple):
            return np.array(self.target)
        if self.target == "random":
            target: FloatArray = sample_admissible_targets(rng, self.sigma_b, h_n, 1)[0]
            return target
        frame = target_frame(h_n, reference_axis(h_n))
        a = PAPER_TARGET_ELEVATION
        paper_target: FloatArray = frame.T @ np.array([math.cos(a), 0.0, math.sin(a)])
        return paper_target

    def reset_draw(self, rng: np.random.Generator, options: Mapping[str, Any] | None) -> dict[str, Any]:
        """All per-episode arrays for one reset: state, parameter row, task row and info."""
        options = {} if options is None else options
        if not isinstance(options, Mapping):
            raise TypeError(f"reset options must be a dict, got {type(options).__name__}")
        unknown = set(options) - set(RESET_OPTION_KEYS)
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed keys: {RESET_OPTION_KEYS}")
        params = self.draw_params(rng)
        mode = self.draw_start_mode(rng)
        near = mode == "near_target" and not any(k in options for k in _STATE_OPTIONS)
        if near:  # the start is drawn about the target, so the target comes first (H along N3, as for the others)
            tau = self.draw_target(rng, params.residual_momentum * H_DIRECTION, options)
            x = near_target_states(rng, 1, self.sigma_b, params.residual_momentum, tau,
                                   (math.radians(self.near_target_deg[0]), math.radians(self.near_target_deg[1])))[0]
        else:
            x = self.draw_state(rng, params, options, mode)
        h_n = dcm_from_quat(x[STATE["attitude"]]) @ momentum_body(x, params.as_row())
        h_norm = float(np.linalg.norm(h_n))
        if not (1e-9 < h_norm < params.max_wheel_momentum):
            raise ValueError(
                f"the initial state has total angular momentum |H| = {h_norm:.6g} N m s; allowed range "
                f"(1e-9, max_wheel_momentum = {params.max_wheel_momentum:g}) so that the wheels can hold it at rest"
            )
        h = x[STATE["wheel_momentum"]]
        if np.any(np.abs(h) > params.max_wheel_momentum):
            raise ValueError(
                f"reset option 'wheel_momentum' = {h.tolist()} N m s is outside the allowed range "
                f"[-max_wheel_momentum, max_wheel_momentum] = [-{params.max_wheel_momentum:g}, "
                f"{params.max_wheel_momentum:g}] N m s per wheel"
            )
        if not near:
            tau = self.draw_target(rng, h_n, options)
        geo = rest_attitudes(self.sigma_b, h_n, tau)
        nominal = self.params
        param_obs = np.array([
            params.inertia[0] / nominal.inertia[0], params.inertia[1] / nominal.inertia[1],
            params.inertia[2] / nominal.inertia[2], h_norm / params.max_wheel_momentum,
            params.max_torque / nominal.max_torque,
        ])
        shown = params
        if self.realism_sets[0].parameter_knowledge == "nominal":  # what a flight controller knows (one per mixture)
            param_obs = np.array([1.0, 1.0, 1.0, nominal.residual_momentum / params.max_wheel_momentum, 1.0])
            shown = nominal
        task = task_rows(geo.c_in, geo.quat, self.sigma_b[None], geo.alpha, param_obs[None],
                         np.array([self.w_scale]), np.array([shown.inertia]))[0]
        info = {
            "target": tau,
            "residual_momentum": h_norm,
            "max_torque": params.max_torque,
            "inertia": params.inertia,
            "feasibility_margin_deg": float(np.degrees(geo.margin[0])),
            "rest_attitudes": geo.quat[0],
        }
        if len(self.start_modes) > 1:
            info["initial_state"] = mode
        return {"x": x, "params": params, "p": params.as_row(), "task": task, "info": info, "geometry": geo}
