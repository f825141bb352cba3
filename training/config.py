"""Hyperparameter files (rl-baselines3-zoo's format) and safe literal parsing.

The zoo ``eval()``s strings such as ``policy_kwargs: "dict(net_arch=[64, 64])"``; here
they go through :func:`safe_literal`, a restricted evaluator of Python literals plus
``dict(key=value, ...)`` calls and a short list of ``nn.<Activation>`` names, so a
hyperparameter file can never run code.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

__all__ = ["ConfigError", "Prepared", "load_hyperparams", "parse_env_kwargs", "prepare", "safe_literal",
           "RESIDUAL_WRAPPER", "HYPERPARAMS_DIR"]

HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
#: The one ``vec_env_wrapper`` that :mod:`training.train` accepts (rl_zoo3 imports it by this name).
RESIDUAL_WRAPPER = "training.residual.ResidualVecEnvWrapper"

# Names allowed inside safe_literal: the activations SB3 users write in policy_kwargs.
_ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU", "Sigmoid", "Identity")
# Zoo keys consumed here rather than passed to the algorithm's constructor.
_ZOO_KEYS = {"n_envs", "n_timesteps", "policy", "normalize", "vec_env_wrapper", "env_kwargs"}
# Zoo keys this trainer does not implement: refusing them beats silently ignoring them.
_UNSUPPORTED = {"env_wrapper", "frame_stack", "callback", "monitor_kwargs", "replay_buffer_class",
                "noise_type", "noise_std", "normalize_kwargs"}
_SCHEDULED = ("learning_rate", "clip_range", "clip_range_vf")


class ConfigError(ValueError):
    """A hyperparameter file or command-line value that cannot be used; the message names the problem."""


def _activation(name: str) -> Any:
    import torch.nn as nn

    return getattr(nn, name)


def _eval_node(node: ast.AST, text: str) -> Any:
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.List):
        return [_eval_node(e, text) for e in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(_eval_node(e, text) for e in node.elts)
    if isinstance(node, ast.Dict):
        keys = [k for k in node.keys if k is not None]
        if len(keys) < len(node.keys):  # a None key is a '**' unpacking
            raise ConfigError(f"'**' unpacking is not allowed in {text!r}")
        return {_eval_node(k, text): _eval_node(v, text) for k, v in zip(keys, node.values, strict=True)}
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        value = _eval_node(node.operand, text)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"unary sign on a non-number in {text!r}")
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
        if node.args or any(k.arg is None for k in node.keywords):
            raise ConfigError(f"dict(...) takes keyword arguments only in {text!r}")
        return {k.arg: _eval_node(k.value, text) for k in node.keywords}
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in ("nn", "th.nn") \
            and node.attr in _ACTIVATIONS:
        return _activation(node.attr)
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Attribute) and node.attr in _ACTIVATIONS \
            and ast.unparse(node.value) in ("th.nn", "torch.nn"):
        return _activation(node.attr)
    raise ConfigError(f"not a literal: {ast.unparse(node)!r} in {text!r} (allowed: numbers, strings, bools, None, "
                      f"lists, tuples, dicts, dict(k=v), nn.{{{', '.join(_ACTIVATIONS)}}})")


def safe_literal(text: str) -> Any:
    """Evaluate a Python literal, ``dict(k=v)`` calls and ``nn.<Activation>`` names; nothing else."""
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as e:
        raise ConfigError(f"cannot parse {text!r}: {e.msg}") from None
    return _eval_node(tree.body, text)


def parse_env_kwargs(items: list[str] | None) -> dict[str, Any]:
    """``["key:value", ...]`` to a dict; values are literals, anything unparsable stays a string."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, raw = item.partition(":")
        if not sep or not key.strip().isidentifier():
            raise ConfigError(f"--env-kwargs expects key:value with an identifier key, got {item!r}")
        try:
            value = safe_literal(raw)
        except ConfigError:
            value = raw  # a bare word such as action_mode:torque
        if isinstance(value, type):  # nn.ReLU makes no sense for the env
            raise ConfigError(f"--env-kwargs {key}: expected a literal value, got {raw!r}")
        out[key.strip()] = value
    return out


def load_hyperparams(path: str | Path, env_id: str) -> dict[str, Any]:
    """The entry for ``env_id`` of a zoo-style YAML file (``default`` if the id is absent)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"hyperparameter file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"malformed YAML in {path}: {e}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of env ids to hyperparameters, got {type(data).__name__}")
    entry = data.get(env_id, data.get("default"))
    if entry is None:
        raise ConfigError(f"{path}: no entry for {env_id!r} (and no 'default'); has {sorted(map(str, data))}")
    if not isinstance(entry, dict):
        raise ConfigError(f"{path}: entry {env_id!r} must be a mapping, got {type(entry).__name__}")
    return dict(entry)


@dataclass
class Prepared:
    """A zoo entry split into what the trainer consumes and the algorithm's keyword arguments."""

    n_envs: int
    n_timesteps: int
    policy: str
    normalize: dict[str, Any] | None  # VecNormalize keywords, None = no normalization
    residual: dict[str, Any] | None  # ResidualVecEnvWrapper keywords, None = pure agent
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    model_kwargs: dict[str, Any] = field(default_factory=dict)


def _schedule(key: str, value: Any) -> Any:
    from stable_baselines3.common.utils import LinearSchedule

    if isinstance(value, str):
        kind, _, start = value.partition("_")
        try:
            start_value = float(start)
        except ValueError:
            start_value = None
        if kind != "lin" or start_value is None:
            hint = ""
            try:
                float(value)
                hint = f" (PyYAML reads {value} as a string: write !!float {value})"
            except ValueError:
                pass
            raise ConfigError(f"{key}: expected a number or 'lin_<start>', got {value!r}{hint}")
        return LinearSchedule(start_value, 0.0, 1.0)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{key}: expected a number or 'lin_<start>', got {value!r}")
    return float(value)


def _residual_kwargs(spec: Any) -> dict[str, Any]:
    # Zoo syntax: a dotted name, or {name: {kwargs}}, or a one-element list of either.
    if isinstance(spec, list) and len(spec) == 1:
        spec = spec[0]
    name: Any = None
    kwargs: Any = None
    if isinstance(spec, str):
        name, kwargs = spec, {}
    elif isinstance(spec, dict) and len(spec) == 1:
        name, kwargs = next(iter(spec.items()))
    if name != RESIDUAL_WRAPPER or not isinstance(kwargs, dict):
        raise ConfigError(f"vec_env_wrapper: only {RESIDUAL_WRAPPER} (optionally with a kwargs mapping) is "
                          f"supported, got {spec!r}")
    return dict(kwargs)


def prepare(entry: dict[str, Any]) -> Prepared:
    """Check and convert a zoo entry (schedules, policy_kwargs strings, normalize, residual wrapper)."""
    bad = sorted(_UNSUPPORTED & entry.keys())
    if bad:
        raise ConfigError(f"unsupported zoo keys for training.train: {bad}")
    kw = {k: v for k, v in entry.items() if k not in _ZOO_KEYS}
    for key in _SCHEDULED:
        if key in kw:
            kw[key] = _schedule(key, kw[key])
    for key in ("policy_kwargs", "replay_buffer_kwargs"):
        if isinstance(kw.get(key), str):
            kw[key] = safe_literal(kw[key])
        if key in kw and not isinstance(kw[key], dict):
            raise ConfigError(f"{key}: expected a mapping or a 'dict(...)' string, got {kw[key]!r}")
    if isinstance(kw.get("train_freq"), list):
        kw["train_freq"] = tuple(kw["train_freq"])
    normalize = entry.get("normalize", False)
    if isinstance(normalize, str):
        normalize = safe_literal(normalize)
    if normalize is True:
        normalize = {}
    if normalize is not False and not isinstance(normalize, dict):
        raise ConfigError(f"normalize: expected a bool or a 'dict(norm_obs=..., norm_reward=...)', got {normalize!r}")
    if isinstance(normalize, dict) and "gamma" in kw:
        normalize = {**normalize, "gamma": kw["gamma"]}  # as the zoo does: reward scaling uses the algo's gamma
    env_kwargs = entry.get("env_kwargs", {})
    if isinstance(env_kwargs, str):
        env_kwargs = safe_literal(env_kwargs)
    if not isinstance(env_kwargs, dict):
        raise ConfigError(f"env_kwargs: expected a mapping, got {env_kwargs!r}")
    try:
        n_envs = int(entry.get("n_envs", 1))
        n_timesteps = int(float(entry["n_timesteps"]))
    except KeyError:
        raise ConfigError("n_timesteps is required (the zoo needs it too)") from None
    except (TypeError, ValueError) as e:
        raise ConfigError(f"n_envs/n_timesteps must be numbers: {e}") from None
    if n_envs < 1:
        raise ConfigError(f"n_envs must be >= 1, got {n_envs}")
    policy = entry.get("policy", "MlpPolicy")
    if policy not in ("MlpPolicy",):
        raise ConfigError(f"policy: only 'MlpPolicy' is supported (vector observations), got {policy!r}")
    residual = _residual_kwargs(entry["vec_env_wrapper"]) if entry.get("vec_env_wrapper") else None
    return Prepared(n_envs=n_envs, n_timesteps=n_timesteps, policy=policy,
                    normalize=normalize if isinstance(normalize, dict) else None, residual=residual,
                    env_kwargs=dict(env_kwargs), model_kwargs=kw)
