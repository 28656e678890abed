"""docs/experiments/table1.py: the paper's Table 1 measured, in its fast mode."""

from __future__ import annotations

import math
from pathlib import Path

from test_studies import _load_path


def test_table1_fast_mode_measures_every_row(tmp_path: Path, capsys) -> None:
    """Seven rows (Table 1's five columns, sensor noise, sensor delay), a finite measured cell per controller;
    on the ideal absorber EPPC is at the reference (1.00) and the passive orifice far above it; a stuck or
    weakened valve costs EPPC more than the ideal absorber does."""
    t1 = _load_path("table1")
    names = t1.default_controllers()
    assert "eppc" in names and "hpc-analog" in names
    assert not any(n.startswith("oracle") for n in names)
    table = t1.measure(["eppc", "passive"], episodes=2, fast=True)
    assert [r["row"] for r in table] == [r[0] for r in t1.rows()] and len(table) == 7
    cells = {r["row"]: r["cells"] for r in table}
    for row in cells.values():
        for mean, bottoms, n in row.values():
            assert math.isfinite(mean) and mean > 0.9 and 0 <= bottoms <= n == 2
    excitation = cells["unknown excitation (M, v0)"]
    assert abs(excitation["eppc"][0] - 1.0) < 0.02 and excitation["passive"][0] > 1.3
    assert cells["actuator fault"]["eppc"][0] > excitation["eppc"][0] + 0.05
    out = tmp_path / "t1.md"
    assert t1.main(["--fast", "--controllers", "eppc", "--episodes", "1", "--out", str(out)]) == 0
    md = out.read_text()
    assert md.count("\n| ") == 8 and "| actuator fault |" in md and "Fast mode" in md
    assert "| Table 1 column | sweep | eppc |" in capsys.readouterr().out
