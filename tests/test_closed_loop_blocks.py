"""The blocked closed-loop engine: its remainder block, its opt-in SIMD build, the exact attitude test.

Tests that fly the opt-in SIMD build are marked ``slow`` (CI runs them): compiling that build's
step takes ~1 min on a cold cache, which the default suite cannot spare. The SIMD law and its
functions are tested in the default suite (here and in tests/test_vector_math.py).
"""

import math

import numpy as np
import pytest
from numba import njit

from baselines.montecarlo.blocks import BLOCK
from baselines.montecarlo.campaigns import CASES, paper_problem, run_states
from baselines.montecarlo.closed_loop import _attitude_error, angle_test_bounds, run_closed_loop, within_angle
from baselines.montecarlo.law import ControllerParams, wheel_momentum_command, wheel_momentum_command_simd
from ssap_env.attitude import dcm_from_euler313
from ssap_env.initial_states import paper_states


def _starts(case, n, seed):
    p = CASES[case].params()
    return p, paper_problem(p.residual_momentum), paper_states(np.random.default_rng(seed), n, p.inertia,
                                                                p.residual_momentum)


def _fields(r):
    return {k: getattr(r, k) for k in ("t_f", "initial_attitude_error", "final_attitude_error", "final_rate",
                                       "max_wheel_momentum", "torque_limited_time", "final_state")}


@pytest.mark.parametrize("math_lib", ["libm", pytest.param("simd", marks=pytest.mark.slow)])
def test_a_run_gives_the_same_bits_in_any_block_chunk_or_company(math_lib):
    """13 runs (a remainder block of 5 beside a full one) in one chunk, in 3 chunks, and a part alone."""
    assert 13 % BLOCK and 13 > BLOCK
    p, geo, x0 = _starts("nominal", 13, seed=11)
    whole = _fields(run_states(x0, p, geo, ControllerParams(), t_max=1500.0, chunks=1, math_lib=math_lib))
    split = _fields(run_states(x0, p, geo, ControllerParams(), t_max=1500.0, chunks=3, math_lib=math_lib))
    part = _fields(run_states(x0[4:7], p, geo, ControllerParams(), t_max=1500.0, chunks=1, math_lib=math_lib))
    for k in whole:
        assert whole[k].tobytes() == split[k].tobytes(), k
        assert whole[k][4:7].tobytes() == part[k].tobytes(), k


@pytest.mark.slow
@pytest.mark.parametrize("case", ["nominal", "gmax_minus"])
def test_the_simd_build_ends_the_runs_where_the_libm_build_does(case):
    """The opt-in build against the reference on 24 runs, torque-saturated ones included.

    ``python -m baselines.montecarlo.bench --compare`` finds every one of the 50,000 Table 1 t_f
    unchanged; here every t_f within one step, and the final attitudes within 1e-9 rad.
    """
    p, geo, x0 = _starts(case, 24, seed=3)
    a = run_states(x0, p, geo, ControllerParams(), t_max=1500.0)
    b = run_states(x0, p, geo, ControllerParams(), t_max=1500.0, math_lib="simd")
    assert a.converged.all() and b.converged.all()
    assert np.abs(a.t_f - b.t_f).max() <= p.integration_step
    assert np.mean(a.t_f == b.t_f) >= 0.9
    np.testing.assert_allclose(b.final_attitude_error, a.final_attitude_error, rtol=0, atol=1e-9)
    assert (a.torque_limited_time > 0).any()  # the saturation branch (Eqs. 28-29) was taken
    np.testing.assert_allclose(b.torque_limited_time, a.torque_limited_time, rtol=0, atol=p.integration_step)
    np.testing.assert_array_equal(a.initial_attitude_error, b.initial_attitude_error)  # bookkeeping stays exact


@pytest.mark.slow
def test_the_simd_build_keeps_the_wheel_momentum_limit():
    """A wheel limit that binds (0.9 N m s, just above H0): both builds keep it and agree on t_f."""
    p0 = CASES["nominal"].params()
    p = p0.replace(max_wheel_momentum=0.9)
    geo = paper_problem(p.residual_momentum)
    x0 = paper_states(np.random.default_rng(8), 16, p.inertia, p.residual_momentum)
    x0[:, 7:9] = np.clip(x0[:, 7:9], -0.9, 0.9)
    a = run_states(x0, p, geo, ControllerParams(), t_max=1500.0)
    b = run_states(x0, p, geo, ControllerParams(), t_max=1500.0, math_lib="simd")
    # the limit is tested at the RK4 stages, so a step may overshoot it by up to g_max dt
    overshoot = p.max_torque * p.integration_step
    for r in (a, b):
        assert (r.max_wheel_momentum >= 0.9).any()  # the limit was reached
        assert (r.max_wheel_momentum <= 0.9 + overshoot).all()
    assert np.array_equal(a.converged, b.converged)
    ok = a.converged
    assert np.abs(a.t_f[ok] - b.t_f[ok]).max() <= p.integration_step


@njit(error_model="numpy")
def _both_laws(t, h, g_max, c, out):
    for i in range(t.shape[0]):
        m = t[i]
        out[i, 0], out[i, 1] = wheel_momentum_command(m[0, 0], m[0, 1], m[0, 2], m[1, 2], m[2, 0], m[2, 1],
                                                      m[2, 2], h[i, 0], h[i, 1], 10.0, 9.0, 8.0, 0.85, g_max[i],
                                                      0.2, 0.3, -1.1, c)
        out[i, 2], out[i, 3] = wheel_momentum_command_simd(m[0, 0], m[0, 1], m[0, 2], m[1, 2], m[2, 0], m[2, 1],
                                                           m[2, 2], h[i, 0], h[i, 1], 10.0, 9.0, 8.0, 0.85,
                                                           g_max[i], 0.2, 0.3, -1.1, c)


def test_the_simd_law_matches_the_libm_law_everywhere_including_the_singular_attitudes():
    rng = np.random.default_rng(4)
    n = 4000
    angles = np.column_stack([rng.uniform(-math.pi, math.pi, n), rng.uniform(0, math.pi, n),
                              rng.uniform(-math.pi, math.pi, n)])
    angles[:200, 1] = 0.0  # Theta = 0 and pi exactly: the singular branch
    angles[200:400, 1] = math.pi
    t = np.stack([dcm_from_euler313(a) for a in angles])
    h = rng.uniform(-2.0, 2.0, (n, 2))
    g_max = np.where(rng.random(n) < 0.5, 0.001, 1.0)  # saturated (f > 1, exp) and not
    out = np.empty((n, 4))
    _both_laws(t, h, g_max, ControllerParams().as_row(), out)
    np.testing.assert_allclose(out[:, 2:], out[:, :2], rtol=0, atol=1e-11)
    assert (out[:, 2:] != out[:, :2]).any()  # a different build indeed


def test_within_angle_answers_as_the_exact_test_at_the_threshold():
    rng = np.random.default_rng(6)
    tol = math.radians(0.1)
    lo, hi = angle_test_bounds(tol)
    for scale in (1 - 1e-7, 1 - 1e-15, 1.0, 1 + 1e-15, 1 + 1e-7, 0.5, 3.0):
        for _ in range(50):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            ang = tol * scale
            q = np.concatenate([[math.cos(ang / 2)], math.sin(ang / 2) * axis])
            r = rng.normal(size=4)
            r /= np.linalg.norm(r)
            # x = r (x) q: the error to r is q's angle
            x = np.array([r[0] * q[0] - r[1:] @ q[1:], *(r[0] * q[1:] + q[0] * r[1:] + np.cross(r[1:], q[1:]))])
            state = (*x, 0.0, 0.0, 0.0, 0.0, 0.0)
            assert within_angle(state, r, tol, lo, hi) == (_attitude_error(state, r) < tol)


def test_math_lib_is_checked():
    p, geo, x0 = _starts("nominal", 2, seed=0)
    with pytest.raises(ValueError, match=r"math_lib must be one of \('libm', 'simd'\), got 'fast'"):
        run_closed_loop(x0, p.as_row(), np.broadcast_to(geo.c_in[0], (2, 3, 3)), np.zeros((2, 2)),
                        np.tile([1.0, 0, 0, 0], (2, 1)), math_lib="fast")


@pytest.mark.slow
def test_the_bench_compares_the_builds_and_writes_its_summary(tmp_path, capsys):
    import json

    from baselines.montecarlo.bench import main

    main(["--runs", "8", "--compare", "--out", str(tmp_path)])
    summary = json.loads((tmp_path / "bench.json").read_text())
    assert set(summary["loops"]) == {"libm", "simd"} and set(summary["comparison"]) == set(CASES)
    for row in summary["comparison"].values():
        assert row["runs"] == 8 and row["same_convergence"] and row["max_abs_t_f_difference_s"] <= 0.05
    assert summary["libm_floor"]["seconds"] > 0
    text = (tmp_path / "bench.md").read_text()
    assert "--compare" in text and "libm floor of the exact loop" in text and "t_f differs in" in text
    with pytest.raises(SystemExit):
        main(["--runs", "0"])
    assert "--runs must be a positive integer, got 0" in capsys.readouterr().err


@pytest.mark.slow
def test_paper_table1_runs_on_the_opt_in_build_and_says_so(tmp_path):
    from baselines.montecarlo.paper import main

    assert main(["--table1", "--runs", "16", "--quiet", "--math", "simd", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text()
    assert "opt-in `--math simd` build" in report
    assert sorted(p.name for p in (tmp_path / "runs").glob("*.npz"))[0].endswith("_simd.npz")
