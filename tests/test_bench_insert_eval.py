"""The INSERT benchmark's paired comparison of learned and scripted on the same seeds."""

from __future__ import annotations

import pytest

from tests.conftest import bench_module

insert_eval = bench_module("insert_eval")


def test_mcnemar_exact_p_values():
    assert insert_eval.mcnemar_p(0, 0) == 1.0
    assert insert_eval.mcnemar_p(3, 3) == 1.0
    assert insert_eval.mcnemar_p(6, 0) == pytest.approx(2 / 64)  # six discordant pairs, all one way
    assert insert_eval.mcnemar_p(5, 1) == pytest.approx(2 * 7 / 64)


def row(case, noise, clearance, learned, scripted):
    def res(outcomes):
        return {"rate": sum(outcomes) / len(outcomes), "outcomes": outcomes}
    return {"case": case, "noise_mm": noise, "clearance_mm": clearance,
            "results": {"learned": res(learned), "scripted": res(scripted)}}


def test_the_paired_table_covers_cells_whose_goal_error_exceeds_the_clearance_only():
    rows = [row("fmb/hexagon", 0.0, 1.5, [1] * 10, [1] * 10),
            row("fmb/hexagon", 4.0, 1.5, [1] * 8 + [0, 1], [0] * 7 + [1, 1, 0]),
            row("fmb/star", 2.0, 1.5, [1, 0, 1, 1], [1, 1, 0, 1])]
    lines = insert_eval.paired_lines(rows)
    table = [ln for ln in lines if ln.startswith("| fmb")]
    assert [ln.split(" | ")[0] for ln in table] == ["| fmb/hexagon", "| fmb/star"]
    assert table[0].endswith("| 8 | 1 | 0.039 | learned better |")
    assert table[1].endswith("| 1 | 1 | 1.000 | no significant difference |")
