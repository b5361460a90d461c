"""Tag cores whose border the partners' edges cannot tell: the tube's far rim tells it, and vetoes a wrong one."""

import numpy as np
import pytest

from vision import detect

from test_more_passes import _bench_outcome  # the benchmark's rendered views

pytestmark = pytest.mark.integration


# benchmark (set, view): the annulus as dark as the lit tube wall inside it (and a post across the core), the
# inner partner's edge too weak to tell the outer border (inner partner 0.05 / 0.20, outer partner 0.01 / 0.07)
@pytest.mark.parametrize("seed, index", [(14, 109), (12, 115)])
def test_a_border_the_edges_cannot_tell_is_told_by_the_far_rim(seed, index, monkeypatch):
    det, outcome = _bench_outcome(index, seed, "tags")
    assert det.found, det.reason
    assert outcome == "success"
    monkeypatch.setattr(detect, "border_by_far_rim", lambda *a: None)  # the edges alone: main before this
    assert not _bench_outcome(index, seed, "tags")[0].found


def test_the_far_rim_vetoes_the_border_the_edges_tell_wrongly():
    # benchmark set 15, view 157: a contour between the borders whose edges tell the inner border; taken so,
    # the pose was 27 mm off along the axis (main before the far rim's veto reported it, inaccurate)
    det, outcome = _bench_outcome(157, 15, "tags")
    assert det.found, det.reason
    assert outcome == "success"


def test_a_wrong_candidate_of_the_core_vetoed_is_not_another_core():
    # benchmark set 16, view 115: a second candidate of the same core, 5 px inside the outer border, that the
    # edges told as the inner border, reached a pose 20 mm away: "another core is in view" before the veto
    det, outcome = _bench_outcome(115, 16, "tags")
    assert det.found, det.reason
    assert outcome == "success"


def test_a_pose_whose_border_the_far_rim_told_must_put_the_far_rim_on_its_steps(monkeypatch):
    # benchmark set 2026, view 145 (close up): an ellipse between the borders, which neither partner's edge
    # shows, is told as the outer border by the far rim's scale; its pose, 2.3 deg off, puts the far rim's
    # steps 3.0 px RMS off, the true border's 0.4 px
    det, outcome = _bench_outcome(145, 2026, "tags")
    assert det.found, det.reason
    assert outcome == "success"
    monkeypatch.setattr(detect, "FAR_TOLD_MISS_PX", np.inf)  # unconfirmed, it is a second core
    det = _bench_outcome(145, 2026, "tags")[0]
    assert not det.found and "2 different cores" in det.reason
