"""One FollowReference plan as the controlling side sees it.

`FollowRefSession` holds the plan's bookkeeping and decides its transitions from what the
vehicle sends back (FollowRefState, PlanControl replies, PlanControlState); `VehicleLink`
(`auvsampler.imc.vehicle_link`) does the sending and receiving.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import imcpy

from auvsampler.imc.messages import build_follow_reference_start

_PCS = imcpy.PlanControlState.StateEnum
_PC = imcpy.PlanControl
_FRS = imcpy.FollowRefState.StateEnum


class SessionPhase(enum.Enum):
    """Life of a FollowReference plan as seen by the controlling side."""

    IDLE = "idle"
    STARTING = "starting"
    """PlanControl START sent, no FollowRefState for us yet (START is re-sent)."""
    FOLLOWING = "following"
    """The maneuver is ours: References are accepted."""
    FINISHING = "finishing"
    """MANDONE or STOP sent, waiting for the plan to end."""
    ENDED = "ended"


@dataclass
class FollowRefSession:
    """Bookkeeping of one FollowReference plan."""

    plan_id: str
    timeout_s: float
    loiter_radius_m: float
    altitude_interval_m: float
    request_id: int
    phase: SessionPhase = SessionPhase.STARTING
    start_attempts: int = 0
    t_start_sent: float = 0.0
    last_reference: imcpy.Reference | None = None
    t_reference_sent: float = 0.0
    references_sent: int = 0
    timed_out: bool = False
    stop_requested: bool = False
    outcome: str = ""
    """success, failure, timeout, stopped, rejected or lost once ENDED."""
    info: str = ""
    replies: list[str] = field(default_factory=list)

    def start_request(self, control_src: int, control_ent: int) -> imcpy.PlanControl:
        """The PlanControl START of this plan (current `request_id`), controlled by
        control_src/control_ent."""
        return build_follow_reference_start(self.plan_id, control_src, control_ent,
                                            self.timeout_s, self.loiter_radius_m,
                                            self.altitude_interval_m, self.request_id)

    def on_follow_ref_state(self, msg: imcpy.FollowRefState) -> bool:
        """Take a FollowRefState naming our control; True when it made the plan active."""
        if self.phase is SessionPhase.ENDED:
            return False
        activated = self.phase is SessionPhase.STARTING
        if activated:
            self.phase = SessionPhase.FOLLOWING
        if msg.state == _FRS.TIMEOUT:
            self.timed_out = True
        return activated

    def on_reply(self, msg: imcpy.PlanControl) -> bool:
        """Take a PlanControl reply addressed to us; True when it rejects our START."""
        if self.phase is SessionPhase.ENDED:
            return False
        self.replies.append(msg.info)
        if msg.type == _PC.TypeEnum.FAILURE:
            self.info = msg.info
            return (self.phase is SessionPhase.STARTING and msg.request_id == self.request_id
                    and msg.op == _PC.OperationEnum.START)
        if msg.type == _PC.TypeEnum.SUCCESS and self.phase is SessionPhase.FINISHING:
            self.info = msg.info
        return False

    def outcome_of(self, msg: imcpy.PlanControlState) -> str | None:
        """The outcome when this PlanControlState shows the running plan has ended, else None."""
        if (self.phase not in (SessionPhase.FOLLOWING, SessionPhase.FINISHING)
                or msg.state not in (_PCS.READY, _PCS.BLOCKED)):
            return None
        if self.stop_requested:
            return "stopped"
        if self.timed_out:
            return "timeout"
        if msg.last_outcome == imcpy.PlanControlState.LastPlanOutcomeEnum.SUCCESS:
            return "success"
        return "failure"

    def request_stop(self) -> None:
        """A STOP is being sent: the plan is finishing and will end as 'stopped'."""
        if self.phase is not SessionPhase.ENDED:
            self.stop_requested = True
            self.phase = SessionPhase.FINISHING

    def end(self, outcome: str, info: str) -> bool:
        """Mark the plan ended; False when it already was."""
        if self.phase is SessionPhase.ENDED:
            return False
        self.phase = SessionPhase.ENDED
        self.outcome = outcome
        self.info = info
        return True

    def start_due(self, now_s: float, retry_s: float) -> bool:
        """START should be re-sent: no FollowRefState for us `retry_s` after the last one."""
        return self.phase is SessionPhase.STARTING and now_s - self.t_start_sent >= retry_s

    def reference_due(self, now_s: float, resend_s: float) -> bool:
        """The last Reference should be re-sent (`resend_s` after it last went out)."""
        return (self.phase in (SessionPhase.FOLLOWING, SessionPhase.FINISHING)
                and self.last_reference is not None and not self.stop_requested
                and now_s - self.t_reference_sent >= resend_s)
