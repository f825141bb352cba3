"""The speed benchmark's options (not its figures: speed targets live in the bench, not in tests)."""

import json

import numba
import pytest

from ssap_env.tools.bench import fp64_peak, main


def _ratios(line: str, rounds: int) -> list[float]:
    return [float(r) for r in line.split(f"{rounds} rounds:")[1].split("(median")[0].split()]


def test_scaling_rounds_print_one_ratio_per_round_beside_the_fp_peaks(capsys, tmp_path):
    main(["--sizes", "64", "--scaling-rounds", "2", "--out", str(tmp_path)])
    env_line, peak_line = capsys.readouterr().out.strip().splitlines()[-3:-1]
    assert "vector env, 64 envs, period 0.1 s" in env_line and "FP peak kernel" in peak_line
    for line in (env_line, peak_line):
        ratios = _ratios(line, 2)
        assert len(ratios) == 2 and all(r > 0 for r in ratios)
    summary = json.loads((tmp_path / "scaling.json").read_text())
    row = summary["rounds"][0]
    assert row["num_envs"] == 64 and len(row["ratios"]) == 2 and len(row["fp_peak_ratios"]) == 2
    assert "FP peak kernel" in (tmp_path / "scaling.md").read_text()


def test_fp64_peak_counts_every_core_it_uses():
    one = fp64_peak(0.05)
    cores = numba.config.NUMBA_NUM_THREADS
    together = fp64_peak(0.05, threads=cores)
    assert one > 0.5  # GFLOP/s: any x86-64 or arm64 core of the last decade does several
    # each core's chains are counted: a second core cannot make the total smaller than one core's
    # by more than timing noise, nor more than each core at one core's best
    assert 0.5 * one < together < 1.5 * cores * one


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_fp64_peak_rejects_a_bad_thread_count(bad):
    with pytest.raises(ValueError, match="threads must be a positive integer"):
        fp64_peak(0.01, threads=bad)


def test_scaling_rounds_must_not_be_negative(capsys):
    with pytest.raises(SystemExit):
        main(["--scaling-rounds", "-1"])
    assert "--scaling-rounds must be a non-negative integer, got -1" in capsys.readouterr().err


def test_load_checks_reject_bad_counts(capsys):
    from ssap_env.tools import bench
    from training import fps_load

    with pytest.raises(SystemExit):
        bench.main(["--load-rounds", "-1"])
    assert "--load-rounds must be a non-negative integer" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        fps_load.main(["--rounds", "0"])
    assert "--rounds must be a positive integer" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        fps_load.main(["--timesteps", "100"])
    assert "at least one PPO update" in capsys.readouterr().err
