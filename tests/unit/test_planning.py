"""Pick geometry: pre-insertion pose, insertion line IK, refine view, pile and consistency checks."""

import numpy as np
import pinocchio as pin
import pytest

from cell import planning
from cell.errors import Unreachable
from motion.joint_path import JOINT_PATH_STEP, joint_move_samples
from motion.kinematics import Kinematics
from motion.pose import angle_between, frame_with_z, se3_from_rt

TCP2FLANGE = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.20]))
SEED = np.array([-0.017, -1.262, 2.682, -1.42, -4.73, 3.142])


@pytest.fixture(scope="module")
def kin():
    return Kinematics.nominal("UR5e", TCP2FLANGE)


def reel_at(p, axis=(-1.0, 0.0, 0.0)):
    return frame_with_z(np.array(axis), np.array(p), np.array([0.0, 0.0, -1.0]))


def test_pre_insertion_pose_is_approach_in_front_on_the_axis():
    reel = reel_at([-0.7, -0.13, 0.15], axis=(-0.9, 0.1, 0.2))
    pre = planning.pre_insertion_pose(reel, 0.10)
    axis = reel.rotation[:, 2]
    np.testing.assert_allclose(pre.translation, reel.translation - 0.10 * axis, atol=1e-12)
    np.testing.assert_allclose(pre.rotation, reel.rotation, atol=1e-12)


def test_expected_insertion_and_contact_classes():
    expected = planning.expected_insertion(0.10, 0.06)
    assert expected == pytest.approx(0.16)
    tol = 0.006
    assert planning.insertion_limit(expected, tol) > expected + tol
    assert planning.classify_contact(True, 0.161, expected, tol) == "flush"
    assert planning.classify_contact(True, 0.10, expected, tol) == "early"
    assert planning.classify_contact(True, 0.168, expected, tol) == "late"
    assert planning.classify_contact(False, 0.172, expected, tol) == "none"


def test_plan_insertion_follows_the_line(kin):
    reel = reel_at([-0.7, -0.13, 0.15])
    plan = planning.plan_insertion(kin, reel, SEED, 0.10, 0.06, 0.006)
    assert plan.expected == pytest.approx(0.16)
    assert plan.line_joints.shape[0] >= plan.max_distance / planning.LINE_STEP_M
    np.testing.assert_allclose(kin.tcp2base(plan.q_pre).translation, plan.pre2base.translation, atol=1e-5)
    end = kin.tcp2base(plan.line_joints[-1])
    np.testing.assert_allclose(end.translation, plan.pre2base.translation + plan.max_distance * plan.axis, atol=1e-5)
    steps = np.max(np.abs(np.diff(plan.line_joints, axis=0)), axis=1)
    assert np.all(steps < planning.MAX_JOINT_STEP)
    assert all(kin.within_limits(q) for q in plan.line_joints)


def test_plan_insertion_unreachable_names_the_problem(kin):
    far = reel_at([-2.5, -0.13, 0.15])
    with pytest.raises(Unreachable, match="pre-insertion"):
        planning.plan_insertion(kin, far, SEED, 0.10, 0.06, 0.006)


def test_plan_insertion_line_leaving_the_workspace(kin):
    # pre-insertion pose barely reachable at the edge of the workspace, the line goes beyond it
    reach = 0.425 + 0.3922 + 0.20 + 0.0996  # rough outer reach along the forearm plus TCP
    edge = reel_at([-(reach - 0.02), -0.13, 0.16], axis=(-1.0, 0.0, 0.0))
    kin.ik(planning.pre_insertion_pose(edge, 0.10), SEED)  # precondition: the pre-insertion pose is reachable
    with pytest.raises(Unreachable, match="insertion line"):
        planning.plan_insertion(kin, edge, SEED, 0.10, 0.06, 0.006)


def test_refine_view_looks_at_the_centre_from_above_the_axis():
    reel = reel_at([-0.7, -0.13, 0.15], axis=(-0.95, 0.05, 0.1))
    hint = np.array([0.0, 1.0, 0.0])
    cam = planning.refine_view(reel, 0.35, hint)
    centre_in_cam = cam.actInv(reel.translation)
    np.testing.assert_allclose(centre_in_cam, [0.0, 0.0, 0.35], atol=1e-12)
    assert angle_between(cam.rotation[:, 2], reel.rotation[:, 2]) == pytest.approx(planning.REFINE_TILT, abs=1e-9)
    assert cam.translation[2] > reel.translation[2]  # above the axis, looking down at the core
    assert cam.rotation[:, 0] @ hint > 0.9  # roll kept near the hint
    np.testing.assert_allclose(cam.rotation.T @ cam.rotation, np.eye(3), atol=1e-12)
    frontal = planning.refine_view(reel, 0.35, hint, tilt=0.0)
    assert angle_between(frontal.rotation[:, 2], reel.rotation[:, 2]) < 1e-9


def test_axis_hint_in_camera():
    cam2base = se3_from_rt(np.array([0.3, -0.2, 0.5]), np.array([0.1, 0.2, 0.3]))
    axis = np.array([1.0, 0.0, 0.1])
    hint = planning.axis_hint_in_camera(axis, cam2base)
    np.testing.assert_allclose(cam2base.rotation @ hint, axis / np.linalg.norm(axis), atol=1e-12)


def test_pile_check_volume_and_axis():
    lo, hi = np.array([-0.8, -0.2, 0.1]), np.array([-0.6, -0.05, 0.2])
    axis = np.array([-1.0, 0.0, 0.0])
    assert planning.pile_check(reel_at([-0.7, -0.13, 0.15]), lo, hi, axis) is None
    assert "outside the pile volume" in planning.pile_check(reel_at([-0.7, -0.13, 0.25]), lo, hi, axis)
    tilted = reel_at([-0.7, -0.13, 0.15], axis=(-1.0, 0.0, np.tan(np.deg2rad(12.0))))
    assert "deviates" in planning.pile_check(tilted, lo, hi, axis)


def test_estimate_disagreement_lateral_axial_and_axis():
    a = reel_at([-0.7, -0.13, 0.15])
    rolled = a * se3_from_rt(np.array([0.0, 0.0, 1.2]), np.zeros(3))
    assert planning.estimate_disagreement(a, rolled, 0.004, 0.006, 0.035) is None
    across = pin.SE3(a.rotation, a.translation + np.array([0.0, 0.005, 0.0]))  # axis is -x
    assert "5.0 mm across" in planning.estimate_disagreement(a, across, 0.004, 0.006, 0.035)
    along = pin.SE3(a.rotation, a.translation + np.array([0.005, 0.0, 0.0]))
    assert planning.estimate_disagreement(a, along, 0.004, 0.006, 0.035) is None  # depth within 6 mm
    deeper = pin.SE3(a.rotation, a.translation + np.array([0.008, 0.0, 0.0]))
    assert "8.0 mm along" in planning.estimate_disagreement(a, deeper, 0.004, 0.006, 0.035)
    tilted = a * se3_from_rt(np.array([0.05, 0.0, 0.0]), np.zeros(3))
    assert planning.estimate_disagreement(a, tilted, 0.004, 0.006, 0.035) is not None


def test_motion_timeouts_grow_with_the_move():
    short = planning.joint_move_timeout(np.zeros(6), np.full(6, 0.1), 1.0, 1.4)
    long = planning.joint_move_timeout(np.zeros(6), np.full(6, 2.0), 1.0, 1.4)
    assert long > short > 2.0 * 0.1
    assert planning.linear_move_timeout(0.5, 0.25, 1.2) > 2.0 * 0.5 / 0.25


def test_refine_distance_keeps_the_core_inside_the_recipe_range():
    f = 3480.0
    # paper: 0.35 m already gives 765..845 px inside 400..1100 px
    assert planning.refine_distance(0.35, 0.077, 0.085, f, 400.0, 1100.0) == pytest.approx(0.35)
    # tags at 0.35 m would span 1650 px: moved back until the outer border fits below 1400 px
    d = planning.refine_distance(0.35, 0.158, 0.166, f, 1000.0, 1400.0)
    assert 0.166 * f / d < 1400.0 and 0.158 * f / d > 1000.0 and d > 0.35
    # envelope: moved closer until the inner border exceeds 1000 px
    d = planning.refine_distance(0.35, 0.077, 0.085, f, 1000.0, 1400.0)
    assert 0.077 * f / d > 1000.0 and 0.085 * f / d < 1400.0 and d < 0.35
    # impossible range: the preferred distance
    assert planning.refine_distance(0.35, 0.077, 0.085, f, 2000.0, 2100.0) == 0.35


def test_pose_line_joints_follow_a_turning_line(kin):
    start = kin.tcp2base(SEED)
    end = pin.SE3(start.rotation @ pin.exp3(np.array([0.0, 0.3, 0.0])), start.translation + np.array([0.05, 0.1, 0.0]))
    joints = planning.pose_line_joints(kin, start, end, SEED)
    assert joints.shape[0] >= 0.3 / planning.LINE_STEP_RAD
    n = len(joints) - 1
    mid = kin.tcp2base(joints[n // 2])
    t = (n // 2) / n
    np.testing.assert_allclose(mid.translation, (1 - t) * start.translation + t * end.translation, atol=1e-6)
    last = kin.tcp2base(joints[-1])
    np.testing.assert_allclose(last.translation, end.translation, atol=1e-5)
    with pytest.raises(Unreachable, match="line"):
        planning.pose_line_joints(kin, start, pin.SE3(start.rotation, np.array([-2.0, 0.0, 0.2])), SEED)


def test_pile_front_and_staging_pose():
    axis = np.array([-1.0, 0.0, 0.0])
    front = planning.pile_front_depth(np.array([-0.8, -0.2, 0.1]), np.array([-0.6, -0.05, 0.2]), axis)
    assert front == pytest.approx(0.6)  # the box's shallowest corner along the axis
    deep = reel_at([-0.75, -0.13, 0.15])
    pre = planning.pre_insertion_pose(deep, 0.10)  # depth 0.65: behind the front
    staging = planning.staging_pose(pre, front, axis)
    assert float(staging.translation @ axis) == pytest.approx(front - planning.STANDOFF)
    np.testing.assert_allclose(np.cross(staging.translation - deep.translation, axis), 0.0, atol=1e-12)
    shallow = planning.pre_insertion_pose(reel_at([-0.62, -0.13, 0.15]), 0.10)
    assert planning.staging_pose(shallow, front, axis) is shallow


def test_path_clearance_allows_front_and_tunnel_only(kin):
    axis = np.array([-1.0, 0.0, 0.0])
    reel = reel_at([-0.7, -0.13, 0.15])
    pre = planning.pre_insertion_pose(reel, 0.10)
    q_pre = kin.ik(pre, SEED)
    # the pre-insertion pose lies on the axis behind a front at 0.55 m: inside the tunnel, clear
    assert planning.path_clearance(kin, q_pre[None], 0.55, reel, axis) is None
    # 5 cm off the axis at the same depth: in the pile
    off = kin.ik(pin.SE3(pre.rotation, pre.translation + np.array([0.0, 0.05, 0.0])), q_pre)
    assert "pile front" in planning.path_clearance(kin, off[None], 0.55, reel, axis)
    # with the front deeper than the flange and the TCP, anything is clear
    assert planning.path_clearance(kin, off[None], 0.80, reel, axis) is None
    samples = joint_move_samples(q_pre, off)
    np.testing.assert_allclose(samples[0], q_pre)
    np.testing.assert_allclose(samples[-1], off)
    assert np.max(np.abs(np.diff(samples, axis=0))) <= JOINT_PATH_STEP + 1e-12


def test_view_distance_backs_off_for_deep_reels():
    axis = np.array([-1.0, 0.0, 0.0])
    tcp2cam = pin.SE3(np.eye(3), np.array([0.0, -0.07, 0.16]))
    deep = reel_at([-0.9, -0.13, 0.15])
    d = planning.view_distance_in_front(deep, 0.35, tcp2cam, 0.6, axis, None, planning.UP)
    cam = planning.refine_view(deep, d, None)
    assert d > 0.35
    assert float((cam * tcp2cam).translation @ axis) == pytest.approx(0.6 - planning.STANDOFF, abs=1e-9)
    near = reel_at([-0.65, -0.13, 0.15])
    assert planning.view_distance_in_front(near, 0.35, tcp2cam, 0.6, axis, None, planning.UP) == 0.35
