"""The skill contract: failures are values, halting runs the skill's clean-up, names are explicit."""

from dataclasses import dataclass

import pytest

from arch_bt.reasons import Reason
from arch_bt.skill import (Outcome, SkillRegistry, SkillRegistryError, SkillResult, Violation,
                           run_to_completion)


class FakeBackend:
    def __init__(self):
        self.steps = 0

    def step(self, n=1):
        self.steps += n


class Count:
    name = "COUNT"

    @dataclass(frozen=True)
    class Params:
        n: int

    def __init__(self):
        self.stopped = False

    def preconditions(self, ctx, params):
        return [] if params.n >= 0 else [Violation(Reason.PRECONDITION, "n must be >= 0")]

    def execute(self, ctx, params):
        try:
            for _ in range(params.n):
                yield
            return SkillResult.success(steps=params.n)
        finally:
            self.stopped = True  # "stop the arm"

    def postconditions(self, ctx, params):
        return []


def test_run_to_completion_steps_once_per_yield_and_returns_the_result():
    be, skill = FakeBackend(), Count()
    res = run_to_completion(skill.execute(None, Count.Params(5)), be)
    assert res.ok and res.details["steps"] == 5 and be.steps == 5 and skill.stopped


def test_a_skill_over_its_step_budget_is_halted_and_reported_as_timeout():
    be, skill = FakeBackend(), Count()
    res = run_to_completion(skill.execute(None, Count.Params(100)), be, max_steps=10)
    assert res.outcome is Outcome.FAILURE and res.reason == "timeout"
    assert skill.stopped  # halting ran the clean-up


def test_violations_become_a_failure_with_the_first_reason():
    res = SkillResult.from_violations([Violation(Reason.NOT_HOLDING, "first"),
                                       Violation(Reason.PREREQUISITES, "second")])
    assert res.reason is Reason.NOT_HOLDING and "first; second" == res.message
    assert res.details["violations"] == ("not_holding", "prerequisites")
    with pytest.raises(ValueError):
        SkillResult.failure("", "no reason")


def test_registry_rejects_duplicates_and_names_the_known_skills():
    reg = SkillRegistry()
    reg.register(Count())
    with pytest.raises(SkillRegistryError, match="already registered"):
        reg.register(Count())
    with pytest.raises(SkillRegistryError, match="unknown skill 'GRASP'; registered: COUNT"):
        reg.get("GRASP")


def test_registry_refuses_a_skill_that_does_not_implement_the_protocol():
    class NoPost:
        name = "HALF"
        Params = Count.Params

        def preconditions(self, ctx, params):
            return []

        def execute(self, ctx, params):
            yield

    with pytest.raises(SkillRegistryError, match="'HALF' lacks postconditions"):
        SkillRegistry().register(NoPost())
