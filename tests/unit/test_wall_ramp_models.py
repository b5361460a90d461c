"""The wall ramp's model grids, laid out once, fit profiles as the grids laid out per fit do."""

import numpy as np

from vision.wall_ramp import BLURS, DESIGN, OFFSETS, PINV, RAMP_MODELS, STEP_MODELS, _fit


def _fit_laid_out_per_call(prof, design, pinv):
    """The fit with each grid laid out for the product as it is made (the layout before Models)."""
    shape, m = design.shape[:-2], design.shape[-2]
    coef = np.einsum("km,mg->kg", prof, np.moveaxis(pinv, -1, 0).reshape(m, -1)).reshape((len(prof),) + shape + (3,))
    moment = np.einsum("km,mg->kg", prof, np.moveaxis(design, -2, 0).reshape(m, -1)).reshape(coef.shape)
    res = (prof * prof).sum(axis=1).reshape((-1,) + (1,) * len(shape)) - (coef * moment).sum(axis=-1)
    return coef, res


def test_the_grids_laid_out_once_fit_to_the_last_bit_as_laid_out_per_fit():
    rng = np.random.default_rng(3)
    x = OFFSETS[None, :] - rng.uniform(-3.0, 3.0, (40, 1))
    prof = 60.0 + 40.0 * (x > 0) + rng.normal(0.0, 2.0, x.shape)  # noisy steps, grey levels
    grids = [(STEP_MODELS, DESIGN[:, 0], PINV[:, 0])] + [(RAMP_MODELS[b], DESIGN[b], PINV[b])
                                                         for b in range(len(BLURS))]
    for models, design, pinv in grids:
        coef, res = _fit(prof, models)
        coef0, res0 = _fit_laid_out_per_call(prof, design, pinv)
        assert coef.shape == coef0.shape == (len(prof),) + design.shape[:-2] + (3,)
        assert np.array_equal(coef, coef0) and np.array_equal(res, res0)
    step, _ = _fit(prof, STEP_MODELS)
    assert np.allclose(np.median(step[..., 1]), 40.0, atol=5.0)  # the models' step column finds the step
