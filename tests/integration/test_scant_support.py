"""Tag cores whose refined border's edge support is just under the recipe's limit: their pose must be confirmed by
the tube's far end."""

import numpy as np
import pytest

from vision import detect

from test_more_passes import _bench_outcome  # the benchmark's rendered views

pytestmark = pytest.mark.integration


def test_a_core_of_scant_support_whose_far_end_confirms_it_is_found(monkeypatch):
    # benchmark set 17, view 208 (close up, out of frame): every method's refined outer border shows on 39 % of
    # its normals (limit 40 %); its pose puts the far rim on its step on all of it
    det, outcome = _bench_outcome(208, 17, "tags")
    assert det.found, det.reason
    assert outcome == "success"
    monkeypatch.setattr(detect, "SCANT_SUPPORT_SHORTFALL", 0.0)  # the limit alone: main before this
    det = _bench_outcome(208, 17, "tags")[0]
    assert not det.found and "edge support 39% below 40%" in det.reason


def test_a_candidate_of_scant_support_the_far_end_does_not_confirm_is_refused(monkeypatch):
    # benchmark set 17, view 100: an RBrown candidate of 39 % support that the partners' edges tell as the inner
    # border passes every other check, 2.0 deg and 8.1 mm off; the far end shows on 21 % of where it puts it.
    # Refused, it is no core in view: the method's coreless candidates are grown outwards to the true outer border
    det, outcome = _bench_outcome(100, 17, "tags")
    assert det.found, det.reason
    assert outcome == "success"
    monkeypatch.setattr(detect, "SCANT_FAR_END_SHARE", 0.0)  # not confirmed, only not contradicted
    assert _bench_outcome(100, 17, "tags")[1] == "inaccurate"
