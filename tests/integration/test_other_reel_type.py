"""An envelope core with a neighbouring pile's paper reel in view: the paper core, refused for its winding (another
reel type's), does not refuse the view when the envelope pose passes a further pass, and does when it does not."""

import pytest

from vision import detect

from test_more_passes import _bench_outcome  # the benchmark's rendered views

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("seed, index", [(7, 209), (15, 95)])
def test_a_pose_beside_another_reel_types_core_is_found_when_a_further_pass_confirms_it(monkeypatch, seed, index):
    # 7/209: the paper core some 450 mm off, refused for its winding (brightness ratio 1.76); 15/95: the same, and
    # the paper core's ellipse read as its inner border (10 % nearer on its ray) refused for no dark hole
    det, outcome = _bench_outcome(index, seed, "envelope")
    assert det.found, det.reason
    assert outcome == "success"
    monkeypatch.setattr(detect, "_past_other_cores", lambda best, others, *args: (None, "another core"))  # main
    det = _bench_outcome(index, seed, "envelope")[0]
    assert not det.found and "another core" in det.reason


def test_a_pose_beside_another_reel_types_core_whose_further_pass_is_refused_is_not_accepted(monkeypatch):
    # benchmark set 15, envelope view 224: the pose is 5.4 mm off along the view; the further pass from it is
    # refused (its distance uncertain by 4.7 mm)
    det = _bench_outcome(224, 15, "envelope")[0]
    assert not det.found
    assert "another reel type's; a pose of weaker evidence is refused on a further pass" in det.reason
    monkeypatch.setattr(detect, "_fixed_point", lambda first, *args: (first, ""))  # no further pass
    assert _bench_outcome(224, 15, "envelope")[1] == "inaccurate"
