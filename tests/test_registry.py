"""The policy registry, the comparison's --policies, and the old module paths of the flat layout."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import baselines
import ssap_env
from baselines import policies
from ssap_env.env import UnderactuatedPointingEnv


class _Hold:
    """A toy baseline: hold the wheels where they are (momentum mode, zero correction)."""

    def __init__(self, env: Any) -> None:
        self.n = getattr(env, "num_envs", 1)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation)
        return np.zeros((*obs.shape[:-1], 2), np.float32), None


@pytest.fixture
def toy() -> Any:
    spec = policies.register("toy_hold", _Hold, description="holds the wheels")
    yield spec
    policies._REGISTRY.pop("toy_hold", None)


def test_builtin_policies_are_registered_and_act() -> None:
    assert policies.registered()[:3] == ["analytic", "lqr", "tracking"]
    for name in ("analytic", "lqr"):
        spec = policies.get(name)
        env = UnderactuatedPointingEnv(**spec.env_kwargs)
        obs, _ = env.reset(seed=0)
        policy = policies.make_policy(name, env)
        assert isinstance(policy, policies.Policy)
        action, _ = policy.predict(obs)
        assert np.asarray(action).shape == (2,) and np.all(np.abs(action) <= 1)
    assert policies.get("tracking").max_envs == 1 and policies.get("tracking").requires == ("casadi",)


def test_registry_rejects_bad_entries(toy: Any) -> None:
    with pytest.raises(ValueError, match="already registered"):
        policies.register("toy_hold", _Hold)
    with pytest.raises(KeyError, match="registered: analytic, lqr, tracking"):
        policies.get("nope")
    with pytest.raises(ValueError, match="policy name"):
        policies.register("", _Hold)
    with pytest.raises(ValueError, match="max_envs"):
        policies.register("other", _Hold, max_envs=0)
    with pytest.raises(TypeError, match="make must be a callable"):
        policies.register("other", "not callable")  # type: ignore[arg-type]


def test_a_registered_toy_policy_gets_a_row_in_the_comparison(toy: Any, tmp_path: Path) -> None:
    from training import compare

    code = compare.main(["--episodes", "3", "--policies", "analytic", "toy_hold", "--agents", "--no-optimal",
                         "--quiet", "--out", str(tmp_path)])
    assert code == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert list(summary["policies"]) == ["analytic", "toy_hold"]
    assert summary["policies"]["analytic"]["paper (0.1 deg, 0.01 deg/s)"][0] == 1.0
    assert summary["policies"]["toy_hold"]["paper (0.1 deg, 0.01 deg/s)"][0] == 0.0  # holding points nowhere


def test_comparison_names_an_unknown_policy(tmp_path: Path) -> None:
    from training import compare

    with pytest.raises(SystemExit):
        compare.main(["--episodes", "1", "--policies", "nope", "--agents", "--out", str(tmp_path)])


MOVED = {**baselines.MOVED, **ssap_env.MOVED}


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_module_paths_are_the_new_modules(old: str) -> None:
    if old.startswith(("baselines.optimal_nlp", "baselines.optimal_cli")):
        pytest.importorskip("casadi")
    if old.startswith("baselines.sweep_"):
        pytest.importorskip("ray")
    sys.modules.pop(old, None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        module = importlib.import_module(old)
    new = importlib.import_module(MOVED[old])
    assert module is new and new.__name__ == MOVED[old] and new.__spec__.name == MOVED[old]
    assert any(issubclass(w.category, DeprecationWarning) and MOVED[old] in str(w.message) for w in caught)


@pytest.mark.parametrize(("old", "flag"), [("baselines.paper", "--table1"), ("ssap_env.bench", "--load-rounds"),
                                           ("ssap_env.reliability", "--fuzz-steps")])
def test_old_command_path_still_runs(old: str, flag: str) -> None:
    done = subprocess.run([sys.executable, "-m", old, "--help"], capture_output=True, text=True, check=False)
    assert done.returncode == 0 and flag in done.stdout


def test_optimal_package_imports_without_casadi_until_used() -> None:
    code = ("import sys, baselines.optimal, baselines.optimal.ceiling, baselines.sweep; "
            "assert 'casadi' not in sys.modules and 'ray' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
