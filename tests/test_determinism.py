"""Determinism: same seed -> bit-identical results across processes, vectorizations, pickling and worker counts.

"Identical" means equal bytes (same dtype and shape, then ``tobytes()``): stricter than
``np.array_equal`` (tells -0.0 from 0.0 and compares NaN payloads), never ``allclose``.

Autoreset modes: Gymnasium's vector envs and the native one default to NEXT_STEP (the
step after an episode ends resets that copy, ignores its action, returns reward 0);
SB3's vector envs (and the native env's SB3 adapter) reset in the same step and put the
last observation in ``infos[i]["terminal_observation"]``. Each is compared only with
N single envs driven under the same rule (see :func:`single_rollout`).
"""

from __future__ import annotations

import multiprocessing
import pickle
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numba
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import ssap_env
from ssap_env.vector_env import UnderactuatedPointingVectorEnv

# the randomized variant draws parameters at every reset: autoresets must continue each copy's RNG stream
ENV_ID = "UnderactuatedPointingRandomized-v0"
ENV_KWARGS = ssap_env.ENV_IDS[ENV_ID]
# random actions never succeed: episodes end by truncation, at steps 40 and 81 (NEXT_STEP) / 40 and 80 (SAME_STEP)
MAX_STEPS = 40
N, STEPS, SEED = 3, 100, 7
Record = dict[str, np.ndarray]


def _actions(n: int = N, steps: int = STEPS) -> np.ndarray:
    return np.random.default_rng(0).uniform(-1, 1, (steps, n, 2)).astype(np.float32)


class _Recorder:
    """Collects obs (float32), rewards, terminated, truncated and final obs (NaN where no episode ended)."""

    def __init__(self, obs: np.ndarray) -> None:
        self.obs, self.rew, self.term, self.trunc, self.final = [np.asarray(obs)], [], [], [], []

    def add(self, obs: Any, rew: Any, term: Any, trunc: Any, final: np.ndarray | None = None) -> None:
        self.obs.append(np.asarray(obs))
        self.rew.append(np.asarray(rew))
        self.term.append(np.asarray(term, dtype=bool))
        self.trunc.append(np.asarray(trunc, dtype=bool))
        self.final.append(np.full_like(self.obs[0], np.nan) if final is None else final)

    def record(self) -> Record:
        return {k: np.stack(getattr(self, k)) for k in ("obs", "rew", "term", "trunc", "final")}


def _final_obs(info: dict[str, Any], n: int) -> np.ndarray:
    final = np.full((n, 30), np.nan, dtype=np.float32)
    for i in np.flatnonzero(info.get("_final_obs", np.zeros(n, dtype=bool))):
        final[i] = info["final_obs"][i]
    return final


def single_rollout(same_step: bool) -> Record:
    """The reference: N single envs (``gym.make``) seeded SEED + i, each autoreset by hand."""
    envs = [gym.make(ENV_ID, max_episode_steps=MAX_STEPS) for _ in range(N)]
    rec = _Recorder(np.stack([e.reset(seed=SEED + i)[0] for i, e in enumerate(envs)]))
    done = np.zeros(N, dtype=bool)
    for a in _actions():
        out = []
        final = np.full((N, 30), np.nan, dtype=np.float32)
        for i, e in enumerate(envs):
            if done[i]:  # NEXT_STEP only: this step is the reset
                out.append((e.reset()[0], 0.0, False, False))
                continue
            obs, r, term, trunc, _ = e.step(a[i])
            if same_step and (term or trunc):
                final[i], obs = obs, e.reset()[0]
            out.append((obs, r, term, trunc))
        obs, rew, term, trunc = (np.array(c) for c in zip(*out, strict=True))
        rec.add(obs, rew, term, trunc, final)
        done = np.zeros(N, dtype=bool) if same_step else term | trunc
    return rec.record()


def gym_vector_rollout(venv: gym.vector.VectorEnv, actions: np.ndarray | None = None) -> Record:
    """A Gymnasium vector env (either autoreset mode) reset with ``seed=SEED`` (copy i: SEED + i)."""
    actions = _actions()[:, :venv.num_envs] if actions is None else actions
    rec = _Recorder(venv.reset(seed=SEED)[0])
    for a in actions:
        obs, rew, term, trunc, info = venv.step(a)
        rec.add(obs, rew, term, trunc, _final_obs(info, venv.num_envs))
    venv.close()
    return rec.record()


def sb3_rollout(venv: Any) -> Record:
    """An SB3 VecEnv (same-step autoreset) seeded with SEED (copy i: SEED + i)."""
    venv.seed(SEED)
    rec = _Recorder(venv.reset())
    for a in _actions()[:, :venv.num_envs]:
        obs, rew, dones, infos = venv.step(a)
        trunc = np.array([bool(i.get("TimeLimit.truncated", False)) for i in infos])
        final = np.full((venv.num_envs, 30), np.nan, dtype=np.float32)
        for i in np.flatnonzero(dones):
            final[i] = infos[i]["terminal_observation"]
        rec.add(obs, rew, dones & ~trunc, trunc, final)
    venv.close()
    return rec.record()


def native_rollout(n: int, threads: int) -> Record:
    """The native vector env with ``n`` copies stepped on ``threads`` numba threads."""
    old = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        return gym_vector_rollout(UnderactuatedPointingVectorEnv(n, max_episode_steps=MAX_STEPS, **ENV_KWARGS),
                                  _actions(n))
    finally:
        numba.set_num_threads(old)


def continue_rollout(venv: Any, start: int, sb3: bool) -> Record:
    """Drive a vector env (native or SB3 adapter; or its pickle, unpickled first) through actions[start:]."""
    venv = pickle.loads(venv) if isinstance(venv, bytes) else venv
    rec = _Recorder(np.zeros((N, 30), dtype=np.float32))
    for a in _actions()[start:]:
        if sb3:
            obs, rew, dones, infos = venv.step(a)
            trunc = np.array([bool(i.get("TimeLimit.truncated", False)) for i in infos])
            rec.add(obs, rew, dones & ~trunc, trunc)
        else:
            rec.add(*venv.step(a)[:4])
    return rec.record()


def assert_identical(a: Record, b: Record, keys: tuple[str, ...] = ("obs", "rew", "term", "trunc", "final")) -> None:
    for k in keys:
        x, y = a[k], b[k]
        assert (x.dtype, x.shape) == (y.dtype, y.shape), k
        assert x.tobytes() == y.tobytes(), f"{k} differs, e.g. at {np.argwhere(x != y)[:3].tolist()}"


def _float32_rewards(ref: Record) -> Record:
    return {**ref, "rew": ref["rew"].astype(np.float32)}  # DummyVecEnv's buffer and the adapter are float32


def _first(ref: Record, n: int) -> Record:
    """The reference's first ``n`` copies (copy i depends only on its seed SEED + i and its actions)."""
    return {k: v[:, :n] for k, v in ref.items()}


# Each spawned child pays its imports and numba's cache loads (~2 s of CPU; torch too for SB3's
# worker): the process-based vector envs get 2 copies, compared with the reference's first 2.
SPAWNED_COPIES = 2


@pytest.fixture(scope="module")
def spawned():
    """One fresh interpreter (spawn: no state inherited from this one) for the cross-process runs."""
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        yield pool


@pytest.fixture(scope="module")
def reference() -> dict[AutoresetMode, Record]:
    refs = {AutoresetMode.NEXT_STEP: single_rollout(False), AutoresetMode.SAME_STEP: single_rollout(True)}
    trunc = refs[AutoresetMode.NEXT_STEP]["trunc"]
    assert trunc.sum() == 2 * N and trunc[MAX_STEPS - 1].all()  # the run spans two autoresets
    return refs


def test_reference_is_reproduced_in_a_spawned_process(spawned, reference):
    for mode, same_step in ((AutoresetMode.NEXT_STEP, False), (AutoresetMode.SAME_STEP, True)):
        assert_identical(spawned.submit(single_rollout, same_step).result(), reference[mode])


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_gymnasium_vector_envs_match_single_envs(mode, reference):
    ref = reference[mode]
    kw = {"max_episode_steps": MAX_STEPS}
    assert_identical(gym_vector_rollout(gym.make_vec(ENV_ID, N, vectorization_mode="vector_entry_point",
                                                     autoreset_mode=mode, **kw)), ref)
    assert_identical(gym_vector_rollout(gym.make_vec(ENV_ID, N, vectorization_mode="sync",
                                                     vector_kwargs={"autoreset_mode": mode}, **kw)), ref)
    if mode == AutoresetMode.NEXT_STEP:  # one spawned AsyncVectorEnv is enough
        venv = gym.make_vec(ENV_ID, SPAWNED_COPIES, vectorization_mode="async",
                            vector_kwargs={"context": "spawn", "autoreset_mode": mode}, **kw)
        assert_identical(gym_vector_rollout(venv), _first(ref, SPAWNED_COPIES))


def test_sb3_vec_envs_match_single_envs(reference):
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from ssap_env.sb3 import SB3VecEnv

    ref = reference[AutoresetMode.SAME_STEP]
    make = partial(gym.make, f"ssap_env:{ENV_ID}", max_episode_steps=MAX_STEPS)  # importable in a spawned child
    assert_identical(sb3_rollout(SB3VecEnv(N, max_episode_steps=MAX_STEPS, **ENV_KWARGS)), _float32_rewards(ref))
    assert_identical(sb3_rollout(DummyVecEnv([make] * N)), _float32_rewards(ref))
    subproc = SubprocVecEnv([make] * SPAWNED_COPIES, start_method="spawn")
    assert_identical(sb3_rollout(subproc), _first(ref, SPAWNED_COPIES))  # float64 rewards: it stacks the floats


def test_native_parallel_kernel_across_processes_and_thread_counts(spawned):
    n = 70  # above PARALLEL_MIN_ROWS: the chunked parallel kernel, chunks set by the thread count
    here = native_rollout(n, numba.config.NUMBA_NUM_THREADS)
    assert_identical(spawned.submit(native_rollout, n, 1).result(), here)
    assert_identical(native_rollout(n, 1), here)


@pytest.mark.parametrize("start", [25, MAX_STEPS])  # mid-episode, and with resets pending (NEXT_STEP)
@pytest.mark.parametrize("sb3", [False, True], ids=["native", "sb3_adapter"])
def test_pickle_mid_episode_continues_identically(sb3, start, spawned):
    if sb3:
        from ssap_env.sb3 import SB3VecEnv

        venv: Any = SB3VecEnv(N, seed=SEED, max_episode_steps=MAX_STEPS, **ENV_KWARGS)
        venv.reset()
    else:
        venv = UnderactuatedPointingVectorEnv(N, max_episode_steps=MAX_STEPS, **ENV_KWARGS)
        venv.reset(seed=SEED)
    for a in _actions()[:start]:
        venv.step(a)
    blob = pickle.dumps(venv)
    there = spawned.submit(continue_rollout, blob, start, sb3)  # unpickled in a fresh interpreter
    clone = continue_rollout(blob, start, sb3)
    original = continue_rollout(venv, start, sb3)
    assert_identical(clone, original, ("obs", "rew", "term", "trunc"))
    assert_identical(there.result(), original, ("obs", "rew", "term", "trunc"))
    assert original["trunc"].any()  # an autoreset after the round trip


# ---------------------------------------------------------------- worker counts
def _results(report: Path) -> list[str]:
    """The report without its run-dependent lines: the command (its --workers and --out differ) and wall times."""
    return [line for line in report.read_text().splitlines() if not line.startswith(("Command:", "Wall time:"))]


@pytest.fixture
def worker_counts() -> tuple[int, int]:
    most = numba.config.NUMBA_NUM_THREADS
    if most < 2:
        pytest.skip("NUMBA_NUM_THREADS=1: a single worker count to try")
    return 1, most


def _spy(monkeypatch: pytest.MonkeyPatch, module: Any, name: str, seen: list[tuple[int, ...]]) -> None:
    """Wrap ``module.name`` (a parallel kernel) to record the thread count and chunk count of each call."""
    kernel = getattr(module, name)

    def spy(*args: Any) -> Any:
        seen.append((numba.get_num_threads(), args[-1]))
        return kernel(*args)

    monkeypatch.setattr(module, name, spy)


def test_monte_carlo_does_not_depend_on_workers(tmp_path, worker_counts, monkeypatch):
    from baselines.montecarlo import blocks as closed_loop_blocks
    from baselines.montecarlo.paper import main

    seen: list[tuple[int, ...]] = []
    _spy(monkeypatch, closed_loop_blocks, "run_parallel_libm", seen)
    for w in worker_counts:
        argv = ["--table1", "--runs", "64", "--quiet", "--workers", str(w), "--out", str(tmp_path / f"w{w}")]
        assert main(argv) == 0
    # the work was really split differently (threads, chunks: CHUNKS_PER_THREAD per thread)
    per = closed_loop_blocks.CHUNKS_PER_THREAD
    assert sorted(set(seen)) == [(w, min(64, per * w)) for w in worker_counts]
    a, b = (tmp_path / f"w{w}" for w in worker_counts)
    assert _results(a / "report.md") == _results(b / "report.md")
    chunks = sorted(p.name for p in (a / "runs").glob("*.npz"))
    assert len(chunks) == 5 and chunks == sorted(p.name for p in (b / "runs").glob("*.npz"))
    for name in chunks:  # per-run results, bit for bit (the table rounds them)
        with np.load(a / "runs" / name) as f, np.load(b / "runs" / name) as g:
            assert f.files == g.files
            assert_identical(dict(f), dict(g), tuple(f.files))


def test_comparison_does_not_depend_on_workers(tmp_path, worker_counts, monkeypatch):
    import torch

    from ssap_env import vector_env
    from training import compare
    from training.loading import AGENTS_DIR

    if not (AGENTS_DIR / "ppo" / "card.json").exists():
        pytest.skip("no shipped ppo agent")
    seen: list[tuple[int, ...]] = []
    kernels = vector_env.step_finished_kernels

    def spied_kernels(*variant: Any) -> tuple[Any, Any]:
        serial, parallel = kernels(*variant)
        box = type("Box", (), {"kernel": parallel})
        _spy(monkeypatch, box, "kernel", seen)
        return serial, box.kernel

    monkeypatch.setattr(vector_env, "step_finished_kernels", spied_kernels)
    outs: list[dict[str, np.ndarray]] = []
    summarize = compare.summarize

    def recording_summarize(out: dict[str, np.ndarray], *args: Any) -> dict[str, Any]:
        outs.append(out)  # every policy's raw per-run results, which the table rounds
        return summarize(out, *args)

    monkeypatch.setattr(compare, "summarize", recording_summarize)
    threads = torch.get_num_threads()
    for w in worker_counts:
        # 70 episodes: above PARALLEL_MIN_ROWS, so the env steps with the chunked parallel kernel
        argv = ["--episodes", "70", "--time-limit", "300", "--quiet", "--agents", str(AGENTS_DIR / "ppo"),
                "--allow-env-mismatch", "--workers", str(w), "--out", str(tmp_path / f"w{w}")]
        assert compare.main(argv) == 0
    assert torch.get_num_threads() == threads  # restored
    from ssap_env.threads import CHUNKS_PER_THREAD

    assert sorted(set(seen)) == [(w, CHUNKS_PER_THREAD * w) for w in worker_counts]
    a, b = (tmp_path / f"w{w}" / "report.md" for w in worker_counts)
    assert _results(a) == _results(b)
    assert "| analytic |" in a.read_text() and "| ppo |" in a.read_text()
    assert len(outs) == 4  # analytic and ppo, per worker count: per-run results and traces, bit for bit
    for x, y in zip(outs[:2], outs[2:], strict=True):
        assert_identical(x, y, tuple(x))


@pytest.mark.parametrize("command", ["paper", "compare"])
def test_workers_is_validated(command, tmp_path, capsys):
    from baselines.montecarlo import paper
    from training import compare

    most = numba.config.NUMBA_NUM_THREADS
    main, argv = (paper.main, ["--table1"]) if command == "paper" else (compare.main, [])
    for bad in (0, most + 1):
        with pytest.raises(SystemExit):
            main([*argv, "--workers", str(bad), "--out", str(tmp_path)])
        assert f"--workers must be between 1 and {most} (NUMBA_NUM_THREADS), got {bad}" in capsys.readouterr().err
