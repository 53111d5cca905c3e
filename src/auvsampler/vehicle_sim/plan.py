"""The built-in vehicle's Plan Engine and Vehicle Supervisor, as DUNE's behave on the wire.

`PlanEngine` answers PlanControl requests (START of a FollowReference plan, STOP, GET) with
SUCCESS/FAILURE replies echoing request_id, runs the plan's `FollowReferenceManeuver` and
reports through VehicleState (SERVICE / MANEUVER / ERROR) and PlanControlState (READY /
INITIALIZING / EXECUTING / BLOCKED, last outcome), in DUNE's order. `VehicleSim`
(`auvsampler.vehicle_sim.vehicle`) owns the sockets and hands it the messages.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Protocol

import imcpy

from auvsampler.imc import BROADCAST_ID
from auvsampler.vehicle_sim.followref import (
    MANDONE_INFO,
    PATH_ERROR,
    FollowReferenceManeuver,
    FollowRefParams,
    ManeuverEvent,
)
from auvsampler.vehicle_sim.kinematics import AcceleratedClock, Kinematics, MotionCommand

logger = logging.getLogger("auvsampler.vehicle_sim")

_PC = imcpy.PlanControl
_PCS = imcpy.PlanControlState
_VS = imcpy.VehicleState
NO_MANEUVER = 0xFFFF


class Emit(Protocol):
    """Sends a message from one of the vehicle's entities (by label) to every contact."""

    def __call__(self, msg: imcpy.Message, entity: str, dst: int = BROADCAST_ID,
                 dst_ent: int = 0xFF) -> None: ...


@dataclass
class _Request:
    src: int
    src_ent: int
    request_id: int
    op: int
    plan_id: str


class PlanEngine:
    """Plans of one simulated vehicle: at most one FollowReference plan runs at a time."""

    def __init__(self, system_name: str, clock: AcceleratedClock, kinematics: Kinematics,
                 followref: FollowRefParams, emit: Emit) -> None:
        self.system_name = system_name
        self.sim_clock = clock
        self.kinematics = kinematics
        self.followref = followref
        self._emit = emit
        self.maneuver: FollowReferenceManeuver | None = None
        self.plan_spec: imcpy.PlanSpecification | None = None
        self.plan_state = _PCS.StateEnum.READY
        self.plan_id = ""
        self.man_id = ""
        self.last_outcome = _PCS.LastPlanOutcomeEnum.NONE
        self.op_mode = _VS.OperationModeEnum.SERVICE
        self.maneuver_stime = -1.0
        self.maneuver_done = False
        self.last_error = ""
        self.last_error_time = -1.0
        self._request: _Request | None = None
        self._statistics: imcpy.PlanStatistics | None = None

    # ----------------------------------------------------------------- maneuver
    def tick(self, now_s: float) -> None:
        """Let the running maneuver act at simulated time `now_s`."""
        if self.maneuver is not None:
            self._handle_event(self.maneuver.tick(now_s, self.kinematics))

    def on_reference(self, msg: imcpy.Reference, now_s: float) -> None:
        """Feed a Reference to the running maneuver."""
        assert self.maneuver is not None
        event = self.maneuver.on_reference(msg, msg.src, msg.src_ent, now_s, self.kinematics)
        self._handle_event(event)

    def _handle_event(self, event: ManeuverEvent) -> None:
        if event.follow_ref_state is not None:
            self._emit(event.follow_ref_state, "Follow Reference Maneuver")
        if event.done:
            self._plan_completed()
        elif event.error == PATH_ERROR:
            self._entity_error("Path Control", PATH_ERROR)
        elif event.error:
            self._maneuver_error(event.error)

    # ----------------------------------------------------------------- states
    def send_vehicle_state(self, error_entities: str = "") -> None:
        """Emit the Vehicle Supervisor's VehicleState (`error_entities`: ERROR names them)."""
        vs = imcpy.VehicleState()
        vs.op_mode = self.op_mode
        vs.error_count = 1 if error_entities else 0
        vs.error_ents = error_entities
        maneuvering = self.op_mode == _VS.OperationModeEnum.MANEUVER
        vs.maneuver_type = imcpy.FollowReference().msg_id if maneuvering else NO_MANEUVER
        vs.maneuver_stime = self.maneuver_stime if maneuvering else -1.0
        vs.maneuver_eta = 0 if (maneuvering and self.maneuver_done) else 0xFFFF
        vs.control_loops = 0
        vs.flags = _VS.FlagsBits.MANEUVER_DONE if (maneuvering and self.maneuver_done) else 0
        vs.last_error = self.last_error
        vs.last_error_time = self.last_error_time
        self._emit(vs, "Vehicle Supervisor")

    def send_plan_state(self) -> None:
        """Emit the Plan Engine's PlanControlState."""
        pcs = imcpy.PlanControlState()
        pcs.state = self.plan_state
        pcs.plan_id = self.plan_id
        pcs.plan_eta = 0
        pcs.plan_progress = -1.0
        executing = self.plan_state == _PCS.StateEnum.EXECUTING
        pcs.man_id = self.man_id if executing else ""
        pcs.man_type = imcpy.FollowReference().msg_id if executing else NO_MANEUVER
        pcs.man_eta = 0xFFFF if executing else 0
        pcs.last_outcome = self.last_outcome
        self._emit(pcs, "Plan Engine")

    # ----------------------------------------------------------------- requests
    def on_request(self, msg: imcpy.PlanControl) -> None:
        """Answer a PlanControl REQUEST addressed to this vehicle."""
        req = _Request(msg.src, msg.src_ent, msg.request_id, msg.op, msg.plan_id)
        if msg.op == _PC.OperationEnum.START:
            self._start_plan(req, msg.arg)
        elif msg.op == _PC.OperationEnum.STOP:
            self._stop_plan(req)
        elif msg.op == _PC.OperationEnum.GET:
            if self.plan_state == _PCS.StateEnum.EXECUTING and self.plan_spec is not None:
                self._reply(req, _PC.TypeEnum.SUCCESS, "OK", arg=self.plan_spec)
            else:
                self._reply(req, _PC.TypeEnum.FAILURE, "no plan is running")
        else:
            self._reply(req, _PC.TypeEnum.FAILURE, "plan control operation not supported")

    def _reply(self, req: _Request, kind: int, info: str,
               arg: imcpy.Message | None = None) -> None:
        """Answer ``req``; ``arg``: what the reply carries (a GET's running plan), else the
        last PlanStatistics as DUNE does."""
        pc = imcpy.PlanControl()
        pc.type = kind
        pc.op = req.op
        pc.request_id = req.request_id
        pc.plan_id = req.plan_id
        pc.info = info
        if arg is not None:
            pc.arg = arg
        elif self._statistics is not None:
            pc.arg = self._statistics  # DUNE keeps the last PlanStatistics in every reply
        self._emit(pc, "Plan Engine", dst=req.src, dst_ent=req.src_ent)
        failed = kind == _PC.TypeEnum.FAILURE
        (logger.warning if failed else logger.info)(
            "%s: reply %s (%s) -- %s", self.system_name, "FAILURE" if failed else "SUCCESS",
            pc.plan_id, info)

    def _parse_plan(self, req: _Request, arg: imcpy.Message | None
                    ) -> tuple[imcpy.PlanSpecification, str, imcpy.FollowReference] | str:
        """The plan, its start maneuver id and FollowReference; or an error text."""
        if arg is None:
            return "undefined plan"  # DUNE looks the id up in its plan database
        if isinstance(arg, imcpy.FollowReference):
            spec = imcpy.PlanSpecification()
            spec.plan_id = req.plan_id
            man = imcpy.PlanManeuver()
            man.maneuver_id = "FollowReference"
            man.data = arg
            spec.maneuvers.append(man)
            spec.start_man_id = man.maneuver_id
            return spec, man.maneuver_id, arg
        if not isinstance(arg, imcpy.PlanSpecification):
            return (f"{arg.msg_name} maneuvers are not supported by vehicle-sim "
                    "(FollowReference only)")
        start = [m for m in arg.maneuvers if m.maneuver_id == arg.start_man_id]
        if not start:
            return f"plan parse failed: start maneuver {arg.start_man_id!r} not found"
        data = start[0].data
        if not isinstance(data, imcpy.FollowReference):
            name = data.msg_name if data is not None else "empty"
            return (f"plan parse failed: {name} maneuvers are not supported by vehicle-sim "
                    "(FollowReference only)")
        return arg, start[0].maneuver_id, data

    def _start_plan(self, req: _Request, arg: imcpy.Message | None) -> None:
        # as DUNE: INITIALIZING (still naming the previous plan), "plan loaded",
        # VehicleState MANEUVER, FollowRefState WAIT, EXECUTING, "...: executing maneuver"
        if self.plan_state == _PCS.StateEnum.EXECUTING:
            self.last_outcome = _PCS.LastPlanOutcomeEnum.FAILURE  # superseded
        self.maneuver = None
        self.kinematics.command = MotionCommand(mode="idle")
        self.plan_state = _PCS.StateEnum.INITIALIZING
        self.send_plan_state()
        parsed = self._parse_plan(req, arg)
        if isinstance(parsed, str):
            self.last_outcome = _PCS.LastPlanOutcomeEnum.FAILURE
            self._reply(req, _PC.TypeEnum.FAILURE, parsed)
            self.op_mode = _VS.OperationModeEnum.SERVICE
            self.send_vehicle_state()
            self._to_ready()
            return
        spec, man_id, follow = parsed
        self._request = req
        self.plan_spec = spec
        self.plan_id = req.plan_id
        self._statistics = imcpy.PlanStatistics()
        self._statistics.plan_id = req.plan_id
        self._reply(req, _PC.TypeEnum.SUCCESS, "plan loaded")
        now = self.sim_clock.now()
        self.op_mode = _VS.OperationModeEnum.MANEUVER
        self.maneuver_stime = now
        self.maneuver_done = False
        self.last_error, self.last_error_time = "", -1.0
        self.send_vehicle_state()
        self.maneuver = FollowReferenceManeuver(follow, self.followref, now)
        self._handle_event(self.maneuver.start_event())
        self.plan_state = _PCS.StateEnum.EXECUTING
        self.man_id = man_id
        self.send_plan_state()
        self._reply(req, _PC.TypeEnum.SUCCESS, f"{man_id}: executing maneuver")

    def _to_ready(self) -> None:
        self.plan_state = _PCS.StateEnum.READY
        self.man_id = ""
        self.send_plan_state()

    def _halt(self) -> None:
        self.maneuver = None
        self.maneuver_done = False
        self.kinematics.command = MotionCommand(mode="idle")

    def _stop_plan(self, req: _Request) -> None:
        if self.plan_state not in (_PCS.StateEnum.EXECUTING, _PCS.StateEnum.INITIALIZING):
            self._reply(req, _PC.TypeEnum.FAILURE, "no plan is running, request ignored")
            return
        # DUNE: VehicleState SERVICE, "OK", READY (a stopped plan counts as a failure)
        self._halt()
        self.op_mode = _VS.OperationModeEnum.SERVICE
        self.send_vehicle_state()
        self.last_outcome = _PCS.LastPlanOutcomeEnum.FAILURE
        self._reply(req, _PC.TypeEnum.SUCCESS, "OK")
        logger.info("%s: plan stopped", self.system_name)
        self._to_ready()

    def _plan_completed(self) -> None:
        # DUNE: VehicleState MANEUVER+DONE, "plan completed", READY/SUCCESS, SERVICE
        logger.info("%s: %s", self.system_name, MANDONE_INFO)
        self.maneuver_done = True
        self.send_vehicle_state()
        self._halt()
        self.last_outcome = _PCS.LastPlanOutcomeEnum.SUCCESS
        if self._request is not None:
            self._reply(self._request, _PC.TypeEnum.SUCCESS, "plan completed")
        self._to_ready()
        self.op_mode = _VS.OperationModeEnum.SERVICE
        self.send_vehicle_state()

    def _maneuver_error(self, error: str) -> None:
        # DUNE: VehicleState SERVICE with last_error, FAILURE reply, READY/FAILURE
        self._halt()
        self.last_error = f"FollowReference maneuver error: {error}"
        self.last_error_time = self.sim_clock.now()
        self.op_mode = _VS.OperationModeEnum.SERVICE
        self.send_vehicle_state()
        self.last_outcome = _PCS.LastPlanOutcomeEnum.FAILURE
        if self._request is not None:
            self._reply(self._request, _PC.TypeEnum.FAILURE, self.last_error)
        self._to_ready()

    def _entity_error(self, entity: str, error: str) -> None:
        # DUNE: VehicleState ERROR naming the entity, FAILURE reply, BLOCKED, then the
        # entity recovers: SERVICE (last_error kept) and READY
        self._halt()
        self.last_error = f"{entity}: {error}"
        self.last_error_time = self.sim_clock.now()
        self.op_mode = _VS.OperationModeEnum.ERROR
        self.send_vehicle_state(error_entities=entity)
        self.last_outcome = _PCS.LastPlanOutcomeEnum.FAILURE
        if self._request is not None:
            self._reply(self._request, _PC.TypeEnum.FAILURE, self.last_error)
        self.plan_state = _PCS.StateEnum.BLOCKED
        self.man_id = ""
        self.send_plan_state()
        self.op_mode = _VS.OperationModeEnum.SERVICE
        self.send_vehicle_state()
        self._to_ready()
