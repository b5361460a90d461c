"""A faint candidate refused at first, refined again from its two-border fit (further passes)."""

import numpy as np
import pytest

from bench import metrics
from bench.views import make_view, occluders_for
from fakes.camera import true_camera_model
from fakes.render import render
from motion.pose import se3_from_ur
import vision.detect as detect
from vision.detect import METHODS, MAX_CANDIDATES, _evaluate, detect_core
from vision.edges import WorkImage
from vision.recipes import builtin_recipe

MODEL = true_camera_model()


def _bench_view(index: int, seed: int = 2026, kind: str = "envelope"):
    """View ``index`` (of reel type ``kind``) of the benchmark's set ``seed``, rendered as ``make bench`` renders it."""
    args, meta = make_view(index, kind, seed * 100_003 + index, MODEL)
    image = render(args["scene"], args["cam2base"], MODEL, np.random.default_rng(args["render_seed"]),
                   exposure=args["exposure"], blur_px=args["blur_px"], motion_blur_px=args["motion_blur_px"],
                   noise=args["noise"], occluders=[o for s in args["occluder_seeds"] for o in occluders_for(s, MODEL)])
    return image, se3_from_ur(meta["reel2cam"]), np.asarray(meta["axis_hint"])


def _bench_outcome(index: int, seed: int, kind: str):
    """:func:`vision.detect.detect_core` on :func:`_bench_view`'s view with ``kind``'s built-in recipe: the
    Detection and its outcome (:func:`bench.metrics.classify`; None when nothing was found)."""
    image, truth, hint = _bench_view(index, seed, kind)
    det = detect_core(image, builtin_recipe(kind), MODEL, hint)
    return det, (metrics.classify(True, metrics.pose_errors(truth, det.reel2cam)) if det.found else None)


@pytest.mark.parametrize("seed, index", [(8, 110), (11, 89)])
def test_a_candidate_refused_at_first_is_found_by_a_further_pass(seed, index):
    image, truth, hint = _bench_view(index, seed)
    recipe = builtin_recipe("envelope")
    det = detect_core(image, recipe, MODEL, hint)
    assert det.found, det.reason
    est = det.reel2cam
    axis = np.rad2deg(np.arccos(np.clip(est.rotation[:, 2] @ truth.rotation[:, 2], -1.0, 1.0)))
    assert axis <= 1.0
    assert np.linalg.norm(est.translation - truth.translation) <= 0.005
    # the first pass alone refuses every candidate of the method that found the core
    work = WorkImage.of(image)
    image_f = image.astype(np.float32)
    for cand in METHODS[det.method](work, recipe)[:MAX_CANDIDATES]:
        accepted, why, _ = _evaluate(cand, det.method, image_f, MODEL, recipe, hint, [])
        assert accepted is None and why


def test_further_passes_end_where_another_candidates_passes_met(monkeypatch):
    """The passes' starts of a view are shared: a second candidate whose passes reach a start already
    made stops there (the same start refines as it did)."""
    image, truth, hint = _bench_view(110, 8)
    recipe = builtin_recipe("envelope")
    image_f = image.astype(np.float32)
    cand = METHODS["hough"](WorkImage.of(image), recipe)[0]
    calls = []
    real = detect._evaluate
    monkeypatch.setattr(detect, "_evaluate", lambda *a, **k: calls.append(1) or real(*a, **k))
    passes = []
    first = detect.evaluate_candidate(cand, "hough", image_f, MODEL, recipe, hint, [], passes=passes)
    alone = len(calls)
    again = detect.evaluate_candidate(cand, "hough", image_f, MODEL, recipe, hint, [], passes=passes)
    assert alone > 1 and passes  # further passes were made, and their starts kept
    assert len(calls) - alone == 1  # the same candidate again: its first pass only
    assert first[0] is not None and again[0] is None  # found by a further pass, which is not made twice


def test_a_candidate_refused_for_its_winding_gets_no_further_pass(monkeypatch):
    """Another reel type's winding round the core stays so on every pass of the same core."""
    image, truth, hint = _bench_view(44, 15)
    recipe = builtin_recipe("envelope")
    cand = METHODS["hough"](WorkImage.of(image), recipe)[0]
    calls = []
    real = detect._evaluate
    monkeypatch.setattr(detect, "_evaluate", lambda *a, **k: calls.append(1) or real(*a, **k))
    accepted, why = detect.evaluate_candidate(cand, "hough", image.astype(np.float32), MODEL, recipe, hint, [])
    assert accepted is None and "winding" in why
    assert len(calls) == 1
