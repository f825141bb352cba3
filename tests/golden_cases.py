"""Golden rollouts that pin the numerics of ``UnderactuatedPointing-v0`` and the Monte Carlo engine bit for bit.

``python tests/golden_cases.py --write`` records them into the file for this machine's CPU class
(:data:`GOLDEN`). The data committed there was recorded on commit fb4718d, *before* the
structure-of-arrays kernel replaced the row-by-row one (issue "The kernel at the machine's
limit"). So ``tests/test_golden.py`` proves that the rewrite changed no bit of any
observation, reward, flag or per-run Monte Carlo result. Never rewrite a file to make that
test pass: a difference is a bug in the kernel.

There is one file per CPU class, because the reset path's numpy code (its float64 ufuncs and
the BLAS behind it) picks its SIMD code by CPU:

* ``golden.npz``: recorded on an AVX-512 machine (not an AMD one: see the next file);
* ``golden_avx2.npz``: recorded on an AVX2 machine (AMD Zen 3), from the same commit fb4718d;
* ``golden_avx512_amd.npz``: recorded on an AMD EPYC with AVX-512 (numpy's features up to
  AVX512_ICL, with AVX512_BF16), from the same commit fb4718d, on 2026-12-24.

On the AVX2 machine, fb4718d reproduced every array of ``golden.npz`` except the rewards of
three cases: momentum_randomized, torque_randomized_p05 and wheel_limit. There 96 to 227
entries differ, by at most 4 ulp. On the AMD AVX-512 machine, fb4718d reproduced every array
of ``golden.npz`` except wheel_limit's rewards: 109 entries, by at most 4 ulp (5.6e-17). On both,
the current code matches fb4718d bit for bit, apart from the deliberate torque_limited change
that the test names.

Only public entry points are used (``gym.make``, ``gym.make_vec``, ``baselines.montecarlo.campaigns``),
so the cases run unchanged on the old and the new code.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import ssap_env  # noqa: F401  (registers the ids)


def _cpu_vendor() -> str:
    """The CPU's vendor string (``/proc/cpuinfo``'s vendor_id, e.g. AuthenticAMD); "" where unknown."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("vendor_id"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return ""


def cpu_class() -> str:
    """``"avx512"``, ``"avx512_amd"`` or ``"avx2"``: the SIMD class numpy dispatches its float64 code to on
    this CPU, with AMD's AVX-512 apart (its rewards differ from the other AVX-512 recording by a few ulp)."""
    from numpy._core._multiarray_umath import __cpu_features__

    if not __cpu_features__.get("AVX512F"):
        return "avx2"
    return "avx512_amd" if _cpu_vendor() == "AuthenticAMD" else "avx512"


GOLDEN = Path(__file__).parent / "data" / {"avx512": "golden.npz", "avx2": "golden_avx2.npz",
                                           "avx512_amd": "golden_avx512_amd.npz"}[cpu_class()]
#: copies in the vector cases: not a multiple of any SIMD block size, so the remainder block is covered
NUM_ENVS = 37


def _vector_case(env_id: str, steps: int, action_scale: float, seed: int, **kwargs: Any) -> dict[str, np.ndarray]:
    env = gym.make_vec(env_id, num_envs=NUM_ENVS, vectorization_mode="vector_entry_point", **kwargs)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "reward", "terminated", "truncated",
                                                         "torque_limited", "momentum_limited", "action_clipped")}
    out["obs"].append(obs)
    for _ in range(steps):
        # some actions outside [-1, 1] (clipped and flagged), many at the rails (torque limit)
        a = np.clip(rng.normal(0.0, action_scale, size=(NUM_ENVS, 2)), -1.3, 1.3)
        obs, reward, term, trunc, info = env.step(a)
        out["obs"].append(obs)
        out["reward"].append(reward)
        out["terminated"].append(term)
        out["truncated"].append(trunc)
        for k in ("torque_limited", "momentum_limited", "action_clipped"):
            out[k].append(np.asarray(info[k]))
    env.close()
    return {k: np.stack(v) for k, v in out.items()}


def _wheel_limit_case(seed: int) -> dict[str, np.ndarray]:
    """Torque mode with both wheels started near +-h_max and driven outward: the momentum-limit branch."""
    env = gym.make_vec("UnderactuatedPointing-v0", num_envs=NUM_ENVS, vectorization_mode="vector_entry_point",
                       action_mode="torque", control_period=0.1)
    h = np.tile([1.9, -1.85], (NUM_ENVS, 1))
    obs, _ = env.reset(seed=seed, options={"wheel_momentum": h})
    a = np.tile([1.0, -1.0], (NUM_ENVS, 1))
    a[::3] *= -1.0  # a third of the copies drive inward
    out: dict[str, list[np.ndarray]] = {"obs": [obs], "reward": [], "momentum_limited": [], "torque_limited": []}
    for _ in range(40):
        obs, reward, _, _, info = env.step(a)
        out["obs"].append(obs)
        out["reward"].append(reward)
        out["momentum_limited"].append(np.asarray(info["momentum_limited"]))
        out["torque_limited"].append(np.asarray(info["torque_limited"]))
    env.close()
    return {k: np.stack(v) for k, v in out.items()}


def _single_case(seed: int) -> dict[str, np.ndarray]:
    env = gym.make("UnderactuatedPointing-v0")
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rows, rewards = [obs], []
    for _ in range(120):
        obs, reward, term, trunc, _ = env.step(rng.uniform(-1, 1, size=2).astype(np.float32))
        rows.append(obs)
        rewards.append(reward)
        if term or trunc:
            obs, _ = env.reset()
            rows.append(obs)
    return {"obs": np.stack(rows), "reward": np.array(rewards)}


def _monte_carlo_case(case: str, runs: int, seed: int) -> dict[str, np.ndarray]:
    from baselines.montecarlo.campaigns import CASES, run_campaign

    res = run_campaign(CASES[case], runs, seed=seed)
    return {k: v for k, v in res.items() if k != "x0"}


def compute() -> dict[str, np.ndarray]:
    """Every golden array, keyed ``case/field``."""
    cases: dict[str, dict[str, np.ndarray]] = {
        "momentum_randomized": _vector_case("UnderactuatedPointingRandomized-v0", 80, 0.8, 3),
        "momentum_default": _vector_case("UnderactuatedPointing-v0", 60, 0.5, 4),
        "torque_p01": _vector_case("UnderactuatedPointing-v0", 80, 2.0, 5, action_mode="torque",
                                   control_period=0.1),
        "torque_randomized_p05": _vector_case("UnderactuatedPointingRandomized-v0", 40, 2.0, 6,
                                              action_mode="torque", control_period=0.05),
        "wheel_limit": _wheel_limit_case(7),
        "single": _single_case(8),
        "mc_nominal": _monte_carlo_case("nominal", 64, 11),
        "mc_gmax_minus": _monte_carlo_case("gmax_minus", 24, 12),
    }
    return {f"{c}/{k}": v for c, d in cases.items() for k, v in d.items()}


def main(argv: list[str]) -> None:
    arrays = compute()
    if "--write" in argv:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(GOLDEN, **arrays)
        print(f"wrote {len(arrays)} arrays to {GOLDEN}")
    else:
        print(f"{len(arrays)} arrays (pass --write to record them)")


if __name__ == "__main__":
    main(sys.argv[1:])
