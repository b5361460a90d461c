"""The cell's workspace limits: the box, the points of the arm it checks, and the config that sets it."""

import numpy as np
import pinocchio as pin
import pytest

from cell.config import MotionConfig
from motion.joint_path import joint_move_samples
from motion.kinematics import Kinematics
from motion.workspace import Workspace
from pydantic import ValidationError

KIN = Kinematics.nominal("UR5e", tcp2flange=pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.2])))
Q = np.array([0.0, -1.2, 1.4, -1.8, -1.57, 0.0])


def test_outside_names_the_axis_and_the_limit():
    box = Workspace(np.array([-1.0, -1.0, -0.4]), np.array([1.0, 1.0, 1.0]))
    assert box.outside(np.array([0.0, 0.0, 0.0])) is None
    assert box.outside(np.array([0.0, 0.0, -0.5])) == "z -0.500 m below -0.400 m"
    assert box.outside(np.array([1.2, 0.0, 0.0])) == "x +1.200 m above +1.000 m"


def test_a_box_upside_down_is_refused():
    with pytest.raises(ValueError, match="below upper"):
        Workspace(np.array([0.0, 0.0, 1.0]), np.array([1.0, 1.0, 0.5]))


def _checked_points(q):
    origins = KIN.origins(q)
    return {"elbow": origins[2], "wrist": origins[4], "flange": KIN.flange2base(q).translation,
            "TCP": KIN.tcp2base(q).translation}


@pytest.mark.parametrize("seed", range(12))
def test_the_lowest_point_is_the_one_named_under_a_floor_just_above_it(seed):
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, 6)
    points = _checked_points(q)
    lowest = min(points, key=lambda k: points[k][2])
    floor = float(points[lowest][2]) + 1e-3
    assert sorted(p[2] for p in points.values())[1] > floor, "test pose: two points at one height"
    why = Workspace(np.array([-5.0, -5.0, floor]), np.array([5.0, 5.0, 5.0])).path_violation(KIN, q[None, :])
    assert why is not None and why.startswith(f"the {lowest} would leave the cell's workspace (z ")


def test_joint_origins_are_the_dh_chain():
    origins = KIN.origins(np.zeros(6))
    np.testing.assert_allclose(origins[0], [0.0, 0.0, 0.0], atol=1e-12)  # joint 1 at the base
    np.testing.assert_allclose(origins[1], [0.0, 0.0, KIN.dh.d[0]], atol=1e-12)  # shoulder lift at d1
    np.testing.assert_allclose(origins[2][[0, 2]], [KIN.dh.a[1], KIN.dh.d[0]], atol=1e-12)  # elbow a2 out


def test_a_joint_move_is_checked_along_its_path_not_only_at_its_ends():
    """The base joint swings the outstretched arm (along -x at q1 = 0) through its farthest -x between
    two nearer ends."""
    q_a = np.array([-1.0, -0.3, 0.3, -1.57, -1.57, 0.0])
    q_b = np.array([1.0, -0.3, 0.3, -1.57, -1.57, 0.0])
    path = joint_move_samples(q_a, q_b)
    far = min(min(p[0] for p in _checked_points(q).values()) for q in path)
    ends = min(min(p[0] for p in _checked_points(q).values()) for q in (q_a, q_b))
    assert far < ends - 0.05
    box = Workspace(np.array([(far + ends) / 2.0, -5.0, -5.0]), np.array([5.0, 5.0, 5.0]))
    assert box.path_violation(KIN, np.array([q_a, q_b])) is None  # the ends alone are inside
    why = box.path_violation(KIN, path)
    assert why is not None and "would leave the cell's workspace (x " in why and "% of the move" in why


def test_config_sets_both_limits_or_neither():
    assert MotionConfig().workspace() is None
    box = MotionConfig(workspace_min_m=(-1, -1, -0.4), workspace_max_m=(1, 1, 1)).workspace()
    np.testing.assert_allclose(box.lower, [-1, -1, -0.4])
    with pytest.raises(ValidationError, match="go together"):
        MotionConfig(workspace_min_m=(-1, -1, -0.4))
    with pytest.raises(ValidationError, match="below"):
        MotionConfig(workspace_min_m=(-1, -1, 2.0), workspace_max_m=(1, 1, 1))
