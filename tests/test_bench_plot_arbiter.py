"""bench/plot_arbiter.py draws SR against demonstrations from bench/arbiter_sr.py's rows."""

from __future__ import annotations

import json

from tests.conftest import bench_module


def _row(variant, demos, sr, lo, hi, trials=20):
    return {"variant": variant, "demos": demos, "sr": sr, "sr_wilson95": [lo, hi], "trials": trials}


def test_the_sr_curve_reads_the_demos_rows_in_order_and_leaves_the_ablations_out(tmp_path):
    plot = bench_module("plot_arbiter")
    d = {"suite": "scenarios/arch_stool.yaml",
         "rows": [_row("demos=10", 10, 0.9, 0.7, 0.97), _row("mask off", None, 0.5, 0.3, 0.7),
                  _row("demos=1", 1, 0.2, 0.08, 0.42), _row("demos=5", 5, 0.6, 0.39, 0.78)]}
    assert [p[0] for p in plot.sr_curve(d)] == [1, 5, 10]
    path = tmp_path / "sr.json"
    path.write_text(json.dumps(d))
    out = tmp_path / "plot.png"
    assert plot.main(["--sr", str(path), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
