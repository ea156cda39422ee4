"""Paper B's calibration-sensitivity study: a tiny grid, and the docs table is the
rendering of the stored results (regenerate with examples/paper_b_sensitivity.py)."""

from __future__ import annotations

import json
from pathlib import Path

from cooplift_studies import paper_b_sensitivity as sens

ROOT = Path(__file__).resolve().parents[2]


def test_tiny_grid_runs_every_point_and_renders(tmp_path):
    data = sens.run_grid(sens.TINY)
    g = sens.TINY
    n = len(g["laws"]) * len(g["inertia_scales"]) * len(g["rates_hz"]) * len(g["exponents"])
    assert len(data["rows"]) == n
    assert [p["case"] for p in data["plants"]] == [
        "cooperative, load sharing",
        "cooperative, closed chain",
        "separate arms",
    ]
    # the inertia axis reaches the SPEC bars and the calibrated values
    from cooplift.scenarios import load_scenario

    sc = load_scenario("paper-b-cooperative")
    lo = sens._case(sc, "sdre", 0.0, 1000, 1, 0.02)
    hi = sens._case(sc, "sdre", 1.0, 1000, 1, 0.02)
    assert lo.left_arm.inertias[0] == sc.left_arm.masses[0] * sc.left_arm.lengths[0] ** 2 / 12
    assert hi.left_arm.inertias == sc.left_arm.inertias
    text = sens.render_tables(data)
    assert text.count("\n| robust_sdre |") == 2
    docs = tmp_path / "doc.md"
    docs.write_text(f"a\n{sens.BEGIN}\nold\n{sens.END}\nb\n")
    sens.write_docs(data, docs, tmp_path / "d.json", tmp_path / "f.png")
    assert sens.render_tables(data) in docs.read_text() and "old" not in docs.read_text()
    assert (tmp_path / "f.png").stat().st_size > 0


def test_docs_table_is_the_stored_results():
    data = json.loads((ROOT / "docs" / "data" / "paper_b_sensitivity.json").read_text())
    text = (ROOT / "docs" / "paper_b.md").read_text()
    block = text[text.index(sens.BEGIN) + len(sens.BEGIN) : text.index(sens.END)]
    assert block.strip() == sens.render_tables(data).strip()
    assert data["grid"]["rates_hz"] == sens.GRID["rates_hz"]
