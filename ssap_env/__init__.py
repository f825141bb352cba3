"""ssap_env: single-axis pointing of an underactuated spacecraft, as a Gymnasium environment.

``import ssap_env`` registers ``UnderactuatedPointing-v0`` (and the variants in
``ENV_IDS``); ``gym.make("ssap_env:UnderactuatedPointing-v0")`` works without the
import. See :class:`ssap_env.env.UnderactuatedPointingEnv` for the manual.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from ssap_env.env import UnderactuatedPointingEnv
from ssap_env.moved import alias_modules
from ssap_env.params import SpacecraftParams
from ssap_env.vector_env import UnderactuatedPointingVectorEnv

__all__ = ["ENV_IDS", "PRECISION_INTERFACE", "SpacecraftParams", "UnderactuatedPointingEnv",
           "UnderactuatedPointingVectorEnv"]
__version__ = "0.1.0"

#: old module -> its module now (the measuring commands moved to ssap_env.tools); old names still import
MOVED = {"ssap_env.bench": "ssap_env.tools.bench", "ssap_env.reliability": "ssap_env.tools.reliability"}
alias_modules(MOVED)

#: what UnderactuatedPointingPrecision-v0 changes against UnderactuatedPointing-v0: only how a policy acts,
#: sees and is rewarded
PRECISION_INTERFACE: dict[str, object] = {"action_mode": "increment", "observation": "precision",
                                          "shaping_weight": 1.0, "shaping_gamma": 0.995}

#: Registered ids and their keyword arguments (built in one loop, tests iterate over it).
ENV_IDS: dict[str, dict[str, object]] = {
    "UnderactuatedPointing-v0": {},
    "UnderactuatedPointingRandomTarget-v0": {"target": "random"},
    "UnderactuatedPointingRestToRest-v0": {"initial_state": "rest"},
    "UnderactuatedPointingRandomized-v0": {
        "target": "random",
        "randomize": {"residual_momentum": 0.5, "max_torque": 0.5, "inertia": 0.1},
    },
    # the randomized variant on realistic hardware and orbit (ssap_env.realism.REALISTIC, docs/realism.md)
    "UnderactuatedPointingRealistic-v0": {
        "target": "random",
        "randomize": {"residual_momentum": 0.5, "max_torque": 0.5, "inertia": 0.1},
        "realism": "realistic",
    },
    # v0's spacecraft, starts, dynamics and success criterion with an interface made for learning the last
    # 0.1 deg (the env manual's Version History)
    "UnderactuatedPointingPrecision-v0": PRECISION_INTERFACE,
}

for _env_id, _kwargs in ENV_IDS.items():
    if _env_id not in registry:
        register(
            id=_env_id,
            entry_point="ssap_env.env:make_env",
            vector_entry_point="ssap_env.vector_env:UnderactuatedPointingVectorEnv",
            # No max_episode_steps here: the entry point (and the vector env) truncate at ``time_limit`` seconds
            # whatever the control period (see ssap_env.env._CheckedEntryPoint).
            kwargs=dict(_kwargs),
        )
