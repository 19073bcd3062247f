"""`policies experiments` end to end on a small non-paper world: every figure, the report, the claims."""

from __future__ import annotations

import json
from pathlib import Path

from policies.cli import main
from policies.study.claims import claims
from policies.world.scenario import load


def test_experiments_write_figures_report_and_claims(tmp_path, capsys, tiny):
    # tiny with γ = 0.8 and K = 6: no reason may speak of paper's (or tiny's) numbers.
    world = tmp_path / "small.toml"
    world.write_text(Path(tiny.source).read_text().replace("gamma = 0.9", "gamma = 0.8")
                     .replace("nodes_per_cell = 8", "nodes_per_cell = 6"))
    out = tmp_path / "exp"
    code = main(["experiments", "--out", str(out), "--scenario", str(world), "--seeds", "1",
                 "--steps", "1500", "--z", "3", "12", "--curve-every", "500"])
    assert code == 0
    for name in ("fig2_learning_curves", "fig3_battery_flight", "fig4a_gain", "fig4b_throughput",
                 "fig4c_energy"):
        png = (out / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    results = json.loads((out / "results.json").read_text())
    assert results["curve_z"] == "12"  # the z nearest the paper's 10
    for row in results["by_z"].values():
        best = row["optimum_average"]["gain"]
        for name in ("d3ql", "d3ql-average", "qlearning", "fixed0", "fixed1", "optimum_discounted"):
            assert row[name]["gain"] <= best + 1e-9
    flight = results["flight"]
    assert flight[0]["energy"] == 12 and flight[-1]["energy"] == 0
    # The claims are the claims logic applied to the run's own results (tested against hand-made
    # results in test_claims.py), and they speak of this world.
    assert results["claims"] == claims(results, load(world))
    text = json.dumps(results["claims"], ensure_ascii=False)
    assert "γ = 0.8" in text and "K = 6 nodes per cell" in text and "γ = 0.9" not in text
    report = (out / "report.md").read_text()
    assert "| claim | measured | threshold | verdict | reason |" in report
    for c in results["claims"]:
        assert f"| {c['threshold']} | **{c['verdict']}** |" in report
    assert f"--scenario {world} --seeds 1 --steps 1500 --z 3 12 --curve-every 500" in report
    assert "report:" in capsys.readouterr().out

    # --rejudge: the claims of the run in --out, judged again from its results.json without training.
    # Make the fastest fixed speed the best at the shortest z by hand: that verdict flips, and the
    # report says so.
    top = max(int(k[len("fixed"):]) for k in results["by_z"]["3"] if k.startswith("fixed"))
    results["by_z"]["3"][f"fixed{top}"]["gain"] = results["by_z"]["3"]["fixed0"]["gain"] + 1.0
    (out / "results.json").write_text(json.dumps(results))
    assert main(["experiments", "--out", str(out), "--scenario", str(world), "--rejudge"]) == 0
    rejudged = json.loads((out / "results.json").read_text())
    fastest = [c for c in rejudged["claims"] if c["claim"].startswith("the fastest fixed speed")]
    assert [c["verdict"] for c in fastest] == ["holds"]
    assert f"| {fastest[0]['threshold']} | **holds** |" in (out / "report.md").read_text()
    assert main(["experiments", "--out", str(tmp_path / "nothing"), "--rejudge"]) == 2
