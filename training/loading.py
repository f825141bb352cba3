"""Load a trained agent (run folder or shipped name) as a policy acting on raw env observations.

::

    from training.loading import load_agent
    agent = load_agent("runs/ppo")            # or a name under training/agents/, e.g. load_agent("ppo")
    env = agent.make_env()                    # gym.make with the env id and keywords it was trained on
    obs, _ = env.reset(seed=0)
    action, _ = agent.predict(obs)            # same signature as baselines.policies.analytic.AnalyticPolicy.predict

**Only load trusted files**: ``model.zip`` and ``vecnormalize.pkl`` are unpickled, and
unpickling can run arbitrary code.
"""

from __future__ import annotations

import json
import pickle
import zipfile
from importlib.resources import files
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

__all__ = ["AGENTS_DIR", "Agent", "load_agent", "shipped_folders", "WRAPPER_KEYWORDS", "HOLD_KEYWORDS"]

#: Where shipped agents live, one folder per name (package data: in a clone, an editable or a regular install).
AGENTS_DIR = Path(str(files("training") / "agents"))
_MODEL_NAMES = ("model.zip", "best_model.zip")
#: keywords of gym.make's wrappers, not of the env's scenario
WRAPPER_KEYWORDS = ("max_episode_steps", "autoreset_mode")
#: how a training episode ended (ssap_env.hold), not the task a policy solves or its interface
HOLD_KEYWORDS = ("hold_time", "hold_bonus")
# Inference needs no schedules: replacing them avoids unpickling closures saved by another Python.
_CUSTOM_OBJECTS = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}


class Agent:
    """A trained SB3 model behind ``predict(raw_obs, state, episode_start, deterministic)``.

    Applies the saved observation normalization itself, and for residual agents adds
    the analytic action: ``clip(a_analytic + residual_scale * a_agent, -1, 1)``.
    ``state`` is the analytic policy's (None unless its ``target_solution`` is
    ``"nearest"``); the MLP policies keep none.

    Attributes: ``model`` (the SB3 algorithm), ``card`` (the run's card.json),
    ``env_id``, ``env_kwargs``, ``residual_scale`` (None for pure agents), ``folder``.
    """

    def __init__(self, model: Any, card: dict[str, Any], vec_normalize: Any = None, folder: Path | None = None
                 ) -> None:
        self.model = model
        self.card = card
        self.vec_normalize = vec_normalize
        self.folder = folder
        self.env_id: str = card.get("env_id", "UnderactuatedPointing-v0")
        self.env_kwargs: dict[str, Any] = dict(card.get("env_kwargs") or {})
        residual = card.get("residual_kwargs") if card.get("residual") else None
        self.analytic = None
        self.residual_scale: float | None = None
        if residual is not None:
            from baselines.policies.analytic import AnalyticPolicy
            from ssap_env.env import UnderactuatedPointingEnv
            from training.residual import DEFAULT_RESIDUAL_SCALE

            self.residual_scale = float(residual.get("residual_scale", DEFAULT_RESIDUAL_SCALE))
            self.gate_deg = float(residual.get("gate_deg", 0.0))
            self.analytic = AnalyticPolicy(UnderactuatedPointingEnv(**self._scenario_kwargs()))

    def _scenario_kwargs(self) -> dict[str, Any]:
        return {k: v for k, v in self.env_kwargs.items() if k not in WRAPPER_KEYWORDS}

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[NDArray[np.float32], Any]:
        """Actions for a raw observation (30,) or a batch (N, 30)."""
        obs = np.asarray(observation, dtype=np.float32)
        model_obs = obs if self.vec_normalize is None else self.vec_normalize.normalize_obs(obs)
        actions, _ = self.model.predict(model_obs, deterministic=deterministic)
        actions = np.asarray(actions, dtype=np.float32)
        if self.analytic is None:
            return actions, state
        from training.residual import residual_action, update_latch

        # state = (analytic policy's state, per-env gate latch); see training.residual
        analytic_state, latched = state if isinstance(state, tuple) else (None, None)
        batch = obs.shape[:-1]
        if latched is None or np.shape(latched) != batch:
            latched = np.zeros(batch, dtype=bool)
        if episode_start is not None:
            latched = latched & ~np.asarray(episode_start, dtype=bool).reshape(batch)
        analytic, analytic_state = self.analytic.predict(obs, analytic_state, episode_start)
        latched = update_latch(latched, obs, self.gate_deg)
        assert self.residual_scale is not None
        action = residual_action(analytic, actions, self.residual_scale, obs, self.gate_deg, latched)
        return action, (analytic_state, latched)

    def make_env(self, **overrides: Any) -> gym.Env[Any, Any]:
        """``gym.make`` of the training env (its keywords, then ``overrides``), truncated as in training."""
        import ssap_env  # noqa: F401  (registers the ids)
        from ssap_env.env import UnderactuatedPointingEnv

        kwargs = {**self._scenario_kwargs(), **overrides}
        max_steps = kwargs.pop("max_episode_steps", None) or UnderactuatedPointingEnv(**kwargs).max_episode_steps
        return gym.make(self.env_id, max_episode_steps=max_steps, **kwargs)


def _is_gated(folder: Path) -> bool:
    card = folder / "card.json"
    return card.is_file() and json.loads(card.read_text()).get("policy") == "gated"


def shipped_folders(top_level_only: bool = False) -> list[Path]:
    """The shipped agents' folders: those of training/agents with a card.json, also one level down
    (hmax1/residual_ppo) unless ``top_level_only``; a gated agent's two networks are parts of it, not agents."""
    if not AGENTS_DIR.is_dir():
        return []
    top = sorted(p.parent for p in AGENTS_DIR.glob("*/card.json"))
    if top_level_only:
        return top
    down = sorted(p.parent for p in AGENTS_DIR.glob("*/*/card.json") if not _is_gated(p.parent.parent))
    return top + down


def _resolve(path_or_name: str | Path) -> Path:
    path = Path(path_or_name)
    if path.exists():
        return path
    shipped = AGENTS_DIR / str(path_or_name)
    if shipped.exists():
        return shipped
    names = [str(p.relative_to(AGENTS_DIR)) for p in shipped_folders()]
    raise FileNotFoundError(f"no agent at {path_or_name!r}: not a path, and not a shipped agent "
                            f"(available in {AGENTS_DIR}: {', '.join(names) or 'none'})")


def load_agent(path_or_name: str | Path, device: str = "cpu", algo: str | None = None) -> Agent:
    """Load a run folder written by :mod:`training.train` (or its ``best/``), or a shipped agent by name.

    A folder whose card says ``"policy": "gated"`` loads as a
    :class:`training.imitation.gated.GatedAgent` (a capture and a slew network, each such a folder).
    The folder holds ``model.zip`` (or ``best_model.zip``), ``card.json`` and, when the
    agent was trained with normalization, ``vecnormalize.pkl``. A bare SB3 model (a
    ``.zip`` file or a folder without ``card.json``) loads with ``algo`` (``"ppo"`` or
    ``"sac"``), as a pure agent of the default env, normalized by a ``vecnormalize.pkl``
    beside it if there is one. **Unpickles** the model and statistics: load only files
    you trust.
    """
    folder = _resolve(path_or_name)
    if folder.is_dir() and (folder / "card.json").is_file():
        card = json.loads((folder / "card.json").read_text())
        if card.get("policy") == "gated":  # two networks and a gate (training.imitation.gated)
            from training.imitation.gated import load_gated

            return load_gated(folder, card)  # type: ignore[return-value]
    if folder.is_file():  # a model zip: take its folder's card and statistics
        model_path, folder = folder, folder.parent
    else:
        model_path = next((folder / n for n in _MODEL_NAMES if (folder / n).exists()), folder / _MODEL_NAMES[0])
    if not model_path.exists():
        raise FileNotFoundError(f"{folder}: no {' or '.join(_MODEL_NAMES)}")
    card_path = folder / "card.json"
    if card_path.exists():
        card = json.loads(card_path.read_text())
    elif algo is not None:
        card = {"algo": algo, "bare_model": str(model_path)}  # no card: the default env, a pure agent
    else:
        raise FileNotFoundError(f"{folder}: no card.json (needed for the algorithm, env and residual settings; "
                                "for a bare SB3 model give the algorithm: algo='ppo' or 'sac', --algo on the "
                                "command line)")
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.base_class import BaseAlgorithm

    algos: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
    name = str(card.get("algo", "")).lower()
    if name not in algos:
        where = card_path if card_path.exists() else "algo"
        raise ValueError(f"{where}: unknown algo {card.get('algo')!r} (expected one of {', '.join(algos)})")
    if algo is not None and algo.lower() != name:
        raise ValueError(f"{card_path}: the card says algo {name!r}, but {algo!r} was asked for")
    if not zipfile.is_zipfile(model_path):
        raise ValueError(f"{model_path}: not a stable-baselines3 model file (expected a zip archive); "
                         "the file is corrupt or truncated: re-download or retrain the agent")
    try:
        model = algos[name].load(str(model_path), device=device, custom_objects=_CUSTOM_OBJECTS)
    except Exception as e:  # SB3 raises AssertionError, KeyError, RuntimeError... on damaged archives
        raise ValueError(f"{model_path}: cannot load the {name.upper()} model ({type(e).__name__}: {e}); "
                         "the file is corrupt or from an incompatible version") from e
    vec_normalize = None
    stats = folder / "vecnormalize.pkl"
    if stats.exists():
        try:
            with stats.open("rb") as f:
                vec_normalize = pickle.load(f)  # trusted files only (see the docstring)
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, ValueError) as e:
            raise ValueError(f"{stats}: cannot read the normalization statistics ({type(e).__name__}: {e}); "
                             "the file is corrupt or truncated") from e
    elif card.get("normalize"):
        raise FileNotFoundError(f"{folder}: the card says the agent was trained with normalization, "
                                "but vecnormalize.pkl is missing")
    return Agent(model, card, vec_normalize, folder)
