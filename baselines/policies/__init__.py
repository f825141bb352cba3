"""Policies that act from the env's observation, SB3-style, and the registry that names them.

Every policy has ``predict(observation, state=None, episode_start=None, deterministic=True)
-> (action, state)`` like a stable-baselines3 model (:class:`Policy`), so SB3's
``evaluate_policy``, :func:`baselines.policies.evaluation.rollout_from_states` and
``python -m training.compare --policies NAME ...`` run it exactly like an agent.

* :mod:`.analytic`: the paper's controller (``analytic``);
* :mod:`.lqr`: the local LQR of Section 3.1 (``lqr``; torque commands at 0.1 s);
* :mod:`.tracking`: plan the minimum-time maneuver, track it, re-plan (``tracking``; CasADi, one env at a time);
* :mod:`.evaluation`: any policy through the native vector env from given starts.

A new baseline is one class with ``predict`` and one :func:`register` call (docs/extending.md)::

    from baselines.policies import register
    register("zero", lambda env: ZeroPolicy(env), description="holds the wheels")
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Protocol, runtime_checkable

__all__ = ["Policy", "PolicySpec", "register", "registered", "get", "make_policy", "resolve"]


@runtime_checkable
class Policy(Protocol):
    """What the comparison, the evaluation helpers and SB3's ``evaluate_policy`` call."""

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[Any, Any]: ...


@dataclass(frozen=True)
class PolicySpec:
    """A registered policy.

    Attributes:
        name: the name ``--policies`` takes.
        make: builds the policy for the (vector) env it will act in.
        env_kwargs: env keywords it needs (e.g. ``action_mode="torque"``, ``control_period=0.1``): the
            comparison runs it on the same starts through these, as it runs an agent through its own interface.
        max_envs: how many env copies one policy object can drive at once (None: any; the tracking policy: 1).
        requires: modules it imports (an extra), checked before a long run starts.
        description: one line for ``--help`` and the reports.
    """

    name: str
    make: Callable[[Any], Policy]
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    max_envs: int | None = None
    requires: tuple[str, ...] = ()
    description: str = ""


_REGISTRY: dict[str, PolicySpec] = {}


def register(name: str, make: Callable[[Any], Policy], *, env_kwargs: Mapping[str, Any] | None = None,
             max_envs: int | None = None, requires: tuple[str, ...] = (), description: str = "",
             replace: bool = False) -> PolicySpec:
    """Register a policy under ``name``; ``replace=True`` to overwrite an existing entry."""
    if not isinstance(name, str) or not name.replace("_", "").replace("-", "").isalnum():
        raise ValueError(f"policy name must be a non-empty word (letters, digits, '_', '-'), got {name!r}")
    if name in _REGISTRY and not replace:
        raise ValueError(f"a policy named {name!r} is already registered; pass replace=True to overwrite it")
    if not callable(make):
        raise TypeError(f"make must be a callable env -> policy, got {make!r}")
    if max_envs is not None and (not isinstance(max_envs, int) or max_envs < 1):
        raise ValueError(f"max_envs must be None or a positive integer, got {max_envs!r}")
    spec = PolicySpec(name, make, MappingProxyType(dict(env_kwargs or {})), max_envs, tuple(requires), description)
    _REGISTRY[name] = spec
    return spec


def registered() -> list[str]:
    """The registered names, in registration order."""
    return list(_REGISTRY)


def get(name: str) -> PolicySpec:
    """The entry of ``name``; an unknown name gets the list of known ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"no policy registered as {name!r}; registered: {', '.join(_REGISTRY)}") from None


def resolve(name: str) -> str:
    """The registry name of ``name``: ``"analytic"``, or ``"module:name"``, which imports ``module`` first
    (where its :func:`register` call runs) -- how a command reaches a policy registered outside this package."""
    if ":" in name:
        module, name = name.split(":", 1)
        import importlib

        try:
            importlib.import_module(module)
        except ImportError as e:
            raise KeyError(f"cannot import {module!r} to find policy {name!r}: {e}") from None
    get(name)
    return name


def make_policy(name: str, env: Any) -> Policy:
    """Build the registered policy ``name`` for ``env``."""
    return get(name).make(env)


def _analytic(env: Any) -> Policy:
    from baselines.policies.analytic import AnalyticPolicy

    return AnalyticPolicy(env)


def _lqr(env: Any) -> Policy:
    from baselines.policies.lqr import LQRPolicy

    return LQRPolicy(env)


def _tracking(env: Any) -> Policy:
    from baselines.policies.tracking import TrackingPolicy

    return TrackingPolicy(env)


register("analytic", _analytic, description="the paper's nested singular-perturbation law (Sections 3.2-3.4)")
register("lqr", _lqr, env_kwargs={"action_mode": "torque", "control_period": 0.1},
         description="the local LQR of Section 3.1, torque commands at 0.1 s")
register("tracking", _tracking, env_kwargs={"action_mode": "torque", "control_period": 0.1}, max_envs=1,
         requires=("casadi",), description="flies the minimum-time maneuver: plans with IPOPT, tracks, re-plans")
