"""The working copies of an image: the 480p copy for the edge methods, the coarse copy for contours."""

import numpy as np

import cv2
import pytest

from vision.edges import WORK_ROWS, WorkImage, area_resized, block_mean_halved


def _image(h=1544, w=2064, seed=3):
    return np.random.default_rng(seed).integers(0, 256, size=(h, w), dtype=np.uint8)


def test_coarse_copy_is_the_block_mean_over_an_integer_factor():
    img = _image()
    work = WorkImage.of(img)
    k = work.coarse_factor
    assert k == 4 and work.coarse.shape == (1544 // 4, 2064 // 4)
    blocks = img[: 1544 // k * k, : 2064 // k * k].reshape(1544 // k, k, 2064 // k, k).mean(axis=(1, 3))
    assert np.abs(work.coarse.astype(float) - blocks).max() <= 0.5 + 1e-9


@pytest.mark.parametrize("k", [4, 6, 8])
def test_coarse_copy_of_an_even_factor_is_opencvs_area_resize_pixel_for_pixel(k):
    rng = np.random.default_rng(k)
    h, w = 1544 // k * k, 2064 // k * k
    # noise, and steps of a few grey levels: every rounding case of the mean (ties included)
    for img in (_image(h, w, seed=k), (rng.integers(0, 4, (h, w)) + 64 * rng.integers(0, 4, (h, w))).astype(np.uint8)):
        expected = cv2.resize(img, (w // k, h // k), interpolation=cv2.INTER_AREA)
        assert np.array_equal(block_mean_halved(img.astype(np.float32), k), expected)
    if k == 4:  # the camera's 2064 x 1544 image: the coarse copy is made so
        assert np.array_equal(WorkImage.of(img).coarse, expected)


def test_coarse_copy_leaves_out_a_partial_last_block():
    img = _image(1003, 1501)
    work = WorkImage.of(img)
    assert work.coarse_factor == 3 and work.coarse.shape == (1003 // 3, 1501 // 3)
    assert np.isclose(float(work.coarse[0, 0]), img[:3, :3].mean(), atol=0.5)


def test_small_copy_has_work_rows_and_the_scale_maps_to_it():
    img = _image()
    work = WorkImage.of(img)
    assert work.small.shape[0] == WORK_ROWS
    assert np.isclose(work.scale * img.shape[0], WORK_ROWS)
    small_img = _image(400, 600)
    assert WorkImage.of(small_img).small is small_img and WorkImage.of(small_img).coarse is small_img


@pytest.mark.parametrize("shape", [(1544, 2064), (1200, 1600), (1003, 1501)])
def test_small_copy_is_opencvs_area_resize_pixel_for_pixel(shape):
    h, w = shape
    rng = np.random.default_rng(h)
    # noise, smooth shading and hard steps: every rounding case of the area weights
    shading = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 9.0)
    img = np.clip(255 * (shading - shading.min()) / np.ptp(shading) + rng.normal(0, 3, (h, w)), 0, 255).astype(np.uint8)
    img[h // 3: h // 2, w // 5: w // 2] = 250
    work = WorkImage.of(img)
    size = (round(w * work.scale), WORK_ROWS)
    assert np.array_equal(work.small, cv2.resize(img, size, interpolation=cv2.INTER_AREA))
    assert np.array_equal(area_resized(_image(h, w).astype(np.float32), size),
                          cv2.resize(_image(h, w), size, interpolation=cv2.INTER_AREA))


def test_float_copy_is_the_image_as_float32_made_in_the_background_or_on_demand():
    img = _image()
    for work in (WorkImage.of(img), WorkImage(img)):  # started by `of` in the background; else made on first use
        copy = work.full_float
        assert copy.dtype == np.float32 and np.array_equal(copy, img.astype(np.float32))
        assert work.full_float is copy


def test_float_copy_is_made_in_a_forked_child_too():
    import multiprocessing

    img = _image(40, 60)
    assert WorkImage.of(img).full_float.shape == (40, 60)  # the parent's background thread is running
    ctx = multiprocessing.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=lambda: send.send(bool(np.array_equal(WorkImage.of(img).full_float, img))))
    child.start()
    answered = recv.poll(20.0)
    child.join(1.0)
    if child.is_alive():
        child.kill()
    assert answered and recv.recv()


def test_a_cached_result_is_made_once_per_key():
    work = WorkImage.of(_image(40, 60))
    made = []
    first = work.cached(("a", 1), lambda: made.append(1) or [1, 2])
    assert work.cached(("a", 1), lambda: made.append(1) or [3]) is first and made == [1]
    assert work.cached(("a", 2), lambda: made.append(1) or [3]) == [3] and made == [1, 1]


def test_edges_do_not_depend_on_opencvs_thread_count():
    import cv2

    from vision.edges import extract_edges

    rng = np.random.default_rng(7)
    small = cv2.GaussianBlur(rng.integers(0, 256, size=(480, 640)).astype(np.uint8), (0, 0), 8.0)
    small = cv2.normalize(small, None, 0, 255, cv2.NORM_MINMAX)
    threads = cv2.getNumThreads()
    try:
        skeletons = []
        for n in (1, 2):
            cv2.setNumThreads(n)
            skeletons.append(extract_edges(small, 1.0, 10.0, 10_000).skeleton)  # every percentile tried
    finally:
        cv2.setNumThreads(threads)
    assert skeletons[0].any() and np.array_equal(skeletons[0], skeletons[1])


def test_fragments_are_the_skeletons_pieces_between_junctions_longest_first():
    from vision.edges import _fragments

    skel = np.zeros((60, 80), bool)
    skel[10, 5:45] = True    # a line of 40 px ...
    skel[11:40, 25] = True   # ... with a branch of 29 px down from its middle: a junction at (10, 25)
    skel[50, 60:75] = True   # a separate piece of 15 px
    skel[55, 2:4] = True     # and a speck
    frags = _fragments(skel, 10.0)
    assert [len(f) for f in frags] == [28, 19, 18, 15]  # junction's neighbours cut too; the speck left out
    pieces = {(int(f[:, 0].min()), int(f[:, 1].min()), len(f)) for f in frags}
    assert pieces == {(25, 12, 28), (5, 10, 19), (27, 10, 18), (60, 50, 15)}
    assert all(f.dtype == np.float64 and skel[f[:, 1].astype(int), f[:, 0].astype(int)].all() for f in frags)
