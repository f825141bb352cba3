"""The speed benchmark's options (not its figures: speed targets live in the bench, not in tests)."""

import pytest

from ssap_env.bench import main


def test_scaling_rounds_print_one_ratio_per_round(capsys):
    main(["--sizes", "64", "--scaling-rounds", "2"])
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert "vector env, 64 envs, period 0.1 s" in line and "2 rounds:" in line
    ratios = line.split("2 rounds:")[1].split("(median")[0].split()
    assert len(ratios) == 2 and all(float(r) > 0 for r in ratios)


def test_scaling_rounds_must_not_be_negative(capsys):
    with pytest.raises(SystemExit):
        main(["--scaling-rounds", "-1"])
    assert "--scaling-rounds must be a non-negative integer, got -1" in capsys.readouterr().err
