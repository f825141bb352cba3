"""The paper-report command: runs, writes its report and per-run results, resumes."""

import numpy as np
import pytest

from baselines.montecarlo.paper import main


def test_paper_command_small(tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["--table1", "--runs", "12", "--out", str(out), "--quiet"]) == 0
    report = (out / "report.md").read_text()
    assert "Table 1" in report and "nominal" in report and "g_max -50%" in report
    for fig in ("fig7_pdf_h0.png", "fig8_pdf_gmax.png", "fig9_tf_vs_error_h0.png", "fig11_worst_nominal.png"):
        assert (out / fig).stat().st_size > 1000
    chunks = sorted((out / "runs").glob("nominal_*.npz"))
    assert chunks
    with np.load(chunks[0]) as f:
        assert f["t_f"].shape == (12,) and np.isfinite(f["t_f"]).all()
    printed = capsys.readouterr().out
    assert "ours / paper" in printed
    # resuming reuses the saved chunks and gives the same table
    table = report.split("## Table 1")[1].split("\n\n")[2]
    assert main(["--table1", "--runs", "12", "--out", str(out), "--quiet", "--resume"]) == 0
    assert (out / "report.md").read_text().split("## Table 1")[1].split("\n\n")[2] == table


@pytest.mark.slow  # end to end, > 10 s cold: the default suite keeps its budget
def test_paper_command_other_sections(tmp_path):
    out = tmp_path / "res"
    assert main(["--rest-to-rest", "--boundary", "--lqr", "--env-periods", "--map-points", "8", "--boundary-runs",
                 "4", "--lqr-runs", "2", "--env-runs", "3", "--t-max", "400", "--out", str(out), "--quiet"]) == 0
    report = (out / "report.md").read_text()
    for title in ("Rest-to-rest", "feasibility boundary", "through the env", "LQR"):
        assert title in report
    assert (out / "fig4_tf_map_spin.png").exists() and (out / "fig2_admissible.png").exists()


def test_paper_command_rejects_bad_arguments(tmp_path, capsys):
    import pytest

    with pytest.raises(SystemExit):
        main(["--table1", "--runs", "0", "--out", str(tmp_path)])
    assert "--runs must be a positive integer" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path)])
