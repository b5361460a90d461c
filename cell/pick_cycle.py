"""The pick cycle: a ``transitions`` state machine that sequences one pick from docking to carry.

The sequence follows the reel paper (section 5) with the flange paper's coarse-to-fine view
(section 3.1): dock, frame the pile (scanning taught offsets when no core is seen), capture with
a bounded exposure adjustment, estimate ``reel2cam``, convert with the joints read at capture
(``reel2base = flange2base(q) * cam2flange * reel2cam``), move to a close view centred on the core
(20 degrees off its axis, so the circle's tilt is observable) and estimate again, require both
estimates to agree, plan the pre-insertion pose and the whole insertion line, insert until
contact, grip inside the core, extract along the axis and leave the pile the way the cycle came
(straight out, the framing view, the carry pose); failed picks leave the same way. An early contact (misalignment) retracts to the pre-insertion pose, estimates
again from the close view (the eye-in-hand camera does not see the core from the pre-insertion
pose) and retries once. The close-view distance keeps the core inside the recipe's pixel range.

Rules the machine keeps: every device call has its own timeout; any exception routes to
``fault`` with its cause (``KeyboardInterrupt`` and ``SystemExit`` propagate); after a fault or an
abort nothing moves until :meth:`PickCycle.reset`; a protective stop is cleared only by that
operator reset. ``on_event`` is called synchronously on every state entry before the state's
first device call.
"""

from __future__ import annotations

import threading
import time
import uuid
from typing import Callable

import numpy as np
import pinocchio as pin
from transitions import Machine, State

from cell import planning
from cell.config import CellConfig, PileConfig
from cell.devices import CellDevices, GripState, SafetyState
from cell.errors import (DeviceError, EmergencyStop, GripperFault, InputError,
                         ProtectiveStop, Unreachable)
from cell.record import EstimateRecord, PickEvent, PickRecord, StateTiming
from motion.joint_path import joint_move_samples
from motion.pose import frame_with_z
from motion.workspace import Workspace

STATES = ("idle", "docking", "framing", "locating", "scanning", "refining", "planning", "approaching",
          "inserting", "reestimating", "gripping", "releasing", "retracting", "extracting", "leaving",
          "succeeded", "failed", "fault", "aborted")
ACTIVE = STATES[1:15]
TERMINAL = STATES[15:]
CHECKING = ("locating", "scanning", "refining", "planning", "approaching", "reestimating")

# The machine, one row per transition: trigger, source(s), destination, conditions.
TRANSITIONS = [
    ("start", "idle", "docking", None),
    ("docked", "docking", "framing", None),  # base docked, arm in its carry pose
    ("framed", "framing", "locating", None),  # camera at the pile's framing joints
    ("located", "locating", "refining", None),  # core found inside the pile volume
    ("not_found", "locating", "scanning", "has_scan_offset"),
    ("not_found", "locating", "leaving", None),  # nothing seen from any taught view
    ("moved", "scanning", "locating", None),
    ("refined", "refining", "planning", None),  # close estimate agrees with the coarse one
    ("planned", "planning", "approaching", None),  # pre-insertion and the whole line reachable
    ("approached", "approaching", "inserting", None),
    ("flush", "inserting", "gripping", None),  # contact within tolerance of the expected travel
    ("early_contact", "inserting", "reestimating", "can_retry"),  # misaligned: retract, estimate again
    ("early_contact", "inserting", "retracting", None),  # misaligned twice
    ("missed", "inserting", "retracting", None),  # no contact, or contact beyond the tolerance
    ("reestimated", "reestimating", "planning", None),
    ("held", "gripping", "extracting", None),
    ("not_held", "gripping", "releasing", None),
    ("released", "releasing", "retracting", None),
    ("retracted", "retracting", "leaving", None),
    ("extracted", "extracting", "succeeded", None),  # reel held in the carry pose
    ("fail", list(CHECKING), "leaving", None),  # a check failed
    ("left", "leaving", "failed", None),  # back in the carry pose by the way it came
    ("fault", list(ACTIVE), "fault", None),  # any exception, with its cause
    ("halt", list(ACTIVE), "aborted", None),  # abort() from another thread
    ("rearm", ["succeeded", "failed"], "idle", None),  # next pick, no reset needed
    ("operator_reset", list(TERMINAL), "idle", None),  # reset(): fault or abort cleared by the operator
]

MAX_EXPOSURE_ADJUSTMENTS = 3
EXPOSURE_RANGE = (50e-6, 0.05)  # s
SATURATED_LEVEL = 250
SATURATED_FRACTION = 0.05  # more saturated pixels than this: halve the exposure
DARK_PERCENTILE_LEVEL = 60  # 99th percentile below this: double the exposure
GRIP_MARGIN = 0.004  # m beyond the core inner diameter, so the fingers stall on the wall
GRIP_WIDTH_TOLERANCE = 0.003  # m: a held width farther than this from the core bore is not the core
GRIP_SPEED, GRIP_FORCE = 0.5, 0.4  # fractions of the gripper's range
STATIONARY_TOLERANCE = 1e-3  # rad: joints read before and after a grab must agree
REFINE_VIEWS = ("refine", "recheck")  # close views tried until two successive estimates agree


def transition_table() -> list[dict]:
    """The transition table as ``transitions`` keyword dictionaries."""
    rows = []
    for trigger, source, dest, conditions in TRANSITIONS:
        row = {"trigger": trigger, "source": source, "dest": dest}
        if conditions:
            row["conditions"] = conditions
        rows.append(row)
    return rows


def exposure_correction(image: np.ndarray) -> float | None:
    """Factor to apply to the exposure for ``image`` (H, W) uint8, or None when it is usable.

    0.5 when more than ``SATURATED_FRACTION`` of the pixels are saturated, 2.0 when even the 99th
    percentile is darker than ``DARK_PERCENTILE_LEVEL``.
    """
    if float(np.mean(image >= SATURATED_LEVEL)) > SATURATED_FRACTION:
        return 0.5
    if float(np.percentile(image, 99)) < DARK_PERCENTILE_LEVEL:
        return 2.0
    return None


class _Aborted(Exception):
    """Raised inside the cycle when abort() was requested."""


class PickCycle:
    """Runs picks on one cell, one at a time.

    Parameters
    ----------
    devices : CellDevices
        Arm, gripper, camera, base, the arm's kinematics (TCP at the finger tips), ``cam2flange``
        and the camera model.
    config : CellConfig
        Piles, motion parameters, fingers and timeouts.
    on_event : callable, optional
        Called with a :class:`PickEvent` on every state entry (before any device call of that
        state), after each estimate and after each insertion move.
    estimator : callable, optional
        ``(image, recipe, camera_model, axis_hint) -> Detection``; default
        :func:`vision.detect.detect_core`.
    clock : callable
        Monotonic clock, s.
    recipe_for : callable, optional
        ``reel -> Recipe``; default the config's recipe file for that reel type, else the built-in one.
    """

    def __init__(self, devices: CellDevices, config: CellConfig, *,
                 on_event: Callable[[PickEvent], None] | None = None, estimator=None,
                 clock: Callable[[], float] = time.monotonic, recipe_for=None) -> None:
        if estimator is None:
            from vision.detect import detect_core
            estimator = detect_core
        self.devices = devices
        self.config = config
        self.on_event = on_event
        self.estimator = estimator
        self.clock = clock
        self.recipe_for = recipe_for or self._configured_recipe
        self.last_error: BaseException | None = None
        self._needs_reset = False
        self._abort = threading.Event()
        self._running = threading.Lock()
        self._gripper_active = False
        self._record: PickRecord | None = None
        self._fault_state: str | None = None
        self.machine = Machine(
            model=self, states=[State(s, on_enter=["_entered", f"_on_{s}"]) for s in STATES],
            transitions=transition_table(), initial="idle", queued=True, auto_transitions=False,
            send_event=True, on_exception="_on_exception")

    # -- public interface ---------------------------------------------------------------------

    @property
    def needs_reset(self) -> bool:
        """True after a fault or an abort: nothing moves until :meth:`reset`."""
        return self._needs_reset

    def pick(self, reel: str, pile: int, pick_id: str | None = None) -> PickRecord:
        """Pick one ``reel`` (type) from ``pile`` (id); blocks until the pick ends.

        Device faults end in a failed record with the cause as reason, never in an exception.
        When the cell needs a reset the record fails at once and nothing moves.

        Raises
        ------
        InputError
            Another pick is running, or ``reel`` / ``pile`` is not in the config.
        """
        pile_cfg = self._pile(pile, reel)
        if not self._running.acquire(blocking=False):
            raise InputError("a pick is already running on this cell")
        try:
            record = PickRecord(pick_id or uuid.uuid4().hex[:12], reel, pile, created_at=time.time())
            if self._needs_reset:
                record.reason = f"the cell needs an operator reset first (after: {self._fault_reason()})"
                record.finished_at = time.time()
                return record
            self._abort.clear()
            if self.state in ("succeeded", "failed"):
                self.rearm()
            self._record = record
            self._pile_cfg = pile_cfg
            self._recipe = None
            self._scan_index = 0
            self._retries = 0
            self._coarse: pin.SE3 | None = None  # reel2base from the framing (or scan) view
            self._target: pin.SE3 | None = None  # reel2base the next plan is made for
            self._plan: planning.InsertionPlan | None = None
            self._reason: str | None = None
            self._path: list[tuple[str, np.ndarray]] = []  # (how the arm got there, joints) since framing
            try:
                self.start()
            except BaseException as exc:  # KeyboardInterrupt / SystemExit: stop, then propagate
                self._needs_reset = True
                self.last_error = exc
                self._stop_arm()
                self.machine.set_state("fault")
                raise
            return record
        finally:
            self._record = None
            self._running.release()

    def abort(self) -> None:
        """Stop the running pick (thread-safe); the cell then needs :meth:`reset`."""
        self._abort.set()
        self._needs_reset = True
        self._stop_arm()

    def reset(self) -> None:
        """Operator reset: clears a protective stop on the arm and the fault; the arm does not move.

        Raises
        ------
        InputError
            A pick is running.
        DeviceError
            The protective stop could not be cleared (the cell stays faulted).
        """
        if not self._running.acquire(blocking=False):
            raise InputError("cannot reset while a pick is running; abort it first")
        try:
            arm = self.devices.arm
            if arm.safety(timeout=self.config.arm.timeout_s) == SafetyState.PROTECTIVE_STOP:
                arm.reset_protective_stop()
            self._abort.clear()
            self._needs_reset = False
            self.last_error = None
            self._fault_state = None
            if self.state != "idle":
                self.trigger("operator_reset")
        finally:
            self._running.release()

    # -- conditions -----------------------------------------------------------------------------

    def has_scan_offset(self, event) -> bool:
        return self._scan_index < len(self._pile_cfg.scan_offsets_m)

    def can_retry(self, event) -> bool:
        return self._retries < 1

    # -- state entry ------------------------------------------------------------------------------

    def _entered(self, event) -> None:
        now = self.clock()
        record = self._record
        if record is None:
            return
        if record.states:
            last = record.states[-1]
            record.states[-1] = StateTiming(last.name, last.entered_at, now - last.entered_at)
        record.states.append(StateTiming(self.state, now, 0.0))
        self._emit("state")

    def _on_idle(self, event) -> None:
        pass

    def _on_docking(self, event) -> None:
        self._check_safety()
        cfg = self.config
        if not self._gripper_active:
            self._guard()
            self.devices.gripper.activate(timeout=cfg.gripper.timeout_s)
            self._gripper_active = True
        self._guard()
        self.devices.camera.set_exposure(cfg.camera.exposure_s)
        self._move_joints(np.array(cfg.motion.carry_joints), skip_if_there=True)
        self._guard()
        self.devices.base.dock(cfg.base.station, timeout=cfg.base.timeout_s)
        self.trigger("docked")

    def _on_framing(self, event) -> None:
        self._move_joints(np.array(self._pile_cfg.framing_joints))
        self._path = [("joints", self._read_joints())]
        self.trigger("framed")

    def _on_locating(self, event) -> None:
        view = "framing" if self._scan_index == 0 else f"scan{self._scan_index}"
        estimate = self._locate(view)
        if estimate is not None:
            self._coarse = estimate
            self.trigger("located")
            return
        views = 1 + len(self._pile_cfg.scan_offsets_m)
        last = self._record.estimates[-1].reason
        self._reason = f"no core found in {views} view(s) of the pile (empty pile?): {last}"
        self.trigger("not_found")

    def _on_scanning(self, event) -> None:
        offset = np.array(self._pile_cfg.scan_offsets_m[self._scan_index])
        self._scan_index += 1
        q_frame = np.array(self._pile_cfg.framing_joints)
        kin = self.devices.kinematics
        flange2base = kin.flange2base(q_frame)
        target = pin.SE3(flange2base.rotation, flange2base.translation + offset)
        try:
            q = kin.ik(target, q_frame, frame="flange")
        except Unreachable as exc:
            self.trigger("fail", reason=f"scan view {self._scan_index} unreachable: {exc}")
            return
        self._move_joints(q)
        self._path.append(("joints", self._read_joints()))
        self.trigger("moved")

    def _on_refining(self, event) -> None:
        # Coarse to fine: a close view centred on the previous estimate must agree with it. When the
        # close view finds another core (the coarse view saw the reel behind), one more close view
        # centred on the new estimate must confirm it; two disagreements fail.
        m = self.config.motion
        previous, why = self._coarse, None
        for view in REFINE_VIEWS:
            close, why = self._close_estimate(previous, view)
            if close is None:
                break
            why = planning.estimate_disagreement(previous, close, m.refine_tolerance_m,
                                                 m.contact_tolerance_m, m.refine_tolerance_rad)
            if why is None:
                self._target = close
                self.trigger("refined")
                return
            why = f"refine check: {why}"
            previous = close
        self.trigger("fail", reason=why)

    def _on_planning(self, event) -> None:
        pile, m = self._pile_cfg, self.config.motion
        # a core is round: take the roll about its axis nearest the framing TCP's, so the wrist does not spin
        roll_hint = self.devices.kinematics.tcp2base(np.array(pile.framing_joints)).rotation[:, 0]
        reel2base = frame_with_z(self._target.rotation[:, 2], self._target.translation, roll_hint)
        why = planning.pile_check(reel2base, pile.volume_min_m, pile.volume_max_m, pile.axis)
        if why is not None:
            self.trigger("fail", reason=f"plan: {why}")
            return
        try:
            self._plan = planning.plan_insertion(self.devices.kinematics, reel2base, self._read_joints(),
                                                 m.approach_m, self.config.fingers.length_m, m.contact_tolerance_m)
        except Unreachable as exc:
            self.trigger("fail", reason=f"plan: {exc}")
            return
        self._record.expected_insertion_m = self._plan.expected
        self.trigger("planned")

    def _on_approaching(self, event) -> None:
        self._close_fingers()
        plan = self._plan
        # in front of the pile onto the core axis first, then along the axis (inside the tunnel the
        # picked reels left) to the pre-insertion pose
        staging = planning.staging_pose(plan.pre2base, self._front_depth(), self._pile_cfg.axis)
        for target in (staging, plan.pre2base):
            why = self._move_clear(target, plan.reel2base)
            if why is not None:
                self.trigger("fail", reason=f"no safe path to the pre-insertion pose: {why}")
                return
        self.trigger("approached")

    def _on_inserting(self, event) -> None:
        m, plan = self.config.motion, self._plan
        self._guard()
        result = self.devices.arm.move_until_contact(
            plan.axis, plan.max_distance, m.insertion_speed,
            timeout=planning.linear_move_timeout(plan.max_distance, m.insertion_speed, m.linear_acceleration))
        self._record.insertion_m = float(result.distance)
        kind = planning.classify_contact(result.contact, result.distance, plan.expected, m.contact_tolerance_m)
        self._emit("contact", {"kind": kind, "contact": bool(result.contact), "distance_m": float(result.distance),
                               "expected_m": plan.expected})
        at = f"{result.distance * 1e3:.1f} mm (expected {plan.expected * 1e3:.1f} mm)"
        if kind == "flush":
            self.trigger("flush")
        elif kind == "early":
            self._reason = f"early contact at {at} twice: misaligned"
            self.trigger("early_contact")
        elif kind == "late":
            self._reason = f"contact only at {at}, beyond the tolerance: wrong reel type?"
            self.trigger("missed")
        else:
            self._reason = f"no contact within {plan.max_distance * 1e3:.1f} mm (expected {plan.expected * 1e3:.1f} mm): no reel?"
            self.trigger("missed")

    def _on_reestimating(self, event) -> None:
        self._retries += 1
        self._retract()
        estimate, why = self._close_estimate(self._target, "retry")
        if estimate is None:
            self.trigger("fail", reason=f"early contact, then {why}")
            return
        self._target = estimate
        self.trigger("reestimated")

    def _on_gripping(self, event) -> None:
        cfg = self.config
        inner = self._recipe_now().core_inner_diameter
        self._guard()
        status = self.devices.gripper.grip(inner + GRIP_MARGIN, GRIP_SPEED, GRIP_FORCE, inside=True,
                                           timeout=cfg.gripper.timeout_s)
        if status.state == GripState.FAULT:
            raise GripperFault(f"gripper fault {status.fault} while gripping")
        if status.state == GripState.HOLDING and inner - GRIP_WIDTH_TOLERANCE <= status.width <= inner + GRIP_MARGIN:
            self.trigger("held")
            return
        self._reason = (f"grip not detected: gripper {status.state.value} at {status.width * 1e3:.1f} mm "
                        f"(core bore {inner * 1e3:.1f} mm)")
        self.trigger("not_held")

    def _on_releasing(self, event) -> None:
        self._close_fingers()
        self.trigger("released")

    def _on_retracting(self, event) -> None:
        self._retract()
        self.trigger("retracted")

    def _on_extracting(self, event) -> None:
        self._move_linear(self._plan.pre2base, self.config.motion.linear_speed * 0.5)
        self._leave_pile()
        self._guard()
        status = self.devices.gripper.status(timeout=self.config.gripper.timeout_s)
        if status.state != GripState.HOLDING:
            raise GripperFault(f"reel lost during extraction: gripper {status.state.value}")
        self.trigger("extracted")

    def _on_leaving(self, event) -> None:
        if event.kwargs.get("reason"):
            self._reason = event.kwargs["reason"]
        self._leave_pile()
        self.trigger("left")

    def _on_succeeded(self, event) -> None:
        self._finish("succeeded", None)

    def _on_failed(self, event) -> None:
        self._finish("failed", self._reason or "failed")

    def _on_fault(self, event) -> None:
        self._needs_reset = True
        self._stop_arm()
        self._finish("failed", self._fault_reason())

    def _on_aborted(self, event) -> None:
        self._needs_reset = True
        self._stop_arm()
        self._finish("aborted", "aborted by request")

    def _on_exception(self, event) -> None:
        err = event.error
        if isinstance(err, (KeyboardInterrupt, SystemExit)):
            raise err
        if self.state in TERMINAL or self.state == "idle":
            # an error while finishing: keep the terminal state, never loop
            self.last_error = self.last_error or err
            self._needs_reset = True
            return
        if isinstance(err, _Aborted) or self._abort.is_set():
            self.trigger("halt")
            return
        self.last_error = err
        self._fault_state = self.state
        self.trigger("fault")

    # -- helpers --------------------------------------------------------------------------------

    def _pile(self, pile: int, reel: str) -> PileConfig:
        try:
            cfg = self.config.pile(pile)
        except Exception as exc:
            raise InputError(str(exc)) from None
        if reel not in cfg.reels:
            raise InputError(f"pile {pile} holds {cfg.reels}, not {reel!r}")
        return cfg

    def _configured_recipe(self, reel: str):
        path = self.config.recipes.get(reel)
        if path is not None:
            from vision.recipes import load_recipe
            return load_recipe(path)
        from vision.recipes import builtin_recipe
        return builtin_recipe(reel)

    def _recipe_now(self):
        if self._recipe is None:
            self._recipe = self.recipe_for(self._record.reel)
        return self._recipe

    def _emit(self, kind: str, detail: dict | None = None) -> None:
        if self.on_event is not None and self._record is not None:
            self.on_event(PickEvent(self._record.id, kind, self.state, self.clock(), detail or {}))

    def _finish(self, outcome: str, reason: str | None) -> None:
        record = self._record
        if record is None:
            return
        record.outcome = outcome
        record.reason = reason
        record.finished_at = time.time()

    def _fault_reason(self) -> str:
        err = self.last_error
        if err is None:
            return "abort requested" if self._abort.is_set() else "unknown fault"
        where = self._fault_state
        return f"fault in {where}: {type(err).__name__}: {err}" if where else f"{type(err).__name__}: {err}"

    def _stop_arm(self) -> None:
        """Best-effort stop (a deceleration, not a motion); errors are remembered, never raised."""
        try:
            self.devices.arm.stop(timeout=self.config.arm.timeout_s)
        except Exception as exc:  # the arm may be the faulty device
            self.last_error = self.last_error or exc

    def _guard(self) -> None:
        """Refuse any device command after an abort or a fault."""
        if self._abort.is_set():
            raise _Aborted("abort requested")
        if self._needs_reset:
            raise DeviceError("the cell needs an operator reset")

    def _check_safety(self) -> None:
        self._guard()
        state = self.devices.arm.safety(timeout=self.config.arm.timeout_s)
        if state == SafetyState.PROTECTIVE_STOP:
            raise ProtectiveStop("the arm is in a protective stop")
        if state == SafetyState.EMERGENCY_STOP:
            raise EmergencyStop("the arm is emergency stopped")
        if state != SafetyState.NORMAL:
            raise DeviceError(f"the arm reports safety state {state.value}")

    def _read_joints(self) -> np.ndarray:
        self._guard()
        return np.asarray(self.devices.arm.joints(timeout=self.config.arm.timeout_s), dtype=float).copy()

    def _move_joints(self, q: np.ndarray, skip_if_there: bool = False) -> None:
        m = self.config.motion
        self._check_safety()
        q_now = self._read_joints()
        if skip_if_there and float(np.max(np.abs(q_now - q))) < 1e-3:
            return
        workspace = m.workspace()
        if workspace is not None:
            self._refuse_outside(workspace, joint_move_samples(q_now, q))
        self._guard()
        self.devices.arm.move_joints(q, m.joint_speed, m.joint_acceleration,
                                     timeout=planning.joint_move_timeout(q_now, q, m.joint_speed,
                                                                         m.joint_acceleration))

    def _move_linear(self, tcp2base: pin.SE3, speed: float, line: np.ndarray | None = None) -> None:
        """A straight TCP move to ``tcp2base``; ``line`` (n, 6) is its IK path when the caller has
        already planned it (else it is planned here when the cell has workspace limits to check)."""
        m = self.config.motion
        self._check_safety()
        self._guard()
        distance = float(np.linalg.norm(self.devices.arm.tcp_pose(timeout=self.config.arm.timeout_s).translation
                                        - tcp2base.translation))
        workspace = m.workspace()
        if workspace is not None:
            if line is None:
                kin, q_now = self.devices.kinematics, self._read_joints()
                line = planning.pose_line_joints(kin, kin.tcp2base(q_now), tcp2base, q_now)
            self._refuse_outside(workspace, line)
        self._guard()
        self.devices.arm.move_linear(tcp2base, speed, m.linear_acceleration,
                                     timeout=planning.linear_move_timeout(distance, speed, m.linear_acceleration))

    def _refuse_outside(self, workspace: Workspace, joints: np.ndarray) -> None:
        """Raise :class:`Unreachable` (nothing has moved) if the sampled path ``joints`` (n, 6) leaves
        the cell's ``workspace``."""
        why = workspace.path_violation(self.devices.kinematics, joints)
        if why is not None:
            raise Unreachable(f"motion refused before moving: {why}")

    def _close_estimate(self, reel2base: pin.SE3, view: str) -> tuple[pin.SE3 | None, str | None]:
        """Estimate from a close view of the core at ``reel2base``: the camera above the axis first,
        then (when that has no safe path or finds nothing) beside it on the framing view's side. The
        estimate, or None and why."""
        why = None
        for i, (toward, tilt) in enumerate(self._close_view_sides(reel2base)):
            name = view if i == 0 else f"{view}{i + 1}"
            why = self._move_to_close_view(reel2base, toward, tilt)
            if why is not None:
                continue  # no safe path to this side: try the other
            estimate = self._locate(name)
            if estimate is not None:
                return estimate, None
            why = f"close view: {self._record.estimates[-1].reason}"
        return None, why

    def _close_view_sides(self, reel2base: pin.SE3) -> list[tuple[np.ndarray, float]]:
        """Directions (3,) in base the close view leans towards, with the tilt (rad): up, the framing
        camera's side, then up at half the tilt (nearer the axis, for a view at the edge of reach)."""
        axis = reel2base.rotation[:, 2]
        horizontal = np.cross(axis, planning.UP)
        horizontal /= np.linalg.norm(horizontal)
        kin = self.devices.kinematics
        framing_cam = (kin.flange2base(np.array(self._pile_cfg.framing_joints)) * self.devices.cam2flange).translation
        if float(np.dot(framing_cam - reel2base.translation, horizontal)) < 0.0:
            horizontal = -horizontal
        tilt = planning.REFINE_TILT
        return [(planning.UP, tilt), (horizontal, tilt), (planning.UP, tilt / 2.0)]

    def _move_to_close_view(self, reel2base: pin.SE3, toward: np.ndarray, tilt: float) -> str | None:
        """Move the camera to the close view of the core at ``reel2base`` leaning ``tilt`` rad
        ``toward`` (3,); why not, when there is no safe path."""
        kin, cam2flange = self.devices.kinematics, self.devices.cam2flange
        recipe, model = self._recipe_now(), self.devices.camera_model
        distance = planning.refine_distance(self.config.motion.refine_distance_m, recipe.core_inner_diameter,
                                            recipe.core_outer_diameter, float(model.K[0, 0]),
                                            recipe.min_major_axis_px, recipe.max_major_axis_px)
        q_now = self._read_joints()
        x_hint = (kin.flange2base(q_now) * cam2flange).rotation[:, 0]
        tcp2cam = cam2flange.inverse() * kin.tcp2flange
        distance = planning.view_distance_in_front(reel2base, distance, tcp2cam, self._front_depth(),
                                                   self._pile_cfg.axis, x_hint, toward, tilt)
        cam2base = planning.refine_view(reel2base, distance, x_hint, tilt=tilt, up=toward)
        why = self._move_clear(cam2base * tcp2cam, reel2base)
        return None if why is None else f"no safe path to the close view: {why}"

    def _move_clear(self, tcp2base: pin.SE3, reel2base: pin.SE3) -> str | None:
        """Move the TCP to ``tcp2base`` in front of the core at ``reel2base``; why not (nothing moved).

        A straight line when IK follows it on one branch; else a joint move whose swing keeps the
        tool no nearer the core front than its end points. The move is appended to the path that
        leaving retraces.
        """
        kin, front, axis = self.devices.kinematics, self._front_depth(), self._pile_cfg.axis
        q_now = self._read_joints()
        try:
            line = planning.pose_line_joints(kin, kin.tcp2base(q_now), tcp2base, q_now)
            line_problem = planning.path_clearance(kin, line, front, reel2base, axis)
        except Unreachable as exc:
            line_problem = f"straight {exc}"
        if line_problem is None:
            self._move_linear(tcp2base, self.config.motion.linear_speed, line)
            self._path.append(("linear", self._read_joints()))
            return None
        try:
            q = kin.ik(tcp2base, q_now, frame="tcp")
        except Unreachable as exc:
            return str(exc)
        why = planning.path_clearance(kin, joint_move_samples(q_now, q), front, reel2base, axis)
        if why is not None:
            return f"{line_problem}; joint move: {why}"
        self._move_joints(q)
        self._path.append(("joints", self._read_joints()))
        return None

    def _front_depth(self) -> float:
        pile = self._pile_cfg
        return planning.pile_front_depth(pile.volume_min_m, pile.volume_max_m, pile.axis)

    def _leave_pile(self) -> None:
        """Back to the carry pose the way the cycle came: every move since the framing view is
        retraced in reverse with the same kind of motion (each straight line or joint move back
        along one the arm has just travelled), then the joint move framing -> carry."""
        m, kin = self.config.motion, self.devices.kinematics
        for i in range(len(self._path) - 1, 0, -1):
            kind, previous = self._path[i][0], self._path[i - 1][1]
            if kind == "linear":
                self._move_linear(kin.tcp2base(previous), m.linear_speed * 0.5)
            else:
                self._move_joints(previous)
        self._path = self._path[:1]
        self._move_joints(np.array(m.carry_joints))

    def _retract(self) -> None:
        """Back out along the axis to the pre-insertion pose, slowly."""
        self._move_linear(self._plan.pre2base, self.config.motion.insertion_speed)

    def _close_fingers(self) -> None:
        """Close the fingers to their smallest span (free of the core wall)."""
        g = self.config.gripper
        self._guard()
        status = self.devices.gripper.grip(g.closed_width_m, GRIP_SPEED, GRIP_FORCE, inside=False,
                                           timeout=g.timeout_s)
        if status.state != GripState.NO_OBJECT:
            raise GripperFault(f"fingers did not close freely: gripper {status.state.value} "
                               f"at {status.width * 1e3:.1f} mm (fault {status.fault})")

    def _capture(self):
        """A frame with usable exposure (at most MAX_EXPOSURE_ADJUSTMENTS regrabs) and the joints at capture."""
        camera, timeout = self.devices.camera, self.config.camera.timeout_s
        for attempt in range(MAX_EXPOSURE_ADJUSTMENTS + 1):
            q_before = self._read_joints()
            self._guard()
            frame = camera.grab(timeout=timeout)
            q = self._read_joints()
            if float(np.max(np.abs(q - q_before))) > STATIONARY_TOLERANCE:
                raise DeviceError("the arm moved during the capture: joints changed while grabbing")
            factor = exposure_correction(frame.image)
            if factor is None or attempt == MAX_EXPOSURE_ADJUSTMENTS:
                return frame, q
            exposure = float(np.clip(frame.exposure * factor, *EXPOSURE_RANGE))
            if exposure == frame.exposure:
                return frame, q
            camera.set_exposure(exposure)
        raise AssertionError("unreachable")

    def _locate(self, view: str) -> pin.SE3 | None:
        """Capture, estimate and convert to base; None (with the reason recorded) when not clearly a core."""
        kin, cam2flange, pile = self.devices.kinematics, self.devices.cam2flange, self._pile_cfg
        frame, q = self._capture()
        cam2base = kin.flange2base(q) * cam2flange
        hint = planning.axis_hint_in_camera(np.array(pile.axis), cam2base)
        detection = self.estimator(frame.image, self._recipe_now(), self.devices.camera_model, hint)
        reel2base, reason = None, detection.reason
        if detection.found and detection.reel2cam is not None:
            reel2base = cam2base * detection.reel2cam
            reason = planning.pile_check(reel2base, pile.volume_min_m, pile.volume_max_m, pile.axis)
        elif detection.found:
            reason = "detector reported a core without a pose"
        found = reason is None and reel2base is not None
        record = EstimateRecord(view, found, detection.method, detection.border, reason or None,
                                detection.reel2cam, reel2base, q, float(frame.exposure),
                                float(detection.elapsed_s), view)
        self._record.estimates.append(record)
        self._record.images[view] = frame.image
        self._emit("estimate", record.to_dict())
        return reel2base if found else None
