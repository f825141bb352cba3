"""Long runs, on demand only: ``python -m pytest -m slow``."""

import hashlib
import json

import numpy as np
import pytest
from conftest import DATA

from baselines.montecarlo.campaigns import CASES, PAPER_TABLE1, run_campaign, statistics

GOLDEN_TABLE1 = json.loads((DATA / "golden_table1.json").read_text())


@pytest.fixture(scope="module")
def campaigns():
    return {}


def _campaign(campaigns, case):
    if case not in campaigns:
        campaigns[case] = run_campaign(CASES[case], 10_000, seed=0)
    return campaigns[case]


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_table1_campaign_within_10_percent_of_the_paper(campaigns, case):
    """Issue acceptance: 10,000 runs, 100 % convergence, mean/p10/p50/p90 within +-10 % of Table 1."""
    r = _campaign(campaigns, case)
    assert np.isfinite(r["t_f"]).all()
    s = statistics(r["t_f"])
    for key in ("mean", "p10", "p50", "p90"):
        assert abs(s[key] / PAPER_TABLE1[case][key] - 1) <= 0.10, (key, s[key], PAPER_TABLE1[case][key])


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_table1_per_run_results_are_those_of_the_row_by_row_kernel(campaigns, case):
    """Every per-run figure of Table 1 is bit-identical to what the kernel before the SIMD rewrite produced
    (digests recorded on fb4718d; never re-record them to make this pass)."""
    r = _campaign(campaigns, case)
    h = hashlib.sha256()
    for field in GOLDEN_TABLE1["fields"]:
        h.update(np.ascontiguousarray(r[field], dtype=np.float64).tobytes())
    assert h.hexdigest() == GOLDEN_TABLE1["sha256"][case]


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_the_opt_in_simd_build_keeps_every_table1_t_f(campaigns, case):
    """``math_lib="simd"`` (vectorized atan2/asin/exp, FMA): as ``python -m baselines.montecarlo.bench --compare``
    reports, every one of the 10,000 t_f per case is the exact build's, so Table 1 is unchanged."""
    r = _campaign(campaigns, case)
    s = run_campaign(CASES[case], 10_000, seed=0, math_lib="simd")
    np.testing.assert_array_equal(s["t_f"], r["t_f"])
    assert statistics(s["t_f"]) == statistics(r["t_f"])
    np.testing.assert_allclose(s["final_attitude_error"], r["final_attitude_error"], rtol=0, atol=1e-9)
