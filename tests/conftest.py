"""Shared fixtures."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="module")
def cluster():
    """A 2-CPU local Ray cluster on the loopback address (baselines.sweep.start_local_ray), per test module."""
    ray = pytest.importorskip("ray")
    from baselines.sweep.run import disconnect, start_local_ray

    if ray.is_initialized():
        disconnect()
    start_local_ray(2)
    yield ray
    disconnect()


def pytest_report_header(config: pytest.Config) -> str:
    """The CPU class the golden rollouts are read for (tests/golden_cases.py), in the session header."""
    from golden_cases import GOLDEN, cpu_class

    return f"ssap golden rollouts: CPU class {cpu_class()}, {GOLDEN.name}"


# ---------------------------------------------------------------- the suite's time budget
#: the environment variable that sets a wall-time budget (s) for the whole session (.ci/run sets it)
BUDGET_ENV = "SSAP_SUITE_BUDGET_S"
_SESSION_START = time.monotonic()  # this file is loaded as the session starts, before collection


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Fail the session when it ran past ``SSAP_SUITE_BUDGET_S`` seconds: a slowdown is caught when it lands,
    not when CI's hard limit stops everything."""
    budget = os.environ.get(BUDGET_ENV)
    if not budget:
        return
    elapsed = time.monotonic() - _SESSION_START
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    line = f"suite wall time {elapsed:.0f} s of its {float(budget):.0f} s budget ({BUDGET_ENV})"
    if reporter is not None:
        reporter.ensure_newline()
        reporter.write_line(line)
    if elapsed > float(budget):
        if reporter is not None:
            reporter.write_line(f"FAILED: {line}: over budget (the slowest tests are listed below)")
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
