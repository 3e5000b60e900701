"""Reason codes are one enum (arch_bt/reasons.py): a typo in a code fails where it is written,
every code the code base emits is a member, and a member is written exactly as the plain code
was (traces, results, demonstration files)."""

from __future__ import annotations

import ast
import io
import json
import re
from collections import Counter
from pathlib import Path

import pytest

from arch_bt.demo.schema import FAILURE_CODES, failure_code
from arch_bt.engine.trace import TraceWriter
from arch_bt.errors import ArchError
from arch_bt.reasons import Reason, UnknownReasonError, as_reason
from arch_bt.skill import Outcome, SkillResult, Violation
from tests.conftest import REPO

CODES = {r.value for r in Reason}
#: the packages whose code emits reasons
SOURCE_ROOTS = ("arch_bt", "skills", "perception", "arch_dit")


# --- the contract ---------------------------------------------------------------------------
@pytest.mark.parametrize("make", [
    lambda code: SkillResult.failure(code, "a typo"),
    lambda code: Violation(code, "a typo"),
    lambda code: as_reason(code),
], ids=["SkillResult.failure", "Violation", "as_reason"])
def test_an_unknown_reason_is_refused_naming_it_the_enum_and_the_nearest_codes(make):
    with pytest.raises(UnknownReasonError) as err:
        make("grasp_slipp")
    msg = str(err.value)
    assert "'grasp_slipp'" in msg and "arch_bt.reasons.Reason" in msg
    assert "did you mean 'grasp_slip'" in msg
    assert isinstance(err.value, ValueError) and isinstance(err.value, ArchError)


def test_a_code_far_from_every_known_one_is_refused_without_a_guess():
    with pytest.raises(UnknownReasonError, match=r"unknown reason code 'zzz'.*Reason.*\(add") as e:
        Violation("zzz", "")
    assert "did you mean" not in str(e.value)


@pytest.mark.parametrize("reason", list(Reason), ids=lambda r: r.value)
def test_a_known_code_string_is_converted_to_its_member(reason):
    assert SkillResult.failure(reason.value, "m").reason is reason
    assert Violation(reason.value, "m").reason is reason
    assert SkillResult.failure(reason, "m").reason is reason


def test_a_failure_needs_a_reason_and_a_success_has_none():
    with pytest.raises(ValueError, match="needs a reason code"):
        SkillResult.failure("", "no reason")
    with pytest.raises(ValueError, match="needs a reason code"):
        SkillResult(Outcome.FAILURE)
    with pytest.raises(ValueError, match="a success has no reason code"):
        SkillResult(Outcome.SUCCESS, Reason.JAM)
    assert SkillResult.success().reason == ""


def test_violations_keep_their_members_in_the_failure_they_make():
    res = SkillResult.from_violations([Violation("not_holding", "a"),
                                       Violation(Reason.PREREQUISITES, "b")])
    assert res.reason is Reason.NOT_HOLDING
    assert res.details["violations"] == (Reason.NOT_HOLDING, Reason.PREREQUISITES)


# --- a member is its string -------------------------------------------------------------------
@pytest.mark.parametrize("reason", list(Reason), ids=lambda r: r.value)
def test_a_reason_is_its_string_and_round_trips_through_json(reason):
    code = reason.value
    assert reason == code and hash(reason) == hash(code) and code in {reason}
    assert str(reason) == f"{reason}" == code and type(str(reason)) is str
    assert json.dumps(reason) == json.dumps(code)
    assert json.dumps({reason: [reason]}, indent=1) == json.dumps({code: [code]}, indent=1)
    assert Reason(json.loads(json.dumps(reason))) is reason
    assert f"{reason}: 3 decisions" == f"{code}: 3 decisions"


def test_names_and_values_are_one_snake_case_code_each():
    assert len(Reason.__members__) == len(CODES)  # no aliases: one name per code
    for name, r in Reason.__members__.items():
        assert re.fullmatch(r"[a-z][a-z_]*[a-z]", r.value) and name == r.value.upper()


def test_every_member_is_documented_by_a_comment_in_the_module():
    src = (REPO / "arch_bt" / "reasons.py").read_text().splitlines()
    for r in Reason:
        i = next(k for k, line in enumerate(src) if line.strip().startswith(f"{r.name} = "))
        assert src[i - 1].strip().startswith("#: ") and len(src[i - 1].strip()) > 10, r.name


def test_a_trace_line_with_members_is_byte_for_byte_the_line_with_plain_codes():
    def line(reason, violations):
        buf = io.StringIO()
        TraceWriter(buf).write({"type": "primitive_end", "reason": reason, "message": "m",
                                "details": {"violations": violations},
                                "options": [{"violations": violations}]})
        return buf.getvalue()

    members = (Reason.NOT_HOLDING, Reason.PREREQUISITES)
    assert line(Reason.JAM, members) == line("jam", [m.value for m in members])


def test_demonstration_strings_with_members_are_stored_as_plain_codes(tmp_path):
    """The writer's string datasets and attributes (h5py itself refuses a str subclass as an
    attribute)."""
    h5py = pytest.importorskip("h5py")
    from arch_bt.demo.hdf5 import _attr, _str_array

    with h5py.File(tmp_path / "d.hdf5", "w") as f:
        f.create_dataset("members", data=_str_array(["", Reason.GAVE_UP, f"{Reason.JAM}: x"]))
        f.create_dataset("plain", data=_str_array(["", "gave_up", "jam: x"]))
        f.attrs["member"] = _attr(Reason.NOT_ASSEMBLED, (str, int, float))
        f.attrs["plain"] = _attr("not_assembled", (str, int, float))
        f.attrs["nested"] = _attr({"reasons": [Reason.JAM]}, (str, int, float))
    with h5py.File(tmp_path / "d.hdf5") as f:
        assert f["members"].dtype == f["plain"].dtype
        assert list(f["members"][()]) == list(f["plain"][()]) == [b"", b"gave_up", b"jam: x"]
        assert f.attrs["member"] == f.attrs["plain"] == "not_assembled"
        assert type(f.attrs["member"]) is type(f.attrs["plain"])
        assert f.attrs["nested"] == '{"reasons": ["jam"]}'


# --- the learned arbiter's failure vocabulary ------------------------------------------------
#: FAILURE_CODES entries that are not a Reason: ``preconditions`` (plural) is emitted nowhere,
#: the primitives' code is ``precondition`` (which the features map to "other"); the entry
#: stays, for the shipped checkpoints index the tuple
LEGACY_FAILURE_CODES = {"preconditions"}


def test_failure_codes_of_the_learned_arbiter_keep_their_order_and_content():
    # shipped checkpoints index this tuple: it must not change
    assert FAILURE_CODES == (
        "", "grasp_slip", "slip", "grasp_missed", "collision", "no_ik", "no_plan",
        "tracking_error", "timeout", "jam", "not_in_hand", "not_holding", "place_error",
        "preconditions", "bad_params", "skill_error", "other")


def test_every_failure_code_but_the_empty_the_other_and_the_legacy_ones_is_a_reason():
    named = [c for c in FAILURE_CODES if c not in ("", "other")]
    assert {c for c in named if c not in CODES} == LEGACY_FAILURE_CODES
    for c in named:
        if c in CODES:
            assert failure_code(f"{Reason(c)}: a message") == FAILURE_CODES.index(c)
    assert failure_code(f"{Reason.PRECONDITION}: x") == FAILURE_CODES.index("other")


# --- every code emitted is a member: the source tree ------------------------------------------
def _modules(roots=SOURCE_ROOTS):
    for root in roots:
        for path in sorted((REPO / root).rglob("*.py")):
            yield path, ast.parse(path.read_text(), str(path))


def _where(path: Path, node: ast.AST) -> str:
    return f"{path.relative_to(REPO)}:{node.lineno}"


def _strings(node: ast.AST):
    """The string constants an expression can evaluate to (through ``a if c else b``, ``or``)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        yield node
    elif isinstance(node, ast.IfExp):
        yield from _strings(node.body)
        yield from _strings(node.orelse)
    elif isinstance(node, ast.BoolOp):
        for v in node.values:
            yield from _strings(v)


def _name(func: ast.AST) -> str:
    return func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")


#: call -> index of its reason argument (``reason=`` counts too)
REASON_ARG = {"failure": 0, "Violation": 0, "IKAnswer": 1, "PlanResult": 2, "_finish": 2}


def test_no_reason_argument_is_a_string_literal():
    found = []
    for path, tree in _modules():
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call) or _name(node.func) not in REASON_ARG:
                continue
            k = REASON_ARG[_name(node.func)]
            args = node.args[k:k + 1] + [kw.value for kw in node.keywords if kw.arg == "reason"]
            found += [f"{_where(path, s)}: {s.value!r}" for a in args for s in _strings(a)
                      if s.value]
    assert not found, "use Reason members, not string literals:\n" + "\n".join(found)


def test_no_reason_is_assigned_or_compared_as_a_code_literal():
    """Where no constructor checks the code (an assignment, a keyword of an event, a match),
    a literal that looks like a code must be the member."""
    looks_like_code = re.compile(r"[a-z][a-z_]*[a-z]")
    found = []

    def check(path, value):
        found.extend(f"{_where(path, s)}: {s.value!r}" for s in _strings(value)
                     if looks_like_code.fullmatch(s.value))

    for path, tree in _modules():
        for node in ast.walk(tree):
            if isinstance(node, ast.Assign):
                if any(_name(t).endswith("reason") for t in node.targets):
                    check(path, node.value)
            elif isinstance(node, ast.Call):
                for kw in node.keywords:
                    if kw.arg and kw.arg.endswith("reason"):
                        check(path, kw.value)
            elif isinstance(node, ast.Compare):
                sides = [node.left, *node.comparators]
                if any(_name(s).endswith("reason") for s in sides):
                    for s in sides:
                        check(path, s)
    assert not found, "use Reason members, not string literals:\n" + "\n".join(found)


def test_composite_reasons_start_with_a_member_not_a_literal_code():
    """``"decision_budget: ..."`` is written ``f"{Reason.DECISION_BUDGET}: ..."``."""
    prefix = re.compile(r"([a-z][a-z_]*[a-z]): ")
    found = []
    for path, tree in _modules():
        for node in ast.walk(tree):
            first = node.values[0] if isinstance(node, ast.JoinedStr) and node.values else node
            if isinstance(first, ast.Constant) and isinstance(first.value, str):
                m = prefix.match(first.value)
                if m and m.group(1) in CODES:
                    found.append(f"{_where(path, node)}: {first.value[:40]!r}")
    assert not found, "start composite reasons with {Reason.X}:\n" + "\n".join(found)


def test_every_reason_member_named_in_the_code_and_the_tests_exists():
    unknown = []
    for path, tree in _modules(SOURCE_ROOTS + ("tests", "bench", "scripts")):
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                    and node.value.id == "Reason" and not node.attr.startswith("_") \
                    and node.attr not in Reason.__members__:
                unknown.append(f"{_where(path, node)}: Reason.{node.attr}")
    assert not unknown, "\n".join(unknown)


# --- every code emitted is a member: what was recorded ----------------------------------------
def test_every_primitive_failure_code_in_the_committed_results_is_a_reason():
    """The suites' "failures" tables (``PRIMITIVE:reason`` -> count) in results/."""
    codes: Counter[str] = Counter()

    def walk(o):
        if isinstance(o, dict):
            for k, v in o.items():
                if k == "failures" and isinstance(v, dict):
                    codes.update(key.split(":", 1)[1] for key in v
                                 if re.fullmatch(r"[A-Z_]+:.+", key))
                walk(v)
        elif isinstance(o, list):
            for x in o:
                walk(x)

    for path in sorted((REPO / "results").rglob("*.json")):
        walk(json.loads(path.read_text()))
    assert codes, "no failure tables found in results/"
    assert set(codes) - CODES == set()


def test_every_decision_outcome_code_in_the_shipped_demonstrations_is_a_reason():
    """``outcome_reason`` of data/*.hdf5: a primitive's ``code: message``, ``gave_up``, or the
    arbiter's record of a halted child (a message, no code)."""
    h5py = pytest.importorskip("h5py")
    files = sorted((REPO / "data").glob("*.hdf5"))
    if not files:
        pytest.skip("no shipped demonstrations")
    codes: Counter[str] = Counter()
    for path in files:
        with h5py.File(path) as f:
            for demo in f["data"].values():
                codes.update(s.decode().split(":", 1)[0] for s in demo["outcome_reason"][()])
    assert set(codes) - CODES - {"", "halted by a parent"} == set()
