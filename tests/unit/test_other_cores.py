"""Other cores in view of a faint core's accepted pose (:func:`vision.detect._past_other_cores`): only cores of
another reel type, and the readings of their ellipse as the other border, leave the pose to a further pass."""

import dataclasses

import numpy as np
import pytest

from motion.pose import frame_with_z
from vision import detect
from vision.circle_pose import PoseSpread
from vision.detect import SeenCore, _past_other_cores
from vision.ellipse import Ellipse
from vision.gating import Accepted
from vision.recipes import builtin_recipe

BEST = Accepted("hough", "outer", Ellipse((1000.0, 800.0), (300.0, 250.0), 0.0),
                frame_with_z(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.6])), PoseSpread(0.001, 1e-4, 5e-4))
PAPER = np.array([0.40, 0.0, 0.80])  # a neighbouring pile's reel, some 450 mm off
AS_INNER = 0.9 * PAPER               # its ellipse read as the other border: on its viewing ray, 10 % nearer


@pytest.fixture
def further(monkeypatch):
    """The further pass (:func:`vision.detect._fixed_point`) faked: it confirms, and the calls are recorded."""
    calls = []
    monkeypatch.setattr(detect, "_fixed_point", lambda first, *args: calls.append(first) or (first, ""))
    return calls


def _past(others, recipe=builtin_recipe("envelope"), best=BEST):
    return _past_other_cores(best, others, "hough", True, np.zeros((4, 4)), None, recipe, None)


def test_another_reel_types_core_and_its_other_border_reading_leave_the_pose_to_a_further_pass(further):
    best, why = _past([SeenCore(PAPER, other_type=True), SeenCore(AS_INNER)])
    assert best is BEST and why == ""
    assert further == [BEST]


def test_a_core_not_refused_for_its_winding_off_every_such_ray_keeps_the_doubt(further):
    off_ray = AS_INNER + np.array([0.0, 0.01, 0.0])  # 10 mm across the paper core's ray
    best, why = _past([SeenCore(PAPER, other_type=True), SeenCore(off_ray)])
    assert best is None and "another core is in view" in why
    assert _past([SeenCore(PAPER)])[0] is None
    assert further == []


def test_strong_borders_keep_the_doubt(further):
    assert _past([SeenCore(PAPER, other_type=True)], builtin_recipe("tags"))[0] is None
    assert further == []


def test_a_refused_further_pass_refuses_the_pose(monkeypatch):
    monkeypatch.setattr(detect, "_fixed_point", lambda first, *args: (None, "refused on a further pass: why"))
    best, why = _past([SeenCore(PAPER, other_type=True)])
    assert best is None and "another reel type's; refused on a further pass: why" in why


def test_a_provisional_pose_has_had_its_further_pass(further):
    provisional = dataclasses.replace(BEST, provisional=True)
    assert _past([SeenCore(PAPER, other_type=True)], best=provisional)[0] is provisional
    assert further == []
