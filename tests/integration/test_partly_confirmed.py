"""Faint cores whose settled pose the tube's far end confirms only in part: a further pass from the pose, where it
passes every check and agrees, gives the pose the view pins better; where it is refused, the pose stands."""

import pytest

from vision import detect

from test_more_passes import _bench_outcome  # the benchmark's rendered views

pytestmark = pytest.mark.integration


def _without_further_pass_of(monkeypatch, partly_confirmed_required: bool | None):
    """:func:`vision.detect._fixed_point` for partly confirmed poses: none (None), or made a required one (True)."""
    fixed_point = detect._fixed_point

    def patched(first, *args, required=True, **kwargs):
        if required:
            return fixed_point(first, *args, **kwargs)
        if partly_confirmed_required is None:
            return first, ""
        return fixed_point(first, *args, required=True, **kwargs)

    monkeypatch.setattr(detect, "_fixed_point", patched)


def test_a_further_pass_corrects_a_partly_confirmed_pose(monkeypatch):
    # benchmark set 17, envelope view 245: RBrown's settled pose, 1.8 deg off the axis, is confirmed by the far end
    # on 9 % of its rim; the pass from where it puts the inner border passes, agrees and has the smaller spread
    det, outcome = _bench_outcome(245, 17, "envelope")
    assert det.found and outcome == "success", det.reason
    _without_further_pass_of(monkeypatch, None)
    assert _bench_outcome(245, 17, "envelope")[1] == "inaccurate"


def test_a_partly_confirmed_pose_whose_further_pass_is_refused_stands(monkeypatch):
    # benchmark set 11, envelope view 146: RBrown's settled pose, 0.55 deg off, confirmed by the far end on 12 % of
    # its rim; the pass from it is refused (its outer border's own axis 1.5 deg off the two borders'): the pose
    # stands, where a pass required of it (as of a provisional pose) would lose the view
    det, outcome = _bench_outcome(146, 11, "envelope")
    assert det.found and det.method == "rbrown" and outcome == "success", det.reason
    _without_further_pass_of(monkeypatch, True)
    det = _bench_outcome(146, 11, "envelope")[0]
    assert not det.found and "refused on a further pass" in det.reason
