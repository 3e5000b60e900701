"""INSERT picks its policy by joint kind: the held part's CAD kind selects a policy trained on
that kind of joint (a foot's socket pushed over a leg), every other part gets the default."""

from __future__ import annotations

import numpy as np
import pytest

from arch_bt.tasks import load_task
from skills.insert.scripted import ScriptedInsert
from skills.insert.skill import InsertSkill


class _Named:
    residual = False

    def __init__(self, name: str):
        self.name = name

    def act(self, obs):
        return np.zeros(6)


def test_a_part_of_a_routed_cad_kind_gets_that_kinds_policy():
    task = load_task("tasks/beam.yaml")
    default, socket = _Named("default"), _Named("socket")
    skill = InsertSkill(strategy=default, by_cad_kind={"beam_foot": socket})
    assert skill.strategy_for(task, "foot_1") is socket
    assert skill.strategy_for(task, "leg_1") is default


def test_without_routes_every_part_gets_the_one_strategy():
    task = load_task("tasks/stool.yaml")
    scripted = ScriptedInsert()
    skill = InsertSkill(strategy=scripted)
    assert {skill.strategy_for(task, p) is scripted for p in ("leg_1", "foot_1")} == {True}


def test_an_unknown_cad_kind_in_the_routes_is_named():
    with pytest.raises(ValueError, match="beam_fot.*known:.*beam_foot"):
        InsertSkill(strategy=_Named("d"), by_cad_kind={"beam_fot": _Named("s")})


def test_a_routed_checkpoint_that_is_missing_names_the_file(tmp_path):
    from skills.insert.policy import PolicyLoadError

    with pytest.raises(PolicyLoadError, match="nowhere.zip"):
        InsertSkill(strategy=_Named("d"), by_cad_kind={"beam_foot": tmp_path / "nowhere.zip"})


def test_every_shipped_route_loads_and_has_a_sidecar_that_says_how_it_was_trained():
    import json

    from skills.insert.policy import InsertPolicy
    from skills.library import LEARNED_BY_CAD_KIND

    assert LEARNED_BY_CAD_KIND, "the library routes at least the Beam feet"
    for kind, path in LEARNED_BY_CAD_KIND.items():
        policy = InsertPolicy.load(path)
        assert policy.residual and policy.controller is not None, kind
        side = json.loads(path.with_suffix(".json").read_text())
        assert side["command"].startswith("python -m skills.insert.train") and "seed" in side, kind
