"""ssap_env.threads: the serial/parallel choice follows measured cost, and the knob is validated."""

import numpy as np
import pytest

from ssap_env import UnderactuatedPointingVectorEnv
from ssap_env.threads import (
    FIRST_TRIAL,
    PARALLEL_MARGIN,
    PARALLEL_MEMORY,
    PROBE_EVERY,
    TRIAL_CALLS,
    KernelChooser,
    parse_threads,
)


class FakeClock:
    """The chooser's clock, advanced by the fake kernels: deterministic timings, no sleeping."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _kernels(cost, calls: list[str], clock: FakeClock):
    """Kernels that take ``cost[way]`` seconds (a number, or a function of nothing that draws one)."""
    def run(way: str) -> int:
        calls.append(way)
        c = cost[way]
        clock.t += c() if callable(c) else c
        return -1

    return (lambda *args: run("serial")), (lambda *args: run("parallel"))


def _chooser(cost, calls: list[str]) -> KernelChooser:
    clock = FakeClock()
    return KernelChooser(*_kernels(cost, calls, clock), threads=None, clock=clock)


def test_chooses_the_faster_way_and_follows_a_change():
    cost = {"serial": 0.004, "parallel": 0.0005}
    calls: list[str] = []
    chooser = _chooser(cost, calls)
    for _ in range(FIRST_TRIAL + 2 * TRIAL_CALLS + 5):
        chooser()
    assert chooser.mode == "parallel" and calls[-5:] == ["parallel"] * 5
    cost["serial"], cost["parallel"] = 0.0005, 0.004  # another process now loads a core
    for _ in range(3 * PROBE_EVERY):  # the next trial of the serial kernel finds it faster
        chooser()
    assert chooser.mode == "serial"
    # a confirmed choice is tried ever more rarely: the slow way costs almost nothing
    calls.clear()
    for _ in range(4 * PROBE_EVERY):
        chooser()
    assert calls.count("parallel") <= 1 + TRIAL_CALLS  # at most one trial
    choice = chooser.explain()
    assert choice["mode"] == "serial" and choice["setting"] == "auto" and "parallel" in choice["why"]
    assert [s["to"] for s in choice["switches"]] == ["parallel", "serial"]


@pytest.mark.parametrize("seed", range(10))
def test_no_parallel_gain_settles_on_serial_within_a_few_hundred_calls(seed):
    """Both ways equally fast (a machine whose cores give nothing together): the serial kernel, whatever the
    jitter of single calls and the calls another process preempts (1 in 20 takes 3x), since parallel must win by
    the margin over a stretch of calls."""
    rng = np.random.default_rng(seed)

    def call_time() -> float:
        return 0.001 * rng.uniform(0.92, 1.08) * (3.0 if rng.random() < 0.05 else 1.0)

    calls: list[str] = []
    chooser = _chooser({"serial": call_time, "parallel": call_time}, calls)
    for _ in range(300):
        chooser()
    assert chooser.mode == "serial"
    assert calls[-150:].count("parallel") <= 1 + TRIAL_CALLS  # settled: at most one trial in the last 150 calls


def test_a_busy_core_is_seen_although_most_parallel_calls_are_fast():
    """Under a busy core the parallel kernel is fast on most calls and very slow on those where the other process
    holds one of its cores: the chooser goes by throughput (the mean), and stays serial."""
    rng = np.random.default_rng(1)
    calls: list[str] = []
    # as measured here under a busy core: 0.44 ms typical, 1 call in 20 held up ~10 ms, against 0.82 ms serial
    chooser = _chooser({"serial": 0.0008, "parallel": lambda: 0.01 if rng.random() < 0.05 else 0.00044}, calls)
    for _ in range(500):
        chooser()
    after_first_trial = calls[FIRST_TRIAL + 2 * TRIAL_CALLS + 1:]
    assert chooser.mode == "serial" and after_first_trial.count("parallel") <= 2 * (1 + TRIAL_CALLS)


def test_parallel_needs_the_margin_and_is_left_when_slower():
    cost = {"serial": 0.002, "parallel": 0.002 * (PARALLEL_MARGIN + 0.05)}  # faster, but not by the margin
    calls: list[str] = []
    chooser = _chooser(cost, calls)
    for _ in range(FIRST_TRIAL + 2 * TRIAL_CALLS + 5):
        chooser()
    assert chooser.mode == "serial"
    cost["parallel"] = 0.002 * (PARALLEL_MARGIN - 0.3)  # now clearly faster: taken within a few trials (its
    for _ in range(8 * PROBE_EVERY):                      # memory of the slower calls has to fill with new ones)
        chooser()
    assert chooser.mode == "parallel"
    cost["parallel"] = 0.004  # slower than serial: left once its mean says so, without waiting for a trial
    for _ in range(PARALLEL_MEMORY // 2):
        chooser()
    assert chooser.mode == "serial"


def test_the_first_call_is_not_timed():
    """The first call compiles (or loads) the kernel: counting it would make the serial kernel look slow."""
    calls: list[str] = []
    first = [True]

    def serial_cost() -> float:
        if first[0]:
            first[0] = False
            return 5.0  # a compile
        return 0.001

    chooser = _chooser({"serial": serial_cost, "parallel": 0.00095}, calls)
    for _ in range(FIRST_TRIAL + 2 * TRIAL_CALLS + 5):
        chooser()
    assert chooser.mode == "serial"


def test_fixed_thread_counts():
    calls: list[str] = []
    serial, parallel = _kernels({"serial": 0.0, "parallel": 0.0}, calls, FakeClock())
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
    assert env.kernel_choice["setting"] == "auto" and env.kernel_choice["mode"] in ("serial", "parallel")
