"""``UnderactuatedPointing-v0``: single-axis pointing with two reaction wheels."""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from ssap_env.dynamics import MODES
from ssap_env.hold import advance_hold, check_hold_bonus, check_hold_time, pay_bonus_when_declared, start_hold
from ssap_env.ideal_path import IdealPath
from ssap_env.increment_shape import shape_increment
from ssap_env.info import single_step_info
from ssap_env.keywords import check_keywords, keyword_names
from ssap_env.layout import OBS, OBS_SIZE, OBSERVATIONS, T_ATT, T_POINT, T_REWARD, T_SUCCESS, TERM_SIZE
from ssap_env.observation_extras import EXTRAS
from ssap_env.params import SpacecraftParams
from ssap_env.realism import Realism
from ssap_env.realism.runtime import RealisticPath
from ssap_env.scenario import DEFAULT_CONTROL_PERIOD, DEFAULT_TIME_LIMIT, NEAR_TARGET_DEG, Scenario

__all__ = ["UnderactuatedPointingEnv", "DEFAULT_TIME_LIMIT", "DEFAULT_CONTROL_PERIOD", "make_env"]



class UnderactuatedPointingEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Point a body axis of a spacecraft with two working reaction wheels.

    ## Description
    A rigid spacecraft (principal inertia J) has reaction wheels about body e1 and e2;
    the wheel about e3 has failed. The total angular momentum H (|H| = H0 > 0) is
    constant in inertial space, so the spacecraft can only come to rest with all of H
    stored in the two wheels, i.e. with H in the e1-e2 plane. The task is to bring the
    body-fixed sensor axis sigma onto an inertially fixed target tau and stop there
    (Avanzini, Zavoli, De Matteis, Giulietti, Aerosp. Sci. Technol. 124, 2022). Targets
    are only drawn where the paper's feasibility condition (Eq. 11,
    |alpha| <= pi/2 - |lambda|) admits them; each admissible target has exactly two rest
    attitudes (Eq. 13). Physics: exact coupled body/wheel dynamics, RK4 with steps of
    ``params.integration_step`` (50 ms) inside each control period
    (:mod:`ssap_env.dynamics`). Quaternions are scalar first, body relative to inertial.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``, one entry per wheel (e1, e2), held for one control
    period. Actions outside [-1, 1] are clipped and ``info["action_clipped"]`` is True;
    NaN or inf raises ``ValueError``.

    | action_mode | meaning of a_i | physical command |
    |---|---|---|
    | ``"momentum"`` (default) | commanded wheel momentum | h_cmd,i = a_i h_max (N m s), tracked by the wheel servo dh/dt = (h_cmd - h)/tau_h (paper Eq. 22) inside the integrator |
    | ``"torque"`` | motor torque | g_i = a_i g_max (N m), zero-order hold |
    | ``"increment"`` (Precision) | change of the wheel momentum | h_cmd,i = clip(h_i + a_i^3 g_max (2 tau_h + dt), +-h_max), h_i the wheel's momentum when the command is issued, then as ``"momentum"`` |

    ``"increment"``: a = 0 holds each wheel where it is (the equilibrium action is 0 at
    every rest attitude, where v0's momentum command must hit the rest attitude's wheel
    momenta to ~1e-3 h_max), a = +-1 keeps the motor at +-g_max for the whole period,
    and the cube makes small actions fine (a = 0.1 moves a wheel by 4.5e-5 N m s at the
    defaults). A momentum command u converts exactly: a = cbrt((u - h) / (g_max (2 tau_h
    + dt))) clipped to [-1, 1] gives the same trajectory (the analytic policy does this).
    ``increment_linear`` = c in [0, 1] (opt-in, increment mode only; default 0, the cube) moves a
    wheel by ((1 - c) a^3 + c a) g_max (2 tau_h + dt) instead: the step keeps a slope c at a = 0,
    where the cube's slope 3 a^2 vanishes and a policy's small outputs near the target barely move
    the wheels (docs/realism.md, "Why they park"); a = +-1 is still full scale
    (:mod:`ssap_env.increment_shape`).

    In both modes |g_i| <= g_max, and a wheel at |h_i| >= h_max is not driven further
    outward (``info["torque_limited"]``, ``info["momentum_limited"]``).

    The default is momentum mode at a 0.5 s control period: the paper's controller is
    a wheel-momentum command law, so the analytic policy acts through this interface
    exactly as in the paper with its wheel servo running continuously in the
    integrator, and 0.5 s keeps the paper's 250-650 s maneuvers at 500-1300 steps for
    RL. Torque mode at 0.5 s is much coarser (the servo pole tau_h = 0.2 s cannot be
    closed by the policy); use ``control_period=0.05`` or ``0.1`` there.

    ## Observation Space
    ``Box(low, high, ({obs_size},), float32)``, the table generated from :data:`ssap_env.layout.OBS`:

    {observation_table}

    With the sensor axis and H0, entries 0-13 are the full state relative to the
    target (the tau elevation alpha is atan2 of entries 17-22), so any policy, analytic
    or learned, can act from the observation alone; 25-29 carry the randomized
    parameters.

    {variant_tables}

    {extras_table}

    ## Rewards
    Per step of length dt = control_period::

        r = -dt (w_att Delta-theta / pi + w_rate |w| + w_eff |a|^2 / 2 + w_time) + bonus * success

    Delta-theta (rad) is the eigenaxis angle to the nearer of the two rest attitudes
    (paper's Delta-theta = 2 acos q_e, computed as 2 atan2(|q_v|, |q0|)), |w| in rad/s.
    Defaults w_att = 1, w_rate = 1 s/rad, w_eff = 0, w_time = 0.1 1/s
    (``time_penalty``), bonus = 10. The time penalty makes the return grow with an
    earlier success: without it, hovering a few tenths of a degree off the target
    costs almost nothing and agents learned to approach fast but never meet the
    paper's tight criterion. The terms are in ``info`` as ``reward_attitude``,
    ``reward_rate``, ``reward_effort``, ``reward_time``, ``reward_success`` and
    ``reward_shaping`` (0 unless ``shaping_weight`` > 0) and sum to the reward::

        reward_shaping = w_shape (gamma Phi(s') - Phi(s)),  Phi = -ln(1 + Delta-theta / tol) - ln(1 + |w| / tol_w)

    with tol, tol_w the success tolerances and Phi(s') = 0 on the step that succeeds.
    Potential-based (Ng, Harada, Russell 1999): for an agent with discount ``gamma =
    shaping_gamma`` it leaves the optimal policy unchanged, and being logarithmic it
    rewards 1 deg -> 0.1 deg as much as 10 deg -> 1 deg. ``UnderactuatedPointingPrecision-v0``:
    ``shaping_weight=1``, ``shaping_gamma=0.995`` (the discount of its PPO and SAC settings).

    ## Starting State
    ``initial_state="paper"`` (default): the paper's Monte Carlo distribution (Section
    4.2): uniform random attitude (Shoemake), h_i0 = (2 s_i - 1) H0 with s_i uniform,
    w0 = J^-1 (T_BI (0, 0, H0) - h), so H lies along N's third axis.
    ``initial_state="rest"``: at rest with sigma along a uniformly drawn admissible
    direction. ``initial_state="near_target"``: captures, at rest with sigma drawn
    ``near_target_deg`` = (low, high) deg from the episode's target (uniform angle and
    azimuth, either rest attitude of Eq. 13; default (0.2, 5)): the final degrees, where
    learned policies park. A mapping such as ``{"paper": 0.7, "near_target": 0.3}`` is a
    mixture: each episode draws one by weight (``info["initial_state"]``).
    Target ``target="paper"``: lambda = pi/9 sensor, alpha = pi/6 target (tau
    = (cos alpha, 0, sin alpha) for H along N3); ``"random"``: uniform over the
    admissible part of the sphere; or a fixed unit vector.
    ``reset(options=...)`` takes any of ``attitude`` (quaternion, scalar first),
    ``rates`` (rad/s), ``wheel_momentum`` (N m s) and ``target`` (unit vector, inertial);
    missing parts are drawn as above. An infeasible target raises ``ValueError`` with
    the bound of Eq. 11. ``randomize={"residual_momentum": r, "max_torque": r,
    "inertia": r}`` draws each of those uniformly within +-r of nominal per episode;
    the drawn values are in the reset ``info``.

    ## Episode End
    ``terminated`` (with ``info["is_success"] = True``) when Delta-theta < 0.1 deg and
    |w| < 0.01 deg/s, the paper's criterion (Section 4; its radian values are 10x off,
    see docs/errata.md item 6). ``truncated`` after ``time_limit`` seconds of simulated time (default
    1500 s; the paper's slowest Table 1 runs take about 1,000 s), i.e. after
    ``env.max_episode_steps = ceil(time_limit / control_period)`` steps (3000 at the
    default 0.5 s), whatever the period and however the env is made: ``gym.make`` (the
    env comes inside a ``TimeLimit`` of that many steps, and ``env.spec.max_episode_steps``
    says so), ``gym.make_vec`` in every mode (the native vector env truncates each copy
    itself), SB3's ``make_vec_env``, torchrl's ``GymEnv``. An explicit
    ``max_episode_steps=N`` to ``gym.make`` or ``gym.make_vec`` takes precedence over
    ``time_limit`` (N steps; ``-1`` to ``gym.make``: never truncated). The class
    constructed directly (``UnderactuatedPointingEnv(...)``) never truncates.

    ``hold_time=T`` (s, opt-in; default 0, the first step end inside the criterion): success
    is declared, and the episode terminates, only at a step end where the criterion has held
    continuously for T s (``ssap_env.hold``); ``info`` then also has ``in_criterion`` (the
    criterion holds at this step end) and ``held_s`` (for how long, s). Dynamics, observation
    and reward terms are unchanged (the success bonus is paid at every step end inside), unless
    ``hold_bonus="declared"`` (opt-in; default ``"every"``): the success bonus is then paid once, at
    the step end that declares the success, and not at the other step ends inside the criterion
    (``ssap_env.hold``; the same as ``"every"`` with ``hold_time=0``).

    ## Realism
    ``realism`` (:class:`ssap_env.realism.Realism`, a mapping of its knobs, the preset name
    ``"realistic"``, or None) switches on imperfections, each in physical units and off by
    default (docs/realism.md): star-tracker noise, gyro angle random walk, bias and bias walk,
    a sample delay (the observation is built from the *measured* state; ``info`` keeps the
    true one and adds ``measured_attitude``, ``measured_rates``, ``measured_wheel_momentum``,
    ``gyro_bias``); a command delay; wheel friction (Coulomb + viscous, Basilisk's form), a
    motor torque-speed limit and torque noise; external torque (constant in body or inertial
    axes, gravity gradient of a circular orbit); a torque-drop or stuck-wheel fault at a time
    drawn per episode (``info["fault_active"]``); and ``parameter_knowledge="nominal"``, which
    shows the nominal J, H0, g_max in the observation's parameter entries. Every draw comes
    from the env's seeded ``np_random``. With every knob off the env runs the ideal kernel,
    bit for bit ``UnderactuatedPointing-v0``. An external torque changes H: after every step
    the rest attitudes, the target frame and the |H| entry are recomputed from the current H
    (``info["momentum_inertial"]``); when the target stops being admissible (Eq. 11 fails for
    the current H), ``info["target_admissible"]`` is False and the episode ends with
    ``truncated=True`` (no rest attitude exists to reach). ``UnderactuatedPointingRealistic-v0``
    is the randomized variant with ``realism="realistic"`` (a 10 kg m^2 class spacecraft).
    A list of knob sets (a *mixture*), or the mixture name ``"realistic_wide"``
    (:data:`ssap_env.realism.REALISTIC_WIDE`: the realistic set, or it with one knob 2.5 times
    as harsh or a wheel fault), randomizes the imperfections: each episode draws one set
    uniformly from the env's ``np_random`` (``info["realism_set"]``, its index); the sets
    must share ``sensor_delay_s``, ``command_delay_s`` and ``parameter_knowledge``.

    ## Arguments
    ``params`` (:class:`SpacecraftParams`, or a mapping of its field overrides), ``action_mode``, ``increment_linear``
    (in [0, 1], increment mode only; see Action Space), ``control_period`` (s, a multiple of the integration step), ``time_limit`` (s, >= ``control_period``; sets ``max_episode_steps``),
    ``sensor_axis`` (body 3-vector, default elevation pi/9 over the wheel plane at
    azimuth 0), ``target``, ``initial_state``, ``randomize``, ``attitude_weight``,
    ``rate_weight``, ``effort_weight``, ``success_bonus``, ``time_penalty``, ``success_angle_deg``,
    ``success_rate_deg_s``, ``observation`` (``"standard"`` or ``"precision"``), ``observation_extras`` (opt-in entries
    appended to the observation, see Observation Space), ``shaping_weight``
    (>= 0), ``shaping_gamma`` (in [0, 1]), ``realism`` (see Realism), ``hold_time`` (s, in [0, time_limit); see
    Episode End), ``hold_bonus`` (``"every"`` or ``"declared"``; see Episode End), ``render_mode`` (None or ``"rgb_array"``).

    ## Info
    Always: ``time`` (s), ``attitude``, ``rates``, ``wheel_momentum`` (true state),
    ``pointing_error_deg``, ``attitude_error_deg``, ``is_success``, the reward terms,
    ``torque_limited``, ``momentum_limited``, ``action_clipped``, ``effort_abs``
    (integral of |g_i| dt over the step, N m s), ``effort_sq`` (integral of |g|^2 dt).
    After reset also ``target``, ``residual_momentum``, ``max_torque``, ``inertia``,
    ``feasibility_margin_deg``, ``rest_attitudes``, and ``initial_state`` (the start drawn) under a mixture of
    start distributions.

    ## Version History
    * the keyword ``increment_linear`` (ssap_env > 0.1.0, opt-in): a linear share in the increment mode's
      step; 0 (the default) is the cube, unchanged.
    * ``initial_state="near_target"``, the keyword ``near_target_deg`` and mixtures of start distributions
      (ssap_env > 0.1.0, opt-in): rest starts a few degrees from the target, for training the capture; the
      paper and rest starts draw exactly as before.
    * ``realism`` as a mixture of knob sets (ssap_env > 0.1.0, opt-in): each episode draws one; a single set, and
      v0, unchanged.
    * the keyword ``observation_extras`` (ssap_env > 0.1.0, opt-in): a rate estimate from the wheel momenta and
      the known |H|, and the last command, appended to the observation; without it the observation is unchanged.
    * the keyword ``hold_bonus`` (ssap_env > 0.1.0, opt-in): the success bonus once, at the held success.
    * the keyword ``hold_time`` (ssap_env > 0.1.0, opt-in): success that lasts; v0 (``hold_time=0``) unchanged.
    * ``UnderactuatedPointingPrecision-v0`` and the keywords ``action_mode="increment"``,
      ``observation="precision"``, ``shaping_weight``, ``shaping_gamma`` (ssap_env > 0.1.0): v0's
      spacecraft, starting states, dynamics, time limit and success criterion with an
      interface for learning the paper's precision (``ssap_env.PRECISION_INTERFACE``); the
      same seeds give the same starts, so policies of both compare episode by episode.
      A variant rather than ``UnderactuatedPointing-v1``: Gymnasium would then call v0
      "out of date" on every ``gym.make``, and v0 is the paper's setting, not superseded.
      v0 itself is unchanged (its info gains ``reward_shaping``, always 0).
    * v0 (ssap_env > 0.1.0): episodes made through ``gym.make``/``gym.make_vec`` end at
      ``time_limit`` seconds for any ``control_period``; before, ``gym.make`` truncated at
      3000 steps whatever the period and ignored ``time_limit``, and ``gym.make_vec``'s
      native vector env did too. Unchanged at the default period.
    * v0: initial release.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        *,
        params: SpacecraftParams | Mapping[str, Any] | None = None,
        action_mode: str = "momentum",
        increment_linear: float = 0.0,
        control_period: float = DEFAULT_CONTROL_PERIOD,
        time_limit: float = DEFAULT_TIME_LIMIT,
        sensor_axis: Sequence[float] | None = None,
        target: str | Sequence[float] = "paper",
        initial_state: str | Mapping[str, float] = "paper",
        near_target_deg: tuple[float, float] = NEAR_TARGET_DEG,
        randomize: Mapping[str, float] | None = None,
        attitude_weight: float = 1.0,
        rate_weight: float = 1.0,
        effort_weight: float = 0.0,
        success_bonus: float = 10.0,
        time_penalty: float = 0.1,
        success_angle_deg: float = 0.1,
        success_rate_deg_s: float = 0.01,
        observation: str = "standard",
        observation_extras: Sequence[str] | str | None = (),
        shaping_weight: float = 0.0,
        shaping_gamma: float = 0.995,
        realism: Realism | Mapping[str, Any] | str | Sequence[Realism | Mapping[str, Any] | str] | None = None,
        hold_time: float = 0.0,
        hold_bonus: str = "every",
        render_mode: str | None = None,
    ) -> None:
        self.scenario = Scenario(
            params=SpacecraftParams.coerce(params), action_mode=action_mode, increment_linear=increment_linear,
            control_period=control_period, sensor_axis=sensor_axis, target=target, initial_state=initial_state,
            near_target_deg=near_target_deg,
            randomize=randomize, attitude_weight=attitude_weight, rate_weight=rate_weight,
            effort_weight=effort_weight, success_bonus=success_bonus, time_penalty=time_penalty,
            success_angle_deg=success_angle_deg,
            success_rate_deg_s=success_rate_deg_s, observation=observation, observation_extras=observation_extras,
            shaping_weight=shaping_weight,
            shaping_gamma=shaping_gamma, realism=realism,
        )
        if isinstance(time_limit, bool) or not isinstance(time_limit, (int, float)) or not (
                np.isfinite(time_limit) and time_limit >= self.scenario.control_period):
            raise ValueError(
                f"time_limit must be a finite time in s >= control_period = {self.scenario.control_period:g}, "
                f"got {time_limit!r}"
            )
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.time_limit = float(time_limit)
        self.max_episode_steps = int(np.ceil(self.time_limit / self.scenario.control_period - 1e-9))
        #: success must hold this long, s (ssap_env.hold; 0: the first step end inside the criterion, v0's)
        self.hold_time = check_hold_time(hold_time, self.time_limit)
        #: where the success bonus is paid under hold_time > 0: "every" step end inside, or once, "declared"
        self.hold_bonus = check_hold_bonus(hold_bonus)
        self._held = np.full(1, np.nan)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        layout = self.scenario.observation_layout
        low, high = layout.bounds(np.float32)
        self.observation_space = spaces.Box(low, high, shape=(layout.size,), dtype=np.float32)
        self._mode = MODES[action_mode]
        self._x: NDArray[np.float64] | None = None
        self._act = np.zeros((1, 2))
        self._obs = np.zeros((1, layout.size), dtype=np.float32)
        self._terms = np.zeros((1, TERM_SIZE))
        self._clip = np.zeros(1)
        self._time = 0.0
        self._renderer: Any = None
        # Nominal until the first reset draws the episode's (possibly randomized) parameters.
        self._episode_params: SpacecraftParams = self.scenario.params
        sets = self.scenario.realism_sets
        # all knobs off: the ideal v0 kernels, untouched (ssap_env.ideal_path); any on: the realistic path
        # (ssap_env.realism.runtime); both are called the same way
        self._path: IdealPath | RealisticPath = (
            IdealPath(self.scenario) if all(r.is_ideal for r in sets)
            else RealisticPath(sets, self.scenario, self.time_limit, 1))

    @property
    def params(self) -> SpacecraftParams:
        """Parameters of the current episode (drawn when randomized; nominal before the first reset)."""
        return self._episode_params

    @property
    def state(self) -> NDArray[np.float64]:
        """Copy of the true state (q0..q3, w1..w3, h1, h2)."""
        if self._x is None:
            raise RuntimeError("call reset() before reading the state")
        row: NDArray[np.float64] = self._x[0].copy()
        return row

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        d = self.scenario.reset_draw(self.np_random, options)
        self._x = d["x"][None].copy()
        self._p = d["p"][None].copy()
        self._task = d["task"][None].copy()
        self._episode_params = d["params"]
        self._geometry = d["geometry"]
        self._time = 0.0
        self._path.reset_one(0, self.np_random, d, self._mode)
        self._path.observe(np.arange(1), self._x, self._p, self._task, self.scenario.reward_config, self._obs,
                           self._terms)
        if self.hold_time > 0:
            start_hold(self._held, self._terms[:, T_SUCCESS] > 0)
        info = self._info(False)
        info.update(d["info"])
        return self._obs[0].copy(), info

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self._x is None:
            raise RuntimeError("call reset() before step()")
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"action must be a numeric array of shape (2,) in [-1, 1], got {action!r}") from None
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,) (one entry per wheel), got shape {a.shape}")
        self._act[0] = shape_increment(a, self.scenario.increment_linear)
        bad = self._path.step(self._x, self._act, self._mode, self._p, self._task, self.scenario.reward_config,
                              self._obs, self._terms, self._clip, [self.np_random])
        if bad >= 0:
            raise ValueError(f"action must be finite (allowed range [-1, 1]), got {a.tolist()}")
        self._time += self.scenario.control_period
        terms = self._terms[0]
        success = inside = bool(terms[T_SUCCESS] > 0)
        if self.hold_time > 0:  # success only once the criterion has held for hold_time (ssap_env.hold)
            declared = advance_hold(self._held, self._terms[:, T_SUCCESS] > 0, self.scenario.control_period,
                                    self.hold_time)
            success = bool(declared[0])
            if self.hold_bonus == "declared":
                pay_bonus_when_declared(self._terms, declared, self.scenario.success_bonus)
        info = self._info(self._clip[0] > 0)
        # a target that H's drift has left inadmissible ends the episode (truncated: no rest attitude exists)
        lost = not info.get("target_admissible", True)
        if self.hold_time > 0:
            info["is_success"], info["in_criterion"] = success, inside
            info["held_s"] = float(np.nan_to_num(self._held[0]))
            lost = lost and not success
        return self._obs[0].copy(), float(terms[T_REWARD]), success, lost, info

    def _info(self, clipped: bool) -> dict[str, Any]:
        info = single_step_info(self._terms[0], clipped, self._time, self._x[0])  # type: ignore[index]
        for key, value in self._path.info().items():  # the realistic path's keys (none on the ideal one)
            info[key] = value[0].copy() if value.ndim > 1 else value[0].item()
        return info

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array' to gym.make")
            return None
        if self._x is None:
            raise RuntimeError("call reset() before render()")
        from ssap_env.render import render_frame

        t = self._terms[0]
        return render_frame(self._x[0], self._task[0], self._time, float(np.degrees(t[T_POINT])),
                            float(np.degrees(t[T_ATT])))

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state


def _render_manual(doc: str) -> str:
    """The manual's generated parts: the observation tables come from the layouts that the kernel writes
    (every layout of :data:`ssap_env.layout.OBSERVATIONS` beyond the standard one gets its paragraph)."""
    table = OBS.markdown().replace("\n", "\n    ")
    variants = []
    for name, layout in OBSERVATIONS.items():
        if name == "standard":
            continue
        rows = layout.markdown(first=len(OBS.fields)).replace("\n", "\n    ")
        text = textwrap.fill(f'``observation="{name}"`` ({layout.title}): ``Box(low, high, ({layout.size},))``, the '
                             f"entries above, then: {layout.doc}", width=100, subsequent_indent="    ")
        variants.append(f"{text} Entries::\n\n    {rows}\n")
    extras = textwrap.fill(
        "``observation_extras`` (opt-in; a name or names among " + ", ".join(f'``"{n}"``' for n in EXTRAS.names)
        + "): entries appended, in this order, after those of the ``observation`` layout, computed from the state the "
        "observation is built from (the measured one under realism) and the J and |H| it shows "
        "(``ssap_env.observation_extras``). Entries::", width=100, subsequent_indent="    ")
    extras += "\n\n    " + EXTRAS.markdown().replace("| index |", "| offset |").replace("\n", "\n    ") + "\n"
    return (doc.replace("{observation_table}", table).replace("{obs_size}", str(OBS_SIZE))
            .replace("{extras_table}", extras)
            .replace("{variant_tables}", "\n    ".join(variants)))


UnderactuatedPointingEnv.__doc__ = _render_manual(UnderactuatedPointingEnv.__doc__ or "")


class _CheckedEntryPoint:
    """``gym.make``'s entry point: the env class, but unknown keywords are named against the allowed ones.

    Python's own error names the bad keyword only; a typo in ``gym.make(..., kwarg=...)``
    deserves the list of what is allowed. ``metadata`` is forwarded because ``gym.make``
    reads the render modes from its entry point.

    The time limit follows the env: the ids are registered without ``max_episode_steps``
    and the env comes back inside ``TimeLimit(env.max_episode_steps)``
    (``ceil(time_limit / control_period)``), so ``gym.make``, ``gym.make_vec`` in "sync" and
    "async" modes, SB3's ``make_vec_env`` and torchrl's ``GymEnv`` all truncate at
    ``time_limit`` seconds, and ``env.spec.max_episode_steps`` reports that count. When
    ``gym.make`` applies a ``TimeLimit`` of its own (an explicit ``max_episode_steps=N``, or
    an ``EnvSpec`` that carries one) or none at all (``max_episode_steps=-1``), it is not
    doubled: ``gym.make`` consumes that keyword before the entry point is called, so it is
    read from ``gym.make``'s frame. Called any other way, the env is always time-limited.
    """

    def __init__(self, cls: type[UnderactuatedPointingEnv]) -> None:
        self.cls = cls
        self.metadata = cls.metadata
        self.allowed = keyword_names(cls.__init__)

    def __call__(self, **kwargs: Any) -> gym.Env[NDArray[np.float32], NDArray[np.float32]]:
        import sys

        check_keywords(self.cls.__name__, kwargs, self.allowed)
        env = self.cls(**kwargs)
        caller = sys._getframe(1)
        if caller.f_code.co_name == "make" and caller.f_globals.get("__name__") == "gymnasium.envs.registration":
            own_limit = caller.f_locals.get("max_episode_steps")
            if own_limit is None:
                own_limit = getattr(caller.f_locals.get("env_spec"), "max_episode_steps", None)
            if own_limit is not None:
                return env  # gym.make wraps it in TimeLimit(own_limit), or in none for -1
        return gym.wrappers.TimeLimit(env, env.max_episode_steps)


make_env = _CheckedEntryPoint(UnderactuatedPointingEnv)
