"""Pure geometry of one pick: pre-insertion pose, insertion line, refine view and plausibility checks.

Everything here is a function of poses and the cell config, without devices, so the pick cycle
stays a sequence of device calls and the geometry is tested on its own. Frames follow
docs/conventions.md: ``reel`` has its origin at the centre of the core's front-face circle and z
along the core axis into the reel; the TCP sits at the finger tips with z along the fingers.
Lengths are metres, angles radians, times seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from cell.errors import Unreachable
from motion.kinematics import Kinematics
from motion.pose import angle_between, frame_with_z

LINE_STEP_M = 0.005  # m between IK samples along a checked line
LINE_STEP_RAD = np.deg2rad(2.0)  # rad of turn between IK samples along a checked line
MAX_JOINT_STEP = 0.15  # rad; a larger change between neighbouring line samples is a branch jump
PILE_CLEARANCE = 0.03  # m the tool keeps in front of the pile's front unless it is in the tunnel
TUNNEL_RADIUS = 0.03  # m around the core axis where the tool may go deeper (the picked reels' space)
STANDOFF = PILE_CLEARANCE + 0.01  # m in front of the pile where views and staging put the TCP
INSERTION_MARGIN_FACTOR = 2.0  # travel limit = expected + factor * contact tolerance
MAX_AXIS_DEVIATION = np.deg2rad(8.0)  # estimated core axis against the pile's taught axis
REFINE_TILT = np.deg2rad(20.0)  # close view: off the core axis so the circle's tilt is observable
UP = np.array([0.0, 0.0, 1.0])  # base z, against gravity
REFINE_RANGE_MARGIN = 0.06  # relative margin inside the recipe's major-axis range for the close view
MOTION_TIMEOUT_FACTOR = 2.0
MOTION_TIMEOUT_SLACK = 2.0  # s


@dataclass(frozen=True)
class InsertionPlan:
    """A checked insertion: joints at the pre-insertion pose and the line into the core.

    Attributes
    ----------
    reel2base : pin.SE3
        The estimate the plan was made for.
    pre2base : pin.SE3
        TCP pose at the pre-insertion point, ``reel2base * SE3(I, [0, 0, -approach])``.
    q_pre : ndarray, shape (6,)
        Joints at the pre-insertion pose, rad.
    axis : ndarray, shape (3,)
        Unit insertion direction in base (the core axis).
    expected : float
        Expected travel from the pre-insertion pose to the flush contact, m.
    max_distance : float
        Travel limit of the move until contact, m.
    line_joints : ndarray, shape (n, 6)
        IK solutions sampled along the line from the pre-insertion pose to ``max_distance``.
    """

    reel2base: pin.SE3
    pre2base: pin.SE3
    q_pre: np.ndarray
    axis: np.ndarray
    expected: float
    max_distance: float
    line_joints: np.ndarray


def pre_insertion_pose(reel2base: pin.SE3, approach: float) -> pin.SE3:
    """TCP pose ``approach`` m in front of the core centre on its axis: ``reel2base * SE3(I, [0, 0, -approach])``."""
    return reel2base * pin.SE3(np.eye(3), np.array([0.0, 0.0, -approach]))


def expected_insertion(approach: float, finger_length: float) -> float:
    """Travel, m, from the pre-insertion pose until the finger stop face rests flush on the core front."""
    return approach + finger_length


def insertion_limit(expected: float, tolerance: float) -> float:
    """Travel limit, m, of the move until contact: the expected travel plus a margin beyond the tolerance."""
    return expected + INSERTION_MARGIN_FACTOR * tolerance


def classify_contact(contact: bool, distance: float, expected: float, tolerance: float) -> str:
    """What an insertion move found.

    Returns
    -------
    str
        ``'flush'`` contact within ``tolerance`` m of ``expected``; ``'early'`` contact before
        ``expected - tolerance`` (the fingers hit the core: misalignment); ``'late'`` contact
        beyond ``expected + tolerance`` or ``'none'`` (no contact at all): no reel where one was
        expected, or the wrong reel type.
    """
    if not contact:
        return "none"
    if distance < expected - tolerance:
        return "early"
    if distance > expected + tolerance:
        return "late"
    return "flush"


def pose_line_joints(kinematics: Kinematics, start2base: pin.SE3, end2base: pin.SE3, seed: np.ndarray,
                     frame: str = "tcp") -> np.ndarray:
    """IK along the straight line of ``frame`` from ``start2base`` to ``end2base`` (orientation slerped).

    Samples every ``LINE_STEP_M`` m of travel or ``LINE_STEP_RAD`` rad of turn, whichever gives
    more, each seeded with the previous solution; the first sample is ``start2base`` solved from
    ``seed`` (6,). This is the path a linear move takes, checked before it is commanded.

    Returns
    -------
    ndarray, shape (n, 6)
        Joints along the line, rad.

    Raises
    ------
    Unreachable
        A sample has no solution within the limits, or neighbouring solutions differ by more than
        ``MAX_JOINT_STEP`` rad (the arm would have to change branch: a singularity or a limit).
    """
    dp = end2base.translation - start2base.translation
    w = pin.log3(start2base.rotation.T @ end2base.rotation)
    n = max(1, int(np.ceil(np.linalg.norm(dp) / LINE_STEP_M)), int(np.ceil(np.linalg.norm(w) / LINE_STEP_RAD)))
    joints = [kinematics.ik(start2base, seed, frame=frame)]
    for k in range(1, n + 1):
        t = k / n
        target = pin.SE3(start2base.rotation @ pin.exp3(t * w), start2base.translation + t * dp)
        try:
            q = kinematics.ik(target, joints[-1], frame=frame)
        except Unreachable as exc:
            raise Unreachable(f"line unreachable at {t * 100:.0f}%: {exc}") from None
        if not kinematics.within_limits(q) or float(np.max(np.abs(q - joints[-1]))) > MAX_JOINT_STEP:
            raise Unreachable(f"line leaves the joint branch at {t * 100:.0f}% (a singularity or a joint limit)")
        joints.append(q)
    return np.array(joints)


def pile_front_depth(volume_min: np.ndarray, volume_max: np.ndarray, axis: np.ndarray) -> float:
    """Depth, m along the unit pile ``axis`` (3,), of the pile's front: the shallowest corner of the
    box of core centres ``[volume_min, volume_max]`` (3,). Every reel face lies deeper."""
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    lo, hi = np.asarray(volume_min, dtype=float), np.asarray(volume_max, dtype=float)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return float(np.min(corners @ a))


def path_clearance(kinematics: Kinematics, joints: np.ndarray, front_depth: float, reel2base: pin.SE3,
                   pile_axis: np.ndarray) -> str | None:
    """Why a sampled path (n, 6) would take the tool into the pile, or None when it stays clear.

    At every sample the TCP and the flange must be in front of the pile (depth along ``pile_axis``
    at most ``front_depth`` - ``PILE_CLEARANCE``) or inside the tunnel the picked reels left: within
    ``TUNNEL_RADIUS`` m of the core axis of ``reel2base``. Depths and the axis are in base.
    """
    a = np.asarray(pile_axis, dtype=float) / np.linalg.norm(pile_axis)
    c, z = reel2base.translation, reel2base.rotation[:, 2]
    for k, q in enumerate(joints):
        for name, p in (("TCP", kinematics.tcp2base(q).translation), ("flange", kinematics.flange2base(q).translation)):
            if float(np.dot(p, a)) <= front_depth - PILE_CLEARANCE:
                continue
            off = p - c
            if float(np.linalg.norm(off - np.dot(off, z) * z)) <= TUNNEL_RADIUS:
                continue
            return (f"the {name} would come within {(front_depth - float(np.dot(p, a))) * 1e3:.0f} mm of the pile front "
                    f"(or behind it) off the core axis, at {100.0 * k / max(len(joints) - 1, 1):.0f}% of the move")
    return None


def view_distance_in_front(reel2base: pin.SE3, distance: float, tcp2cam: pin.SE3, front_depth: float,
                           pile_axis: np.ndarray, x_hint: np.ndarray | None, up: np.ndarray,
                           tilt: float = REFINE_TILT) -> float:
    """The close-view distance, m: ``distance``, or farther when the TCP would otherwise stand less
    than ``STANDOFF`` in front of the pile (a front reel deep in the pile).

    ``tcp2cam`` is where the finger tips are in the camera frame. The TCP's depth along
    ``pile_axis`` is affine in the distance, so two evaluations give the distance that puts it
    exactly at the clearance.
    """
    a = np.asarray(pile_axis, dtype=float) / np.linalg.norm(pile_axis)

    def tcp_depth(d: float) -> float:
        return float(np.dot((refine_view(reel2base, d, x_hint, tilt=tilt, up=up) * tcp2cam).translation, a))

    allowed = front_depth - STANDOFF
    here = tcp_depth(distance)
    if here <= allowed:
        return float(distance)
    slope = tcp_depth(distance + 1.0) - here
    if slope >= 0.0:
        return float(distance)  # cannot back away along this view; the path check refuses it
    return float(distance + (allowed - here) / slope)


def staging_pose(pre2base: pin.SE3, front_depth: float, pile_axis: np.ndarray) -> pin.SE3:
    """The pre-insertion pose moved back along the core axis until the TCP is ``STANDOFF`` in front
    of the pile (or ``pre2base`` itself when it already is): where the approach enters the tunnel."""
    a = np.asarray(pile_axis, dtype=float) / np.linalg.norm(pile_axis)
    z = pre2base.rotation[:, 2]
    excess = float(np.dot(pre2base.translation, a)) - (front_depth - STANDOFF)
    if excess <= 0.0:
        return pre2base
    back = excess / max(float(np.dot(z, a)), 0.5)
    return pin.SE3(pre2base.rotation, pre2base.translation - back * z)


def plan_insertion(kinematics: Kinematics, reel2base: pin.SE3, seed: np.ndarray, approach: float,
                   finger_length: float, tolerance: float) -> InsertionPlan:
    """IK of the pre-insertion pose and of the whole insertion line, within the joint limits.

    The line runs from the pre-insertion pose along the core axis to the travel limit (see
    :func:`pose_line_joints`).

    Raises
    ------
    Unreachable
        Naming the pre-insertion pose or the first point of the line without a solution.
    """
    axis = reel2base.rotation[:, 2].copy()
    expected = expected_insertion(approach, finger_length)
    limit = insertion_limit(expected, tolerance)
    pre2base = pre_insertion_pose(reel2base, approach)
    try:
        kinematics.ik(pre2base, seed, frame="tcp")
    except Unreachable as exc:
        raise Unreachable(f"pre-insertion pose unreachable: {exc}") from None
    end2base = pin.SE3(pre2base.rotation, pre2base.translation + limit * axis)
    try:
        joints = pose_line_joints(kinematics, pre2base, end2base, seed)
    except Unreachable as exc:
        raise Unreachable(f"insertion {exc}") from None
    return InsertionPlan(reel2base, pre2base, joints[0], axis, expected, limit, joints)


def refine_view(reel2base: pin.SE3, distance: float, x_hint: np.ndarray | None = None,
                tilt: float = REFINE_TILT, up: np.ndarray = UP) -> pin.SE3:
    """Camera pose (``cam2base``) ``distance`` m from the core centre, looking at it.

    The viewing direction is the core axis tilted by ``tilt`` rad towards ``up`` (3,) in base (by
    default the camera above the axis, looking slightly down at the core): a circle seen 15..30 degrees off its
    normal gives two pose solutions far enough apart for the axis hint to pick, where a frontal
    view leaves the tilt unobservable. ``x_hint`` (3,) in base (the current camera x axis) fixes the
    roll about the optical axis so the wrist does not spin. With ``tilt`` 0 the camera looks along
    the axis.
    """
    axis = reel2base.rotation[:, 2]
    u = np.asarray(up, dtype=float) - np.dot(up, axis) * axis
    n = float(np.linalg.norm(u))
    u = u / n if n > 1e-9 else np.zeros(3)
    centre = reel2base.translation
    position = centre - distance * (np.cos(tilt) * axis - np.sin(tilt) * u)
    return frame_with_z(centre - position, position, x_hint)


def refine_distance(preferred: float, inner_diameter: float, outer_diameter: float, focal_px: float,
                    min_major_px: float, max_major_px: float, margin: float = REFINE_RANGE_MARGIN) -> float:
    """Camera distance, m, for the close view: ``preferred`` clipped so the core fits the recipe's range.

    Seen along its axis a core border of diameter D at distance d spans ``D * focal_px / d`` px; the
    inner border must stay above ``min_major_px`` and the outer one below ``max_major_px``, each with
    a relative ``margin``. When no distance satisfies both, ``preferred`` is returned unchanged.
    """
    lo = outer_diameter * focal_px / (max_major_px * (1.0 - margin))
    hi = inner_diameter * focal_px / (min_major_px * (1.0 + margin))
    return float(np.clip(preferred, lo, hi)) if lo <= hi else float(preferred)


def axis_hint_in_camera(axis2base: np.ndarray, cam2base: pin.SE3) -> np.ndarray:
    """The pile's taught insertion axis (3,) in base, expressed in the camera frame (unit, (3,))."""
    a = np.asarray(axis2base, dtype=float).reshape(3)
    v = cam2base.rotation.T @ a
    return v / np.linalg.norm(v)


def pile_check(reel2base: pin.SE3, volume_min: np.ndarray, volume_max: np.ndarray,
               axis2base: np.ndarray, max_axis_deviation: float = MAX_AXIS_DEVIATION) -> str | None:
    """Why an estimate cannot be a reel of this pile, or None when it can.

    The core centre must lie in the pile's box ``[volume_min, volume_max]`` (3,) in base and the
    core axis within ``max_axis_deviation`` rad of the pile's taught axis (3,) in base.
    """
    p = reel2base.translation
    lo, hi = np.asarray(volume_min, dtype=float), np.asarray(volume_max, dtype=float)
    if np.any(p < lo) or np.any(p > hi):
        return (f"core centre [{p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}] m lies outside the pile volume "
                f"[{lo[0]:.3f}, {lo[1]:.3f}, {lo[2]:.3f}]..[{hi[0]:.3f}, {hi[1]:.3f}, {hi[2]:.3f}] m")
    deviation = angle_between(reel2base.rotation[:, 2], axis2base)
    if deviation > max_axis_deviation:
        return (f"core axis deviates {np.rad2deg(deviation):.1f} deg from the pile axis "
                f"(limit {np.rad2deg(max_axis_deviation):.1f} deg)")
    return None


def estimate_disagreement(a2base: pin.SE3, b2base: pin.SE3, tol_lateral: float, tol_axial: float,
                          tol_rad: float) -> str | None:
    """Why two estimates of the same core disagree, or None when they agree.

    The centres are compared across the core axis of ``b2base`` (lateral, ``tol_lateral`` m: what
    decides whether the fingers enter the bore) and along it (axial, ``tol_axial`` m: the depth, the
    least observable component of a circle pose, which the insertion's contact check bounds
    anyway); the axes within ``tol_rad``. The rotation about the axis is free and ignored.
    """
    axis = b2base.rotation[:, 2]
    d = a2base.translation - b2base.translation
    axial = float(np.dot(d, axis))
    lateral = float(np.linalg.norm(d - axial * axis))
    angle = angle_between(a2base.rotation[:, 2], axis)
    if lateral > tol_lateral or abs(axial) > tol_axial or angle > tol_rad:
        return (f"estimates disagree by {lateral * 1e3:.1f} mm across the axis, {abs(axial) * 1e3:.1f} mm "
                f"along it and {np.rad2deg(angle):.2f} deg (tolerance {tol_lateral * 1e3:.1f} mm, "
                f"{tol_axial * 1e3:.1f} mm, {np.rad2deg(tol_rad):.2f} deg)")
    return None


def joint_move_timeout(q_from: np.ndarray, q_to: np.ndarray, speed: float, acceleration: float) -> float:
    """Timeout, s, for a joint move: twice the trapezoidal duration of the largest joint plus slack."""
    delta = float(np.max(np.abs(np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float))))
    return MOTION_TIMEOUT_FACTOR * (delta / speed + speed / acceleration) + MOTION_TIMEOUT_SLACK


def linear_move_timeout(distance: float, speed: float, acceleration: float) -> float:
    """Timeout, s, for a linear move of ``distance`` m: twice the trapezoidal duration plus slack."""
    return MOTION_TIMEOUT_FACTOR * (abs(distance) / speed + speed / acceleration) + MOTION_TIMEOUT_SLACK
