"""Every reason code of ARCH-BT, in one place.

A reason code says, for a machine, why something did not go as asked: a primitive's failure
(``SkillResult.failure``), a pre- or postcondition that does not hold (``Violation``), an
arbiter or an episode that ends in FAILURE, a poor pose estimate. Codes are the members of
:class:`Reason`; a :class:`enum.StrEnum` member *is* its string (``Reason.JAM == "jam"``,
``f"{Reason.JAM}"`` and ``json.dumps(Reason.JAM)`` give ``jam``), so traces, results and
demonstration files hold the plain code, and readers match on it by value. Two writers refuse
a str subclass: ``yaml.safe_dump`` and h5py attributes; give them ``str(member)`` (the
demonstration writer, ``arch_bt/demo/hdf5.py``, does).

Composite reasons (an arbiter's or an episode's) are written ``"<code>: <message>"``, the code
first (``decision_budget: 20 decisions without success``); readers take the part before the
first ``:`` (see ``arch_bt.demo.schema.failure_code``).

A new code is added here, with its comment, before it is used: :func:`as_reason` (what
``SkillResult.failure`` and ``Violation`` call) refuses any other string, so that a typo fails
where it is written instead of reaching a trace as a code nobody matches.

Known synonyms are kept as they are (traces, results and shipped checkpoints name them):
``slip`` (INSERT) / ``grasp_slip`` (GRASP, the transfer of INSERT); ``prerequisites`` (INSERT) /
``dependencies`` (GRASP, PLACE); ``bad_params`` (a leaf's parameters) / ``invalid_params`` (a
policy's continuous parameters); ``unknown_part`` (INSERT) / ``precondition`` (GRASP, for the
same case).
"""

from __future__ import annotations

import difflib
import enum

from arch_bt.errors import ArchError


class Reason(enum.StrEnum):
    """A reason code. The value is what traces, results and demonstrations hold."""

    # --- preconditions: the primitive cannot start (Violation, stage "preconditions") --------
    #: a parameter, service or part state the primitive needs is not there (e.g. not a Pose)
    PRECONDITION = "precondition"
    #: INSERT: the part is not a movable part of the task
    UNKNOWN_PART = "unknown_part"
    #: the booked state says the gripper does not hold the part the primitive needs in the hand
    NOT_HOLDING = "not_holding"
    #: the gripper already holds a part (GRASP, REORIENT)
    GRIPPER_NOT_EMPTY = "gripper_not_empty"
    #: GRASP/PLACE: parts that must be assembled first are not (synonym of prerequisites)
    DEPENDENCIES = "dependencies"
    #: INSERT: parts that must be assembled first are not (synonym of dependencies)
    PREREQUISITES = "prerequisites"
    #: INSERT: the part is already booked as inserted
    ALREADY_DONE = "already_done"
    #: INSERT: the part's tip is not at the opening, ready to go in
    NOT_AT_PRE_INSERT = "not_at_pre_insert"
    #: INSERT's transfer: the hand holds the part too far off the insertion axis
    SIDE_GRASP = "side_grasp"
    #: GRASP: no usable grasp (none for the part, wider than the gripper, refused by the next step)
    GRASP_POSE = "grasp_pose"
    #: PLACE without a pose: no reachable free spot to put the part down
    NO_PUT_DOWN = "no_put_down"
    #: arbiter: the option failed retry_limit times in a row; try something else first
    RETRY_LIMIT = "retry_limit"
    #: the leaf's parameters could not be built (a bad value or type)
    BAD_PARAMS = "bad_params"

    # --- postconditions: the primitive ran, the result is not what it promised ---------------
    #: MOVE: the TCP ended away from the goal
    NOT_AT_GOAL = "not_at_goal"
    #: PLACE: the part rests away from the place pose (or was never put down)
    PLACE_ERROR = "place_error"
    #: PLACE/INSERT: the fingers still hold the part after opening
    NOT_RELEASED = "not_released"
    #: GRASP/REORIENT: the part is not held (the fingers closed on nothing)
    GRASP_MISSED = "grasp_missed"
    #: GRASP, INSERT's transfer: the part moved in, or slipped out of, the hand
    GRASP_SLIP = "grasp_slip"
    #: REORIENT: the part is still tilted from upright
    NOT_UPRIGHT = "not_upright"
    #: INSERT: the part is not within its tolerances of home
    NOT_INSERTED = "not_inserted"

    # --- execution: the primitive stopped before it was done ---------------------------------
    #: no inverse-kinematics solution for a target (beyond reach)
    NO_IK = "no_ik"
    #: every IK solution, the start or every goal collides; or unexpected contact
    COLLISION = "collision"
    #: the motion planner found no (valid, timeable) path
    NO_PLAN = "no_plan"
    #: the joints left the reference trajectory
    TRACKING_ERROR = "tracking_error"
    #: PLACE: the part was booked as held but is not in the hand
    NOT_IN_HAND = "not_in_hand"
    #: INSERT: the contact force stayed above the jam limit
    JAM = "jam"
    #: INSERT: the fingers closed during the insertion (the part slipped; synonym of grasp_slip)
    SLIP = "slip"
    #: INSERT: home, but the part came out after the release
    PULLED_OUT = "pulled_out"
    #: INSPECT: from a clear view the camera saw a part booked home off its joint, look after
    #: look; its booking is withdrawn
    CONTRADICTED = "contradicted"
    #: the primitive (or a timeout node's child) ran out of time or control steps
    TIMEOUT = "timeout"
    #: the skill returned something other than a SkillResult
    BAD_SKILL_RESULT = "bad_skill_result"
    #: the skill raised an exception (a bug, caught by the leaf)
    SKILL_ERROR = "skill_error"
    #: a parent halted the running primitive
    HALTED = "halted"

    # --- the arbiter (its FAILURE feedback "<code>: <message>") ------------------------------
    #: max_decisions decisions in one activation without success
    DECISION_BUDGET = "decision_budget"
    #: more than max_failures failed children in one activation
    TOO_MANY_FAILURES = "too_many_failures"
    #: no policy is bound to the arbiter's slot
    NO_POLICY = "no_policy"
    #: the policy chose nothing (its own reason follows)
    POLICY_GAVE_UP = "policy_gave_up"
    #: the policy raised; counted as giving up
    POLICY_ERROR = "policy_error"
    #: the keyboard operator quit (or input ended); the keyboard policy gives up
    OPERATOR_QUIT = "operator_quit"
    #: the policy chose no offered option, or bound an argument outside its domain
    INVALID_DECISION = "invalid_decision"
    #: the policy's continuous parameters do not fit the primitive's Params
    INVALID_PARAMS = "invalid_params"

    # --- other nodes (their FAILURE feedback "<code>: <message>") ----------------------------
    #: for_each: parts are left whose prerequisites were never assembled
    BLOCKED = "blocked"
    #: for_each: the children of these parts failed; arbiter: a child failed without a reason
    FAILED = "failed"

    # --- the episode (EpisodeResult.reason, a trial's failure reasons) -----------------------
    #: the tree was still running after the horizon's ticks
    HORIZON = "horizon"
    #: an unexpected exception in the engine loop
    ENGINE_ERROR = "engine_error"
    #: suite scorer: booked done, but a part is truly out of tolerance
    NOT_ASSEMBLED = "not_assembled"

    # --- demonstrations (outcome_reason of a decision step) ----------------------------------
    #: the demonstrator's policy chose nothing at this decision
    GAVE_UP = "gave_up"

    # --- perception: why a pose estimate is poor (PoseEstimate.reasons) ----------------------
    #: the part's mask is empty
    NOT_VISIBLE = "not_visible"
    #: too few points of the part to register
    TOO_FEW_POINTS = "too_few_points"
    #: too few of the model's points find the observed cloud
    LOW_FITNESS = "low_fitness"
    #: the fit's residual distance is too large
    HIGH_RESIDUAL = "high_residual"
    #: the posed model contradicts the image
    INCONSISTENT_VIEW = "inconsistent_view"
    #: a clearly different pose explains the view about as well
    AMBIGUOUS = "ambiguous"


class UnknownReasonError(ArchError, ValueError):
    """A reason code that is not a member of :class:`Reason`."""


def as_reason(value: Reason | str) -> Reason:
    """``value`` as a :class:`Reason` member; refuses a string that is not a code."""
    if isinstance(value, Reason):
        return value
    try:
        return Reason(value)
    except ValueError:
        close = difflib.get_close_matches(str(value), [r.value for r in Reason], n=3)
        hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
        raise UnknownReasonError(
            f"unknown reason code {value!r}: reason codes are the members of "
            f"arch_bt.reasons.Reason (add a new one there, with its meaning){hint}") from None


__all__ = ["Reason", "UnknownReasonError", "as_reason"]
