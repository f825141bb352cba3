"""ssap_env.threads: the serial/parallel choice follows measured cost, and the knob is validated."""

import time

import numpy as np
import pytest

from ssap_env import UnderactuatedPointingVectorEnv
from ssap_env.threads import PROBE_EVERY, KernelChooser, parse_threads


def _kernels(cost: dict[str, float], calls: list[str]):
    def serial(*args):
        calls.append("serial")
        time.sleep(cost["serial"])
        return -1

    def parallel(*args):
        calls.append("parallel")
        time.sleep(cost["parallel"])
        return -1

    return serial, parallel


def test_chooses_the_faster_way_and_follows_a_change():
    cost = {"serial": 0.004, "parallel": 0.0005}
    calls: list[str] = []
    chooser = KernelChooser(*_kernels(cost, calls), threads=None)
    for _ in range(20):
        chooser()
    assert chooser.mode == "parallel" and calls[-10:] == ["parallel"] * 10
    cost["serial"], cost["parallel"] = 0.0005, 0.004  # another process now loads a core
    for _ in range(3 * PROBE_EVERY):
        chooser()
    assert chooser.mode == "serial"
    # a confirmed choice is probed ever more rarely: the slow way costs almost nothing
    calls.clear()
    for _ in range(4 * PROBE_EVERY):
        chooser()
    assert calls.count("parallel") <= 2


def test_fixed_thread_counts():
    calls: list[str] = []
    serial, parallel = _kernels({"serial": 0.0, "parallel": 0.0}, calls)
    for _ in range(5):
        KernelChooser(serial, parallel, threads=1)()
    assert calls == ["serial"] * 5
    calls.clear()
    KernelChooser(serial, parallel, threads=None, enabled=False)()
    assert calls == ["serial"]


def test_threads_knob_is_validated(monkeypatch):
    assert parse_threads("auto") is None and parse_threads(1) == 1
    monkeypatch.setenv("SSAP_THREADS", "1")
    assert parse_threads(None) == 1
    monkeypatch.setenv("SSAP_THREADS", "many")
    with pytest.raises(ValueError, match="SSAP_THREADS must be 'auto' or a positive integer, got 'many'"):
        parse_threads(None)
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="threads must be 'auto' or a positive integer"):
            parse_threads(bad)
    with pytest.raises(ValueError, match="exceeds"):
        parse_threads(10_000)


def test_vector_env_results_do_not_depend_on_the_threads():
    outs = []
    for threads in (1, "auto"):
        env = UnderactuatedPointingVectorEnv(100, threads=threads)
        obs, _ = env.reset(seed=4)
        rng = np.random.default_rng(0)
        for _ in range(12):
            obs, *_ = env.step(rng.uniform(-1, 1, (100, 2)))
        outs.append(obs)
    assert outs[0].tobytes() == outs[1].tobytes()
