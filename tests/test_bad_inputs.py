"""Bad input across the public API: each gets a clear error naming the parameter, the value and the range.

``CASES`` is the single source of the bad-input table in docs/reliability.md: ``python tests/test_bad_inputs.py``
prints the table from the messages the code really raises, and
``test_readme_table_is_current`` fails when that copy is out of date.
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import ssap_env
from baselines.montecarlo.campaigns import CASES as CAMPAIGNS
from baselines.montecarlo.campaigns import run_campaign
from baselines.montecarlo.law import ControllerParams
from baselines.policies.analytic import AnalyticPolicy
from ssap_env import SpacecraftParams, UnderactuatedPointingEnv, UnderactuatedPointingVectorEnv
from ssap_env.attitude import quat_normalize
from ssap_env.geometry import check_feasible, sample_admissible_targets
from training.config import ConfigError, load_hyperparams
from training.export import UsageError

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "reliability.md"
SHIPPED_PPO = ROOT / "training" / "agents" / "ppo"
BEGIN, END = "<!-- bad-input table: python tests/test_bad_inputs.py -->", "<!-- end of bad-input table -->"
NAN, INF = float("nan"), float("inf")


@dataclass(frozen=True)
class Case:
    """One bad input: the call as shown in the docs, the call itself, the error and what its message must name."""

    shown: str
    call: Callable[[Path], Any]
    error: type[BaseException] | tuple[type[BaseException], ...]
    names: tuple[str, ...]  # the parameter, the value and the allowed range (or the allowed choices)


def _reset(**options: Any) -> Any:
    return UnderactuatedPointingEnv().reset(seed=0, options=options)


def _step(action: Any) -> Any:
    env = UnderactuatedPointingEnv()
    env.reset(seed=0)
    return env.step(action)


def _vector_step(actions: Any) -> Any:
    env = UnderactuatedPointingVectorEnv(num_envs=2)
    env.reset(seed=0)
    return env.step(actions)


def _yaml(tmp: Path, text: str) -> Path:
    path = tmp / "hyper.yml"
    path.write_text(text)
    return path


def _damaged_agent(tmp: Path, file: str, keep: float) -> Path:
    """A copy of the shipped PPO agent whose ``file`` keeps only its first ``keep`` fraction."""
    folder = tmp / "agent"
    shutil.copytree(SHIPPED_PPO, folder)
    data = (folder / file).read_bytes()
    (folder / file).write_bytes(data[: int(len(data) * keep)])
    return folder


def _compare(tmp: Path, *args: str) -> Any:
    from training import compare

    return compare.main(["--episodes", "2", "--quiet", "--out", str(tmp / "cmp"), *args])


def _export(tmp: Path, *args: str) -> Any:
    from training import export

    return export.run([*args, "--out", str(tmp / "exported")])


def _flight(tmp: Path, *args: str) -> Any:
    from training import flight

    (tmp / "empty").mkdir(exist_ok=True)
    return flight.run([*[str(tmp / a) if a in ("empty", "missing") else a for a in args], "--out", str(tmp / "fl")])


def _distill_options(**kwargs: Any) -> Any:
    from training.imitation.distill import DistillOptions

    return DistillOptions(**kwargs)


def _fit_options(**kwargs: Any) -> Any:
    from training.imitation.bc import FitOptions

    return FitOptions(**kwargs)


def _collect_options(**kwargs: Any) -> Any:
    from training.imitation.collect import CollectOptions

    return CollectOptions(episodes=10, seed=100000, **kwargs)


def _gated(capture_deg: float) -> Any:
    from training.imitation.gated import GatedAgent

    return GatedAgent(None, None, capture_deg=capture_deg)


def _capture_rows(tmp: Path, labels: str) -> Any:
    from training.imitation.gated import capture_rows

    return capture_rows([tmp], 3.0, labels=labels)


def _train(tmp: Path, *args: str) -> Any:
    from training import train

    return train.main(["--out", str(tmp / "run"), "--timesteps", "8", "--no-progress-bar", *args])


CASES: tuple[Case, ...] = (
    # --- spacecraft parameters
    Case("SpacecraftParams(inertia=(0.0, 9.0, 8.0))", lambda _: SpacecraftParams(inertia=(0.0, 9.0, 8.0)),
         ValueError, ("inertia[0]", "0.0", "(0, inf)")),
    Case("SpacecraftParams(inertia=(-10.0, 9.0, 8.0))", lambda _: SpacecraftParams(inertia=(-10.0, 9.0, 8.0)),
         ValueError, ("inertia[0]", "-10.0", "(0, inf)")),
    Case("SpacecraftParams(inertia=(nan, 9.0, 8.0))", lambda _: SpacecraftParams(inertia=(NAN, 9.0, 8.0)),
         ValueError, ("inertia[0]", "nan", "finite")),
    Case("SpacecraftParams(inertia=(10.0, inf, 8.0))", lambda _: SpacecraftParams(inertia=(10.0, INF, 8.0)),
         ValueError, ("inertia[1]", "inf", "finite")),
    Case("SpacecraftParams(inertia=(10.0, 9.0))",
         lambda _: SpacecraftParams(inertia=(10.0, 9.0)),  # type: ignore[arg-type]
         ValueError, ("inertia", "(10.0, 9.0)", "three principal moments")),
    Case("SpacecraftParams(inertia=(20.0, 9.0, 8.0))  # J1 > J2 + J3",
         lambda _: SpacecraftParams(inertia=(20.0, 9.0, 8.0)),
         ValueError, ("inertia", "J1 = 20", "J1 <= J_j + J_k")),
    Case("SpacecraftParams(wheel_inertia=1.0)  # not small against J", lambda _: SpacecraftParams(wheel_inertia=1.0),
         ValueError, ("wheel_inertia", "1.0", "(0, 0.45]", "5 %")),
    Case("SpacecraftParams(wheel_inertia=0.0)", lambda _: SpacecraftParams(wheel_inertia=0.0),
         ValueError, ("wheel_inertia", "0.0", "(0, 0.45]")),
    Case("SpacecraftParams(max_torque=-0.05)", lambda _: SpacecraftParams(max_torque=-0.05),
         ValueError, ("max_torque", "-0.05", "(0, inf)")),
    Case("SpacecraftParams(max_torque='0.05')",
         lambda _: SpacecraftParams(max_torque="0.05"),  # type: ignore[arg-type]
         TypeError, ("max_torque", "'0.05'", "real number")),
    Case("SpacecraftParams(max_wheel_momentum=0.0)", lambda _: SpacecraftParams(max_wheel_momentum=0.0),
         ValueError, ("max_wheel_momentum", "0.0", "(0, inf)")),
    Case("SpacecraftParams(wheel_time_constant=0.0)", lambda _: SpacecraftParams(wheel_time_constant=0.0),
         ValueError, ("wheel_time_constant", "0.0", "(0, inf)")),
    Case("SpacecraftParams(residual_momentum=0.0)", lambda _: SpacecraftParams(residual_momentum=0.0),
         ValueError, ("residual_momentum", "0.0", "(0, inf)")),
    Case("SpacecraftParams(residual_momentum=2.5)  # above h_max = 2",
         lambda _: SpacecraftParams(residual_momentum=2.5),
         ValueError, ("residual_momentum", "2.5", "below max_wheel_momentum = 2")),
    Case("SpacecraftParams(integration_step=0.0)", lambda _: SpacecraftParams(integration_step=0.0),
         ValueError, ("integration_step", "0.0", "(0, 0.1]")),
    Case("SpacecraftParams(integration_step=0.5)", lambda _: SpacecraftParams(integration_step=0.5),
         ValueError, ("integration_step", "0.5", "(0, 0.1]")),
    # --- realism (ssap_env.realism, docs/realism.md)
    Case("UnderactuatedPointingEnv(realism={'star_tracker_noise_arcsec': -5.0})",
         lambda _: UnderactuatedPointingEnv(realism={"star_tracker_noise_arcsec": -5.0}),
         ValueError, ("star_tracker_noise_arcsec", "-5.0", "[0, inf] arcsec")),
    Case("UnderactuatedPointingEnv(realism={'command_delay_s': 0.12})  # not a multiple of 0.05 s",
         lambda _: UnderactuatedPointingEnv(realism={"command_delay_s": 0.12}),
         ValueError, ("command_delay_s", "0.12", "multiple of params.integration_step = 0.05")),
    Case("UnderactuatedPointingEnv(realism={'friction_coulomb_nm': 0.06})  # above g_max",
         lambda _: UnderactuatedPointingEnv(realism={"friction_coulomb_nm": 0.06}),
         ValueError, ("friction_coulomb_nm = 0.06", "hold", "allowed range")),
    Case("UnderactuatedPointingEnv(realism={'friction_coulomb_nm': (1e-4, 2e-4, 3e-4)})  # one value or one per wheel",
         lambda _: UnderactuatedPointingEnv(realism={"friction_coulomb_nm": (1e-4, 2e-4, 3e-4)}),
         ValueError, ("friction_coulomb_nm", "pair (e1, e2)", "(0.0001, 0.0002, 0.0003) (3 values)")),
    Case("UnderactuatedPointingEnv(realism={'torque_noise_nm': (1e-4, -1e-4)})",
         lambda _: UnderactuatedPointingEnv(realism={"torque_noise_nm": (1e-4, -1e-4)}),
         ValueError, ("torque_noise_nm", "(0.0001, -0.0001)", "[0, inf) N m")),
    Case("UnderactuatedPointingEnv(realism={'fault': ('stuck', 'none'), 'fault_wheel': 0})",
         lambda _: UnderactuatedPointingEnv(realism={"fault": ("stuck", "none"), "fault_wheel": 0}),
         ValueError, ("fault_wheel", "None", "pair (one kind per wheel)")),
    Case("UnderactuatedPointingEnv(realism={'fault': 'stuck', 'fault_window_s': (100, 2000)})",
         lambda _: UnderactuatedPointingEnv(realism={"fault": "stuck", "fault_window_s": (100, 2000)}),
         ValueError, ("fault_window_s", "2000", "end <= time_limit = 1500")),
    Case("UnderactuatedPointingEnv(realism={'gyro_bias': 1e-5})",
         lambda _: UnderactuatedPointingEnv(realism={"gyro_bias": 1e-5}),
         TypeError, ("gyro_bias", "1e-05", "did you mean 'gyro_bias_rad_s'")),
    Case("UnderactuatedPointingEnv(realism='realistc')", lambda _: UnderactuatedPointingEnv(realism="realistc"),
         ValueError, ("realism", "'realistc'", "['ideal', 'realistic']")),
    Case("UnderactuatedPointingEnv(realism=[])  # a mixture of no knob sets",
         lambda _: UnderactuatedPointingEnv(realism=[]), ValueError, ("realism", "at least one set", "empty list")),
    Case("UnderactuatedPointingEnv(realism=['realistic', {'sensor_delay_s': 0.5}])",
         lambda _: UnderactuatedPointingEnv(realism=["realistic", {"sensor_delay_s": 0.5}]),
         ValueError, ("realism", "same sensor_delay_s", "[0.1, 0.5]")),
    Case("UnderactuatedPointingEnv(realism=['realistic', 'realistic_wide'])  # mixtures do not nest",
         lambda _: UnderactuatedPointingEnv(realism=["realistic", "realistic_wide"]),
         TypeError, ("realism[1]", "'realistic_wide'", "do not nest")),
    # --- env construction
    Case("UnderactuatedPointingEnv(sensor_axis=(0, 0, 0))", lambda _: UnderactuatedPointingEnv(sensor_axis=(0, 0, 0)),
         ValueError, ("sensor_axis", "(0, 0, 0)", "nonzero length")),
    Case("UnderactuatedPointingEnv(sensor_axis=(nan, 0, 1))",
         lambda _: UnderactuatedPointingEnv(sensor_axis=(NAN, 0, 1)), ValueError, ("sensor_axis", "nan", "finite")),
    Case("UnderactuatedPointingEnv(sensor_axis=(1, 0))", lambda _: UnderactuatedPointingEnv(sensor_axis=(1, 0)),
         ValueError, ("sensor_axis", "(1, 0)", "3-vector")),
    Case("UnderactuatedPointingEnv(target=(0, 0, 0))", lambda _: UnderactuatedPointingEnv(target=(0, 0, 0)),
         ValueError, ("target", "(0, 0, 0)", "nonzero length")),
    Case("UnderactuatedPointingEnv(target='north')", lambda _: UnderactuatedPointingEnv(target="north"),
         ValueError, ("target", "'north'", "'paper', 'random'")),
    Case("UnderactuatedPointingEnv(action_mode='force')", lambda _: UnderactuatedPointingEnv(action_mode="force"),
         ValueError, ("action_mode", "'force'", "'momentum', 'torque'")),
    Case("UnderactuatedPointingEnv(control_period=0.12)  # not a multiple of 0.05 s",
         lambda _: UnderactuatedPointingEnv(control_period=0.12),
         ValueError, ("control_period", "0.12", "multiple of params.integration_step = 0.05")),
    Case("UnderactuatedPointingEnv(control_period=0.0)", lambda _: UnderactuatedPointingEnv(control_period=0.0),
         ValueError, ("control_period", "0.0", "(0, 3600]")),
    Case("UnderactuatedPointingEnv(control_period=-0.5)", lambda _: UnderactuatedPointingEnv(control_period=-0.5),
         ValueError, ("control_period", "-0.5", "(0, 3600]")),
    Case("UnderactuatedPointingEnv(time_limit=0.1)  # shorter than one 0.5 s step",
         lambda _: UnderactuatedPointingEnv(time_limit=0.1),
         ValueError, ("time_limit", "0.1", ">= control_period = 0.5")),
    Case("UnderactuatedPointingEnv(initial_state='moving')",
         lambda _: UnderactuatedPointingEnv(initial_state="moving"),
         ValueError, ("initial_state", "'moving'", "'paper', 'rest', 'near_target'")),
    Case("UnderactuatedPointingEnv(initial_state={'paper': 0.5, 'tumbling': 0.5})",
         lambda _: UnderactuatedPointingEnv(initial_state={"paper": 0.5, "tumbling": 0.5}),
         ValueError, ("initial_state", "'tumbling'", "'paper', 'rest', 'near_target'")),
    Case("UnderactuatedPointingEnv(initial_state={'paper': -1, 'near_target': 1})",
         lambda _: UnderactuatedPointingEnv(initial_state={"paper": -1, "near_target": 1}),
         ValueError, ("initial_state['paper']", "-1", "[0, 1e+06]")),
    Case("UnderactuatedPointingEnv(initial_state={'paper': 0, 'near_target': 0})",
         lambda _: UnderactuatedPointingEnv(initial_state={"paper": 0, "near_target": 0}),
         ValueError, ("initial_state", "weights", "all be 0")),
    Case("UnderactuatedPointingEnv(initial_state='near_target', near_target_deg=(5, 1))",
         lambda _: UnderactuatedPointingEnv(initial_state="near_target", near_target_deg=(5, 1)),
         ValueError, ("near_target_deg", "low <= high", "[0, 90]")),
    Case("UnderactuatedPointingEnv(near_target_deg=(0.2, 120))",
         lambda _: UnderactuatedPointingEnv(near_target_deg=(0.2, 120)),
         ValueError, ("near_target_deg[1]", "120", "[0, 90]")),
    Case("UnderactuatedPointingEnv(action_mode='increment', increment_linear=1.5)",
         lambda _: UnderactuatedPointingEnv(action_mode="increment", increment_linear=1.5),
         ValueError, ("increment_linear", "[0, 1]", "1.5")),
    Case("UnderactuatedPointingEnv(increment_linear=0.1)  # the default momentum mode",
         lambda _: UnderactuatedPointingEnv(increment_linear=0.1),
         ValueError, ("increment_linear", "action_mode='increment' only", "'momentum'")),
    Case("UnderactuatedPointingEnv(near_target_deg=2.0)",
         lambda _: UnderactuatedPointingEnv(near_target_deg=2.0),  # type: ignore[arg-type]
         ValueError, ("near_target_deg", "(low, high)", "2.0")),
    Case("UnderactuatedPointingEnv(randomize={'mass': 0.1})",
         lambda _: UnderactuatedPointingEnv(randomize={"mass": 0.1}),
         ValueError, ("randomize", "'mass'", "'residual_momentum', 'max_torque', 'inertia'")),
    Case("UnderactuatedPointingEnv(randomize=['inertia'])",
         lambda _: UnderactuatedPointingEnv(randomize=["inertia"]),  # type: ignore[arg-type]
         TypeError, ("randomize", "['inertia']", "[0, 0.9]")),
    Case("UnderactuatedPointingEnv(randomize={'inertia': 1.5})",
         lambda _: UnderactuatedPointingEnv(randomize={"inertia": 1.5}),
         ValueError, ("randomize['inertia']", "1.5", "[0, 0.9]")),
    Case("UnderactuatedPointingEnv(rate_weight=-1.0)", lambda _: UnderactuatedPointingEnv(rate_weight=-1.0),
         ValueError, ("rate_weight", "-1.0", "[0, 1e+06]")),
    Case("UnderactuatedPointingEnv(success_angle_deg=0.0)",
         lambda _: UnderactuatedPointingEnv(success_angle_deg=0.0),
         ValueError, ("success_angle_deg", "0.0", "(0, 180]")),
    Case("UnderactuatedPointingEnv(observation='fine')", lambda _: UnderactuatedPointingEnv(observation="fine"),
         ValueError, ("observation", "'fine'", "'precision', 'standard'")),
    Case("UnderactuatedPointingEnv(shaping_weight=-1.0)", lambda _: UnderactuatedPointingEnv(shaping_weight=-1.0),
         ValueError, ("shaping_weight", "-1.0", "[0, 1e+06]")),
    Case("UnderactuatedPointingEnv(shaping_gamma=1.5)", lambda _: UnderactuatedPointingEnv(shaping_gamma=1.5),
         ValueError, ("shaping_gamma", "1.5", "[0, 1]")),
    Case("UnderactuatedPointingEnv(hold_time=-1.0)", lambda _: UnderactuatedPointingEnv(hold_time=-1.0),
         ValueError, ("hold_time", "-1.0", "[0, time_limit = 1500)")),
    Case("UnderactuatedPointingEnv(hold_time=1500.0)  # as long as the episode",
         lambda _: UnderactuatedPointingEnv(hold_time=1500.0), ValueError, ("hold_time", "1500.0", "[0, time_limit")),
    Case("UnderactuatedPointingEnv(observation_extras='rates')",
         lambda _: UnderactuatedPointingEnv(observation_extras="rates"),
         ValueError, ("observation_extras", "'rates'", "'rate_estimate', 'last_command'")),
    Case("UnderactuatedPointingEnv(observation_extras=['last_command', 'last_command'])",
         lambda _: UnderactuatedPointingEnv(observation_extras=["last_command", "last_command"]),
         ValueError, ("observation_extras", "at most once")),
    Case("UnderactuatedPointingEnv(hold_time=60.0, hold_bonus='once')",
         lambda _: UnderactuatedPointingEnv(hold_time=60.0, hold_bonus="once"),
         ValueError, ("hold_bonus", "'once'", "'every', 'declared'")),
    Case("UnderactuatedPointingEnv(params={'max_torqe': 0.1})  # typo",
         lambda _: UnderactuatedPointingEnv(params={"max_torqe": 0.1}),
         TypeError, ("max_torqe=0.1", "did you mean 'max_torque'", "allowed: inertia")),
    Case("UnderactuatedPointingEnv(params={'max_wheel_momentum': 0.5})  # below H0",
         lambda _: UnderactuatedPointingEnv(params={"max_wheel_momentum": 0.5}),
         ValueError, ("residual_momentum", "0.85", "below max_wheel_momentum = 0.5")),
    Case("UnderactuatedPointingEnv(render_mode='human')", lambda _: UnderactuatedPointingEnv(render_mode="human"),
         ValueError, ("render_mode", "'human'", "None or 'rgb_array'")),
    Case("gym.make('UnderactuatedPointing-v0', contol_period=1.0)  # typo",
         lambda _: gym.make("UnderactuatedPointing-v0", contol_period=1.0),
         TypeError, ("contol_period=1.0", "did you mean 'control_period'", "allowed: action_mode")),
    # --- reset options
    Case("env.reset(options={'target': (0, 0, -1)})  # infeasible (alpha = -90 deg)",
         lambda _: _reset(target=(0, 0, -1)),
         ValueError, ("target", "|alpha| = 90 deg", "|alpha| <= 90 - |lambda| = 70 deg")),
    Case("env.reset(options={'target': (0, 0, 0)})", lambda _: _reset(target=(0, 0, 0)),
         ValueError, ("'target'", "(0, 0, 0)", "nonzero length")),
    Case("env.reset(options={'attitude': (0, 0, 0, 0)})", lambda _: _reset(attitude=(0, 0, 0, 0)),
         ValueError, ("'attitude'", "[0.0, 0.0, 0.0, 0.0]", "nonzero norm")),
    Case("env.reset(options={'attitude': (1, 0, 0)})", lambda _: _reset(attitude=(1, 0, 0)),
         ValueError, ("'attitude'", "(3,)", "shape (4,)")),
    Case("env.reset(options={'rates': (nan, 0, 0)})", lambda _: _reset(rates=(NAN, 0, 0)),
         ValueError, ("'rates'", "nan", "finite")),
    Case("env.reset(options={'rates': (1.0, 0, 0)})  # |H| beyond the wheels", lambda _: _reset(rates=(1.0, 0, 0)),
         ValueError, ("|H| = 9.19", "angular momentum", "(1e-9, max_wheel_momentum = 2)")),
    Case("env.reset(options={'wheel_momentum': (5.0, 0.0)})", lambda _: _reset(wheel_momentum=(5.0, 0.0)),
         ValueError, ("'wheel_momentum'", "[5.0, 0.0]", "[-2, 2]")),
    Case("env.reset(options={'targt': (1, 0, 0)})  # unknown key", lambda _: _reset(targt=(1, 0, 0)),
         ValueError, ("reset option", "'targt'", "'attitude', 'rates', 'wheel_momentum', 'target'")),
    # --- actions
    Case("env.step([nan, 0.0])", lambda _: _step([NAN, 0.0]), ValueError, ("action", "nan", "[-1, 1]")),
    Case("env.step([inf, 0.0])", lambda _: _step([INF, 0.0]), ValueError, ("action", "inf", "[-1, 1]")),
    Case("env.step([0.0, 0.0, 0.0])", lambda _: _step([0.0, 0.0, 0.0]), ValueError, ("action", "(3,)", "shape (2,)")),
    Case("env.step('left')", lambda _: _step("left"), TypeError, ("action", "'left'", "shape (2,)")),
    Case("UnderactuatedPointingEnv().step([0, 0])  # before reset", lambda _: UnderactuatedPointingEnv().step([0, 0]),
         RuntimeError, ("reset()", "step()", "before")),
    # --- vector env
    Case("UnderactuatedPointingVectorEnv(num_envs=0)", lambda _: UnderactuatedPointingVectorEnv(num_envs=0),
         ValueError, ("num_envs", "0", "positive integer")),
    Case("UnderactuatedPointingVectorEnv(num_envs=2, autoreset_mode='disabled')",
         lambda _: UnderactuatedPointingVectorEnv(num_envs=2, autoreset_mode="disabled"),
         ValueError, ("autoreset_mode", "'disabled'", "NEXT_STEP or SAME_STEP")),
    Case("vector_env.step(np.zeros((3, 2)))  # num_envs = 2", lambda _: _vector_step(np.zeros((3, 2))),
         ValueError, ("actions", "(3, 2)", "shape (2, 2)")),
    Case("vector_env.step([[0, 0], [inf, 0]])", lambda _: _vector_step(np.array([[0.0, 0.0], [INF, 0.0]])),
         ValueError, ("actions", "inf", "[-1, 1]")),
    Case("vector_env.reset(options={'reset_mask': [True]})  # num_envs = 2",
         lambda _: UnderactuatedPointingVectorEnv(num_envs=2).reset(seed=0, options={"reset_mask": np.array([True])}),
         ValueError, ("'reset_mask'", "(1,)", "shape (2,)")),
    Case("vector_env.reset(seed=[1, 2, 3])  # num_envs = 2",
         lambda _: UnderactuatedPointingVectorEnv(num_envs=2).reset(seed=[1, 2, 3]),
         ValueError, ("seed", "got 3", "list of 2 seeds")),
    # --- geometry and attitude helpers
    Case("quat_normalize([0, 0, 0, 0])", lambda _: quat_normalize([0, 0, 0, 0]),
         ValueError, ("`q`", "[0.]", "nonzero norm")),
    Case("check_feasible(sigma_b=(0, 0, 1), h_n=(0, 0, 1), tau_n=(0, 0, 1))  # sigma along e3, tau along H",
         lambda _: check_feasible((0, 0, 1), (0, 0, 1), (0, 0, 1)),
         ValueError, ("target", "|alpha| = 90 deg", "<= 90 - |lambda| = 0 deg")),
    Case("sample_admissible_targets(rng, sigma_b, h_n, n=-1)",
         lambda _: sample_admissible_targets(np.random.default_rng(0), (1, 0, 0), (0, 0, 1), -1),
         ValueError, ("n", "-1", "non-negative integer")),
    # --- controller and Monte Carlo
    Case("ControllerParams(kappa=1.5)", lambda _: ControllerParams(kappa=1.5), ValueError, ("kappa", "1.5", "(0, 1)")),
    Case("AnalyticPolicy(env).predict(np.zeros(5))",
         lambda _: AnalyticPolicy(UnderactuatedPointingEnv()).predict(np.zeros(5)),
         ValueError, ("observation", "(5,)", "(30,) or (N, 30)")),
    Case("run_campaign(case, runs=0)", lambda _: run_campaign(next(iter(CAMPAIGNS.values())), 0),
         ValueError, ("runs", "0", "positive integer")),
    # --- training
    Case("python -m training.train --algo dqn", lambda tmp: _train(tmp, "--algo", "dqn"),
         ConfigError, ("--algo", "'dqn'", "ppo, sac")),
    Case("python -m training.train --env CartPole-v1", lambda tmp: _train(tmp, "--algo", "ppo", "--env", "CartPole-v1"),
         ConfigError, ("--env", "'CartPole-v1'", "UnderactuatedPointing-v0")),
    Case("load_hyperparams(<malformed YAML>)",
         lambda tmp: load_hyperparams(_yaml(tmp, "UnderactuatedPointing-v0:\n  n_envs: [1, 2\n"),
                                      "UnderactuatedPointing-v0"),
         ConfigError, ("malformed YAML", "hyper.yml", "line 2")),
    Case("load_hyperparams(<YAML with a Python object tag>)",
         lambda tmp: load_hyperparams(_yaml(tmp, "UnderactuatedPointing-v0: !!python/object/apply:os.system [ls]\n"),
                                      "UnderactuatedPointing-v0"),
         ConfigError, ("malformed YAML", "hyper.yml", "python/object/apply")),
    Case("python -m training.train --env-kwargs foo:1",
         lambda tmp: _train(tmp, "--algo", "ppo", "--env-kwargs", "foo:1"),
         ConfigError, ("foo=1", "env kwargs", "allowed: action_mode")),
    # --- comparison
    Case("python -m training.compare --agents missing/", lambda tmp: _compare(tmp, "--agents", str(tmp / "missing")),
         FileNotFoundError, ("no agent", "missing", "available in")),
    Case("python -m training.compare --agents <agent with a truncated model.zip>",
         lambda tmp: _compare(tmp, "--agents", str(_damaged_agent(tmp, "model.zip", 0.5))),
         ValueError, ("model.zip", "cannot load the PPO model", "corrupt")),
    Case("python -m training.compare --agents <agent with an empty model.zip>",
         lambda tmp: _compare(tmp, "--agents", str(_damaged_agent(tmp, "model.zip", 0.0))),
         ValueError, ("model.zip", "not a stable-baselines3 model file", "corrupt")),
    Case("python -m training.compare --agents <agent with a truncated vecnormalize.pkl>",
         lambda tmp: _compare(tmp, "--agents", str(_damaged_agent(tmp, "vecnormalize.pkl", 0.5))),
         ValueError, ("vecnormalize.pkl", "normalization statistics", "corrupt")),
    # --- distillation of the law (training.imitation.distill)
    Case("DistillOptions(rounds=0)", lambda _: _distill_options(rounds=0), ValueError, ("rounds", "0", ">= 1")),
    Case("DistillOptions(beta=1.5)", lambda _: _distill_options(beta=1.5), ValueError, ("beta", "1.5", "[0, 1]")),
    Case("DistillOptions(seed=12000, episodes=200)", lambda _: _distill_options(seed=12000, episodes=200),
         ValueError, ("seeds 12000..", "overlap", "12345..13344")),
    Case("FitOptions(lr_schedule='step')", lambda _: _fit_options(lr_schedule="step"),
         ValueError, ("lr_schedule", "'step'", "('constant', 'cosine')")),
    Case("FitOptions(switch_ramp=0.5)", lambda _: _fit_options(switch_ramp=0.5),
         ValueError, ("switch_ramp", "0.5", "cap >= 1")),
    Case("FitOptions(capture_weight=0)", lambda _: _fit_options(capture_weight=0.0),
         ValueError, ("capture_weight", "0.0", "> 0")),
    Case("FitOptions(outside_deg=180)", lambda _: _fit_options(outside_deg=180.0),
         ValueError, ("outside_deg", "180.0", "(0, 180)")),
    Case("CollectOptions(learner='x', label_band_deg=(3, 1))",
         lambda _: _collect_options(learner="x", label_band_deg=(3.0, 1.0)),
         ValueError, ("label_band_deg", "(3.0, 1.0)", "0 <= LO < HI <= 180")),
    Case("CollectOptions(label_band_deg=(0.15, 3))", lambda _: _collect_options(label_band_deg=(0.15, 3.0)),
         ValueError, ("label_band_deg", "needs a learner")),
    Case("CollectOptions(learner='x', label_band_deg=(3, 60), label_warm_start='plan')",
         lambda _: _collect_options(learner="x", label_band_deg=(3.0, 60.0), label_warm_start="plan"),
         ValueError, ("label_warm_start", "'plan'", "('expert', 'learner')")),
    Case("CollectOptions(learner='x', label_warm_start='learner')",
         lambda _: _collect_options(learner="x", label_warm_start="learner"),
         ValueError, ("label_warm_start", "needs label_band_deg")),
    Case("CollectOptions(perturb_every=1)", lambda _: _collect_options(perturb_every=1),
         ValueError, ("perturb_every", "1", "integer >= 2")),
    Case("CollectOptions(perturb_every=10, perturb_std=-1)",
         lambda _: _collect_options(perturb_every=10, perturb_std=-1.0),
         ValueError, ("perturb_std", "-1.0", "> 0")),
    Case("CollectOptions(perturb_every=10, perturb_phase='slew')",
         lambda _: _collect_options(perturb_every=10, perturb_phase="slew"),
         ValueError, ("perturb_phase", "'slew'", "('all', 'capture')")),
    Case("GatedAgent(slew, capture, capture_deg=0)", lambda _: _gated(0.0),
         ValueError, ("capture_deg", "0", "(0, 180] deg")),
    Case("capture_rows(folders, 3, labels='plan')", lambda tmp: _capture_rows(tmp, "plan"),
         ValueError, ("labels", "'plan'", "['lqr', 'expert']")),
    # --- export and flight loop (the CLIs print these as one "error:" line and exit 2)
    Case("python -m training.export nope --out DIR", lambda tmp: _export(tmp, "nope"),
         UsageError, ("AGENT", "'nope'", "allowed: all, hmax1/residual_ppo")),
    Case("python -m training.flight missing/", lambda tmp: _flight(tmp, "missing"),
         UsageError, ("DIR", "missing", "not a folder")),
    Case("python -m training.flight <folder without policy.onnx and interface.json>",
         lambda tmp: _flight(tmp, "empty"), UsageError, ("DIR", "policy.onnx or interface.json", "training.export")),
    Case("python -m training.flight DIR --episodes 0", lambda tmp: _flight(tmp, "empty", "--episodes", "0"),
         UsageError, ("--episodes", "0", ">= 1")),
    Case("python -m training.flight DIR --budget-us 0", lambda tmp: _flight(tmp, "empty", "--budget-us", "0"),
         UsageError, ("--budget-us", "0", "> 0")),
    # --- Monte Carlo
    Case("run_campaign(CASES['nominal'], 4, math_lib='fast')",
         lambda _: run_campaign(CAMPAIGNS["nominal"], 4, math_lib="fast"),
         ValueError, ("math_lib", "('libm', 'simd')", "'fast'")),
)


def _message(case: Case, tmp: Path) -> tuple[type[BaseException], str]:
    with pytest.raises(case.error) as info:
        case.call(tmp)
    return info.type, str(info.value)


@pytest.mark.parametrize("case", CASES, ids=[c.shown for c in CASES])
def test_bad_input_is_named(case: Case, tmp_path: Path) -> None:
    _, message = _message(case, tmp_path)
    for fragment in case.names:
        assert fragment in message, f"{fragment!r} missing from: {message}"


def test_at_least_thirty_cases() -> None:
    assert len(CASES) >= 30
    assert len({c.shown for c in CASES}) == len(CASES)


def test_actions_outside_the_box_are_clipped_and_flagged() -> None:
    """Not an error (policies with Gaussian heads overshoot): the env clips and says so in the info."""
    env = UnderactuatedPointingEnv()
    env.reset(seed=0)
    inside = env.step([1.0, -1.0])
    env.reset(seed=0)
    outside = env.step([3.0, -7.0])
    assert outside[4]["action_clipped"] and not inside[4]["action_clipped"]
    np.testing.assert_array_equal(inside[0], outside[0])


def _cell(text: str, limit: int = 170) -> str:
    text = " ".join(text.split()).replace("|", "\\|")
    return text if len(text) <= limit else text[: limit - 1] + "…"


def table(tmp: Path) -> str:
    """The bad-input table (docs/reliability.md), from the messages the code raises (``tmp`` shown as ``DIR``)."""
    rows = [BEGIN, "", "| # | Input | Error |", "|---|---|---|"]
    for k, case in enumerate(CASES, 1):
        folder = tmp / f"case{k}"
        folder.mkdir()
        kind, message = _message(case, folder)
        message = message.replace(str(folder), "DIR").replace(str(ROOT), ".")
        rows.append(f"| {k} | `{_cell(case.shown, 200)}` | {kind.__name__}: {_cell(message)} |")
    return "\n".join([*rows, "", END])


def test_bad_input_table_is_current(tmp_path: Path) -> None:
    text = PAGE.read_text()
    assert BEGIN in text and END in text, "docs/reliability.md lacks the bad-input table markers"
    current = text[text.index(BEGIN): text.index(END) + len(END)]
    assert current == table(tmp_path), \
        "the bad-input table of docs/reliability.md is stale: run python tests/test_bad_inputs.py"


if __name__ == "__main__":
    import tempfile

    assert ssap_env.ENV_IDS  # registers the ids for the gym.make row
    with tempfile.TemporaryDirectory() as d:
        sys.stdout.write(table(Path(d)) + "\n")
