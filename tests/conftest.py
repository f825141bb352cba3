"""Shared fixtures."""

from __future__ import annotations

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
    from baselines.sweep import start_local_ray

    if ray.is_initialized():
        ray.shutdown()
    start_local_ray(2)
    yield ray
    ray.shutdown()


def pytest_report_header(config: pytest.Config) -> str:
    """The CPU class the golden rollouts are read for (tests/golden_cases.py), in the session header."""
    from golden_cases import GOLDEN, cpu_class

    return f"ssap golden rollouts: CPU class {cpu_class()}, {GOLDEN.name}"
