"""rl-baselines3-zoo's own hyperparameter search (-optimize) and enjoy on the env, with the `zoo` extra."""

from __future__ import annotations

import csv
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ENV_ID = "UnderactuatedPointing-v0"
ZOO = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", ENV_ID, "--gym-packages", "ssap_env",
       "--conf-file", "training/hyperparams/ppo.yml", "--seed", "0", "--env-kwargs", "time_limit:10"]

pytestmark = pytest.mark.skipif(
    any(importlib.util.find_spec(m) is None for m in ("rl_zoo3", "pandas", "requests", "optuna")),
    reason="the zoo extra (rl_zoo3, pandas, requests) is not installed")


@pytest.mark.slow  # 1-5 min: the zoo's sampler picks n_steps up to 2048 and 20 epochs; no flag bounds its space
def test_zoo_optimize_runs_two_trials_and_writes_its_report(tmp_path):
    cmd = [*ZOO, "-optimize", "--n-trials", "2", "--n-timesteps", "2000", "--n-jobs", "1", "--sampler", "tpe",
           "--pruner", "median", "--n-evaluations", "2", "--eval-episodes", "2", "-f", str(tmp_path),
           "-params", "n_envs:2"]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    reports = list(tmp_path.glob(f"ppo/report_{ENV_ID}_2-trials-2000-tpe-median_*.csv"))
    assert len(reports) == 1, done.stdout[-2000:]
    rows = list(csv.DictReader(reports[0].open()))
    assert len(rows) == 2 and all(r["state"] in ("COMPLETE", "PRUNED") for r in rows)


@pytest.mark.slow  # end to end, > 10 s cold: the default suite keeps its budget
def test_zoo_enjoy_runs_headless(tmp_path):
    train = [*ZOO, "-n", "128", "--eval-freq", "-1", "-f", str(tmp_path), "--n-eval-envs", "1",
             "-params", "n_envs:2", "n_steps:32", "batch_size:32", "n_epochs:1", "policy_kwargs:dict(net_arch=[16])"]
    done = subprocess.run(train, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    enjoy = [sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "ppo", "--env", ENV_ID, "--gym-packages", "ssap_env",
             "-f", str(tmp_path), "--exp-id", "1", "--no-render", "-n", "40", "--env-kwargs", "time_limit:10"]
    done = subprocess.run(enjoy, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
