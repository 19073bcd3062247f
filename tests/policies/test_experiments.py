"""`policies experiments` end to end on tiny with a tiny budget: every figure, the report, the claims."""

from __future__ import annotations

import json

from policies.cli import main


def test_experiments_write_figures_report_and_claims(tmp_path, capsys):
    out = tmp_path / "exp"
    code = main(["experiments", "--out", str(out), "--scenario", "tiny", "--seeds", "1", "--steps", "1500",
                 "--z", "3", "10", "--curve-every", "500"])
    assert code == 0
    for name in ("fig2_learning_curves", "fig3_battery_flight", "fig4a_gain", "fig4b_throughput",
                 "fig4c_energy"):
        png = (out / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    results = json.loads((out / "results.json").read_text())
    for row in results["by_z"].values():
        best = row["optimum_average"]["gain"]
        for name in ("d3ql", "d3ql-average", "qlearning", "fixed0", "fixed1", "optimum_discounted"):
            assert row[name]["gain"] <= best + 1e-9
    flight = results["flight"]
    assert flight[0]["energy"] == 12 and flight[-1]["energy"] == 0
    report = (out / "report.md").read_text()
    assert "| claim | measured | verdict | reason |" in report
    assert len(results["claims"]) == 4
    assert all(c["verdict"] in ("holds", "does not hold") for c in results["claims"])
    assert "report:" in capsys.readouterr().out
