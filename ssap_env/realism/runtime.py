"""The realistic path of a step, shared by the single and the vector env (one implementation).

:class:`RealisticPath` keeps what the imperfections remember between steps, batched over
the env copies: the episode's :data:`~ssap_env.layout.REALISM` rows (friction, torque-speed
limit, external torque, fault), the wheels' Stribeck latches, the commands still in the delay line,
the recent true states (sensor delay), the gyro biases and the measured states. A step clips and scales the
actions, feeds the delayed commands and the motor torque noise to the compiled kernel
(:func:`ssap_env.realism.dynamics.propagate_realistic`), recomputes the pointing geometry from the
current H when an external torque is on, and writes the reward terms from the true state
and the observation from the measured one (:func:`ssap_env.transition.evaluate_rows`).

Every random number comes from the copy's own generator (the env's ``np_random``), in a
fixed order: at reset the knob set (a mixture only), the orbit phase and the fault
(:meth:`Realism.draw_row`), the gyro bias, then the measurement noise; at a step the torque
noise, the bias walk, then the measurement noise, each only if the copy's set has the knob. A
copy waiting for its autoreset draws nothing. A mixture (several knob sets, ``realism=[...]``)
keeps each copy's set and its noise levels per copy; the sets share the delays and the knowledge.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ssap_env.attitude import rotate
from ssap_env.dynamics import INCREMENT, MOMENTUM, TORQUE, momentum_body
from ssap_env.geometry import sensor_angles
from ssap_env.layout import P_GMAX, P_HMAX, STATE, STATE_SIZE, TERM_SIZE
from ssap_env.realism.dynamics import propagate_realistic
from ssap_env.realism.geometry import follow_momentum
from ssap_env.realism.knobs import N_REALISM, REALISM, Realism, wheels
from ssap_env.realism.sensors import gyro_rates, star_tracker_attitude
from ssap_env.scenario import Scenario
from ssap_env.transition import evaluate_rows, increment_commands, observation_code, observe_kernel, state_potentials
from ssap_env.vector_step import finish_rows

__all__ = ["RealisticPath", "REALISM_INFO_KEYS"]

FloatArray = NDArray[np.float64]
#: the keys the realistic path adds to ``info`` (arrays over the copies in the vector env); a mixture adds
#: "realism_set", the index of the episode's knob set
REALISM_INFO_KEYS = ("measured_attitude", "measured_rates", "measured_wheel_momentum", "gyro_bias",
                     "momentum_inertial", "target_admissible", "fault_active")
#: columns of a knob set's noise levels (:func:`_noise_levels`)
_TORQUE = slice(0, 2)
_BIAS, _WALK, _STAR, _GYRO = 2, 3, 4, 5


def _noise_levels(r: Realism) -> list[float]:
    """A knob set's noise levels, 1 sigma: torque noise of e1, e2 (N m), gyro bias (rad/s), bias walk
    (rad/s/sqrt(s)), star tracker (arcsec), gyro angle random walk (rad/s/sqrt(Hz))."""
    return [*wheels(r.torque_noise_nm), r.gyro_bias_rad_s, r.gyro_bias_walk_rad_s_sqrt_s, r.star_tracker_noise_arcsec,
            r.gyro_noise_rad_s_sqrt_hz]


def _draw_parts(r: Realism, torque: bool, n_sub: int) -> list[tuple[str, int]]:
    """What a copy of knob set ``r`` draws at a step (``torque``) or a reset, in order: (name, count)."""
    parts = []
    if torque and r.torque_noise_nm:
        parts.append(("torque", 2 * n_sub))
    if (r.gyro_bias_walk_rad_s_sqrt_s if torque else r.gyro_bias_rad_s):
        parts.append(("bias", 3))
    if r.star_tracker_noise_arcsec:
        parts.append(("star_tracker", 3))
    if r.gyro_noise_rad_s_sqrt_hz:
        parts.append(("gyro", 3))
    return parts


class RealisticPath:
    """State and step of the realistic path for ``n`` env copies."""

    def __init__(self, realism: Realism | Sequence[Realism], scenario: Scenario, time_limit: float, n: int) -> None:
        sets = (realism,) if isinstance(realism, Realism) else tuple(realism)
        for r in sets:
            r.check(scenario.params, scenario.control_period, time_limit, scenario.spread)
        #: the knob sets an episode draws from (one, or a mixture's); they share the delays and the knowledge
        self.sets = sets
        realism = self.realism = sets[0]
        self.scenario = scenario
        self.time_limit = time_limit
        self.n_sub = scenario.n_substeps
        self.dt = scenario.control_period / self.n_sub
        self.m_cmd = round(realism.command_delay_s / self.dt)
        self.m_sen = round(realism.sensor_delay_s / self.dt)
        # commands given at the last k_cmd control instants (the newest last) cover the delay line
        self.k_cmd = (self.m_cmd + self.n_sub - 1) // self.n_sub + 1
        sub = np.arange(self.n_sub)
        self._pick = self.k_cmd - 1 + np.floor_divide(sub - self.m_cmd, self.n_sub)
        self.rows = np.zeros((n, N_REALISM))
        self.latch = np.zeros((n, 2))  # the wheels' Stribeck latches, carried from step to step
        # each copy's knob set (its index in self.sets) and the noise levels it sets, 1 sigma
        self.choice = np.zeros(n, dtype=np.intp)
        self._levels = np.array([_noise_levels(r) for r in sets])  # (sets, 6), columns: _LEVEL_COLUMNS
        self._level = np.repeat(self._levels[:1], n, axis=0)
        self._parts = [(_draw_parts(r, True, self.n_sub), _draw_parts(r, False, self.n_sub)) for r in sets]
        self._torque_noise = any(r.torque_noise_nm for r in sets)
        self._moves = np.array([r.changes_momentum for r in sets])
        self.commands = np.zeros((n, self.k_cmd, 2))
        self.history = np.zeros((n, self.m_sen + 1, STATE_SIZE))
        self.bias = np.zeros((n, 3))
        self.measured = np.zeros((n, STATE_SIZE))
        self.target = np.zeros((n, 3))
        self.h_n = np.zeros((n, 3))
        self.admissible = np.ones(n, dtype=bool)
        self.time = np.zeros(n)
        lam, eta = sensor_angles(scenario.sigma_b)
        self._lam, self._eta = float(lam), float(eta)
        # the kernels write the observation layout's entries; the opt-in extras (None without them) come after them
        extras = scenario.extras
        self._obs_size = extras.start
        self.extras = extras or None
        self._observation = observation_code(scenario.observation)
        self._observe = observe_kernel(scenario.observation)
        self._obs_scratch = np.zeros((n, self._obs_size), dtype=np.float32)
        self._terms_scratch = np.zeros((n, TERM_SIZE))

    # ------------------------------------------------------------------ resets
    def reset_one(self, i: int, rng: np.random.Generator, draw: dict[str, Any], mode: int) -> None:
        """Start copy ``i``'s episode from a :meth:`Scenario.reset_draw` result (draws its realism)."""
        k = int(rng.integers(len(self.sets))) if len(self.sets) > 1 else 0
        self.choice[i] = k
        self._level[i] = self._levels[k]
        x = draw["x"]
        self.rows[i] = self.sets[k].draw_row(rng, draw["params"], self.time_limit)
        self.latch[i] = 0.0
        self.commands[i] = x[STATE["wheel_momentum"]] if mode in (MOMENTUM, INCREMENT) else 0.0
        self.history[i] = x
        self.bias[i] = 0.0
        self.target[i] = draw["info"]["target"]
        self.h_n[i] = rotate(x[STATE["attitude"]], momentum_body(x, draw["p"]))
        self.admissible[i] = True
        self.time[i] = 0.0
        one = np.array([i])
        self._measure(one, self._draws(one, [rng], torque=False), at_reset=True)

    def observe(self, idx: NDArray[np.intp], x: FloatArray, p: FloatArray, task: FloatArray, rw: FloatArray,
                obs: NDArray[np.float32], terms: FloatArray) -> None:
        """Reset observation of rows ``idx``: terms from the true state, observation from the measured one."""
        o = np.empty((len(idx), self._obs_size), dtype=np.float32)
        t = np.empty((len(idx), TERM_SIZE))
        self._observe(x[idx], p[idx], task[idx], rw, o, t)
        terms[idx] = t
        self._observe(self.measured[idx], p[idx], task[idx], rw, o, t)
        obs[idx, :self._obs_size] = o
        if self.extras is not None:
            self.extras.fill(obs, idx, self.measured, p, task, None)

    # ------------------------------------------------------------------ steps
    def step(self, x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray, rw: FloatArray,
             obs: NDArray[np.float32], terms: FloatArray, clipped: FloatArray, rngs: Sequence[np.random.Generator],
             active: NDArray[np.bool_] | None = None) -> int:
        """One control period of every copy, in place; returns the first row with a non-finite action, or -1."""
        finite = np.isfinite(actions).all(axis=1)
        if not finite.all():
            return int(np.flatnonzero(~finite)[0])
        n = x.shape[0]
        active = np.ones(n, dtype=bool) if active is None else active
        a = np.clip(actions, -1.0, 1.0)
        clipped[:] = np.any(a != actions, axis=1)
        self.commands = np.roll(self.commands, -1, axis=1)
        if mode == TORQUE:
            self.commands[:, -1] = a * p[:, P_GMAX, None]
        elif mode == MOMENTUM:
            self.commands[:, -1] = a * p[:, P_HMAX, None]
        elif mode == INCREMENT:  # the wheel drive adds the increment to its wheel's momentum when it is issued
            self.commands[:, -1] = increment_commands(x, a, p, self.scenario.control_period)
        else:
            raise ValueError(f"action mode code must be {TORQUE}, {MOMENTUM} or {INCREMENT}, got {mode!r}")
        phi_before = state_potentials(x, task, rw)
        u = np.ascontiguousarray(self.commands[:, self._pick])
        idx = np.flatnonzero(active)
        z = self._draws(idx, [rngs[int(i)] for i in idx], torque=True)
        noise = np.zeros((n, self.n_sub, 2))
        if self._torque_noise and "torque" in z:
            noise[idx] = self._level[idx, None, _TORQUE] * z.pop("torque").reshape(-1, self.n_sub, 2)
        acc, trace = propagate_realistic(x, u, noise, p, self.rows, self.time.copy(), self.dt,
                                         MOMENTUM if mode == INCREMENT else mode, self.latch)
        self.history = np.concatenate([self.history, trace], axis=1)[:, -(self.m_sen + 1):].copy()
        self.time += self.scenario.control_period
        if self._moves.all():
            self._follow_momentum(x, p, task)
        elif self._moves.any():  # a mixture: only the copies whose set has an external torque
            self._follow_momentum(x, p, task, np.flatnonzero(self._moves[self.choice]))
        self._measure(idx, z)
        a_sq = np.sum(a * a, axis=1)
        evaluate_rows(x, p, task, rw, acc, a_sq, self._obs_scratch, terms, phi_before, self._observation)
        evaluate_rows(self.measured, p, task, rw, acc, a_sq, obs, self._terms_scratch, phi_before, self._observation)
        if self.extras is not None:
            self.extras.fill(obs, None, self.measured, p, task, a)
        return -1

    def step_finished(self, x: FloatArray, actions: FloatArray, mode: int, p: FloatArray, task: FloatArray,
                      rw: FloatArray, obs: NDArray[np.float32], terms: FloatArray, clipped: FloatArray,
                      rngs: Sequence[np.random.Generator], active: NDArray[np.bool_] | None, steps: NDArray[np.int64],
                      max_steps: int, period: float, degrees: FloatArray, flags: NDArray[np.bool_], effort: FloatArray,
                      time: FloatArray, ends: NDArray[np.bool_]) -> int:
        """The vector env's step, then its bookkeeping (:func:`ssap_env.vector_step.finish_rows`); a target that
        H's drift has left inadmissible ends the episode (truncated: no rest attitude exists)."""
        bad = self.step(x, actions, mode, p, task, rw, obs, terms, clipped, rngs, active=active)
        if bad < 0:
            finish_rows(np.arange(x.shape[0]), terms, clipped, steps, max_steps, period, True, degrees, flags,
                        effort, time, ends)
            terminated, truncated, ended = ends
            truncated |= ~self.admissible & ~terminated
            np.logical_or(terminated, truncated, out=ended)
        return bad

    def _follow_momentum(self, x: FloatArray, p: FloatArray, task: FloatArray,
                         rows: NDArray[np.intp] | None = None) -> None:
        """H changed: rest attitudes and feasibility from the current H (a target left behind is flagged);
        of the copies ``rows`` only (None: all)."""
        drawn = self.realism.parameter_knowledge == "drawn"
        if rows is None:
            follow_momentum(x, p, self._lam, self._eta, self.target, drawn, task, self.h_n, self.admissible)
            return
        sub_task, sub_h, sub_ok = task[rows], self.h_n[rows], self.admissible[rows]
        follow_momentum(x[rows], p[rows], self._lam, self._eta, self.target[rows], drawn, sub_task, sub_h, sub_ok)
        task[rows], self.h_n[rows], self.admissible[rows] = sub_task, sub_h, sub_ok

    def _draws(self, idx: NDArray[np.intp], rngs: Sequence[np.random.Generator], *, torque: bool
               ) -> dict[str, FloatArray]:
        """The standard normal draws of rows ``idx`` for one step (``torque``) or reset: one call per copy.

        Each copy draws, in this order, only what its knobs use: the torque noise (2 per integration
        step), then the bias walk (3; the initial bias at reset), the star tracker (3), the gyro (3).
        A part that some copies of a mixture do not draw is 0 in their rows (their level is 0 too).
        """
        which = 0 if torque else 1
        if len(self.sets) == 1:
            groups = [(self._parts[0][which], np.arange(len(idx)))]
        else:
            sets = self.choice[idx]
            groups = [(self._parts[k][which], np.flatnonzero(sets == k)) for k in np.unique(sets)]
        out: dict[str, FloatArray] = {}
        for parts, rows in groups:
            total = sum(k for _, k in parts)
            if not total:
                continue
            z = np.empty((len(rows), total))
            for j, row in enumerate(rows):
                z[j] = rngs[int(row)].standard_normal(total)
            at = 0
            for name, k in parts:
                if name not in out:
                    out[name] = np.zeros((len(idx), k)) if len(groups) > 1 else z[:, at:at + k]
                if len(groups) > 1:
                    out[name][rows] = z[:, at:at + k]
                at += k
        return out

    def _measure(self, idx: NDArray[np.intp], z: dict[str, FloatArray], *, at_reset: bool = False) -> None:
        """Measured states of rows ``idx`` from the delayed true state, the gyro bias and the draws ``z``."""
        period = self.scenario.control_period
        level = self._level[idx]
        if "bias" in z:  # a step's walk K sqrt(T), or the initial bias at reset (self.bias is 0 there)
            sd = level[:, _BIAS, None] if at_reset else level[:, _WALK, None] * math.sqrt(period)
            self.bias[idx] += sd * z["bias"]
        m = self.history[idx, 0].copy()
        if "star_tracker" in z:
            m[:, STATE["attitude"]] = star_tracker_attitude(m[:, STATE["attitude"]], level[:, _STAR, None],
                                                            z["star_tracker"])
        m[:, STATE["rates"]] = gyro_rates(m[:, STATE["rates"]], self.bias[idx], level[:, _GYRO, None], period,
                                          z.get("gyro"))
        self.measured[idx] = m

    # ------------------------------------------------------------------ info
    def info(self) -> dict[str, Any]:
        """Arrays over the copies for :data:`REALISM_INFO_KEYS`."""
        start = self.rows[:, REALISM["fault_start"]]
        end = self.rows[:, REALISM["fault_end"]]
        # the kernel tests the fault at each integration step's start; the step just taken ended at self.time
        last = self.time - self.dt
        mixture = {"realism_set": self.choice.copy()} if len(self.sets) > 1 else {}
        return {
            **mixture,
            "measured_attitude": self.measured[:, STATE["attitude"]].copy(),
            "measured_rates": self.measured[:, STATE["rates"]].copy(),
            "measured_wheel_momentum": self.measured[:, STATE["wheel_momentum"]].copy(),
            "gyro_bias": self.bias.copy(),
            "momentum_inertial": self.h_n.copy(),
            "target_admissible": self.admissible.copy(),
            "fault_active": np.any((start <= last[:, None]) & (last[:, None] < end), axis=1),
        }
