"""Long runs, on demand only: ``python -m pytest -m slow``."""

import numpy as np
import pytest

from baselines.campaigns import CASES, PAPER_TABLE1, run_campaign, statistics


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_table1_campaign_within_10_percent_of_the_paper(case):
    """Issue acceptance: 10,000 runs, 100 % convergence, mean/p10/p50/p90 within +-10 % of Table 1."""
    r = run_campaign(CASES[case], 10_000, seed=0)
    assert np.isfinite(r["t_f"]).all()
    s = statistics(r["t_f"])
    for key in ("mean", "p10", "p50", "p90"):
        assert abs(s[key] / PAPER_TABLE1[case][key] - 1) <= 0.10, (key, s[key], PAPER_TABLE1[case][key])
