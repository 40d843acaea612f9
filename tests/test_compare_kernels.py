"""The fast paths behind compare's figures give numpy's and trimesh's values, bit for bit."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.compare.kernels import depth_pairs, frame_masks, shift_samples, splat_min
from pipeline.compare.quantiles import median, percentile
from pipeline.compare.sampling import sample_surface


def _arrays(rng: np.random.Generator) -> list[np.ndarray]:
    n = 300_000
    return [
        rng.normal(size=n),
        np.abs(rng.normal(size=n + 1)),                                  # odd count
        np.round(rng.normal(size=n) * 50) / 50,                          # many ties (a quantised PNG)
        np.where(rng.random(n) < 0.9, 0.0, rng.random(n)),               # mostly zero (the excess over budget)
        np.where(rng.random(n) < 0.999, 0.0, rng.random(n)),
        np.full(100_000, 3.0),
        np.sort(rng.random(20_000))[::-1].copy(),                        # sorted: a strided sample sees it all
        rng.exponential(size=50_000) ** 4,                               # heavy tail
        rng.random(9000),                                                # just above the small-array cut
        rng.random(100),                                                 # numpy's own path
    ]


@pytest.mark.parametrize("q", [[50, 99, 100], [0, 50], [99], [1, 99.9], [0, 100], [25, 26, 27]])
def test_percentile_is_numpys_bit_for_bit(q):
    for a in _arrays(np.random.default_rng(1)):
        assert np.array_equal(percentile(a, q), np.percentile(a, q))


def test_median_is_numpys_bit_for_bit_and_nan_falls_back_to_numpy():
    for a in _arrays(np.random.default_rng(2)):
        assert median(a) == np.median(a)
    a = np.random.default_rng(3).random(50_000)
    a[17] = np.nan
    assert np.isnan(median(a)) and np.isnan(percentile(a, [50])).all()


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), count=st.integers(1, 50_000))
def test_surface_samples_are_trimeshs(seed, count):
    mesh = trimesh.util.concatenate([trimesh.creation.icosphere(subdivisions=2),
                                     trimesh.creation.box((3, 2, 0.1))])
    assert np.array_equal(sample_surface(mesh, count, seed), trimesh.sample.sample_surface(mesh, count, seed=seed)[0])


def _depth_images(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    h, w = 48, 64
    v, u = np.mgrid[0:h, 0:w]
    za = 2.0 / (1.0 + 0.003 * u - 0.002 * v)                          # a plane ...
    za[10:20, 30:45] = 1.2                                             # ... with a box in front
    za[rng.random((h, w)) < 0.05] = 0.0                                # and holes
    zr = np.round(za * 5000) / 5000
    zr[rng.random((h, w)) < 0.03] = 0.0
    exclude = rng.random((h, w)) < 0.02
    return za, zr, exclude


@pytest.mark.parametrize("stride", [1, 2, 3])
def test_shift_samples_are_the_whole_image_expressions(stride):
    za, zr, exclude = _depth_images(stride)
    h, w = za.shape
    with np.errstate(divide="ignore", invalid="ignore"):
        wa = np.where(za > 0, 1.0 / za, np.nan)
        wr = np.where(zr > 0, 1.0 / zr, np.nan)
        c = wa[1:-1:stride, 1:-1:stride]
        left, right = wa[1:-1:stride, 0:-2:stride], wa[1:-1:stride, 2::stride]
        up, down = wa[0:-2:stride, 1:-1:stride], wa[2::stride, 1:-1:stride]
        gx, gy = 0.5 * (right - left), 0.5 * (down - up)
        tol = 0.05 * c
        use = (np.abs(right - c) <= tol) & (np.abs(c - left) <= tol) & (np.abs(down - c) <= tol) \
            & (np.abs(c - up) <= tol)
        use &= np.abs(right - 2 * c + left) <= 0.5 * np.abs(gx) + 1e-3 * tol
        use &= np.abs(down - 2 * c + up) <= 0.5 * np.abs(gy) + 1e-3 * tol
        r = wr[1:-1:stride, 1:-1:stride] - c
        use &= np.isfinite(r) & ~exclude[1:-1:stride, 1:-1:stride]
        use &= np.abs(r) <= 2.0 * (np.abs(gx) + np.abs(gy)) + 1e-3 * c
    got = shift_samples(za, zr, exclude, stride, 0.05)
    assert use.sum() > 100
    for a, b in zip(got, (gx[use], gy[use], r[use])):
        assert np.array_equal(a, b)


def test_depth_pairs_are_the_masked_arrays():
    za, zr, exclude = _depth_images(9)
    budget = 1e-4 + 1e-5 * za
    dz, b, ratio, max_all = depth_pairs(za, zr, exclude, budget)
    both = (za > 0) & (zr > 0)
    keep = both & ~exclude
    assert np.array_equal(dz, zr[keep] - za[keep])
    assert np.array_equal(b, budget[keep])
    assert np.array_equal(ratio, zr[keep] / za[keep])
    assert max_all == np.abs(zr[both] - za[both]).max()
    assert depth_pairs(np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4), bool), np.zeros((4, 4)))[3] == -1


def test_splat_keeps_the_nearest_point_and_skips_what_is_not_in_the_image():
    u = np.array([0.4, 0.6, 2.5, 3.4, -0.6, np.nan, 1.0, 1.0])
    v = np.array([0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 2.4, 2.4])
    z = np.array([2.0, 1.0, 3.0, 4.0, 1.0, 1.0, np.inf, -1.0])
    img = splat_min(u, v, z, 4, 3).reshape(3, 4)
    expected = np.zeros((3, 4))
    expected[0, 0], expected[0, 1] = 2.0, 1.0
    expected[1, 2], expected[1, 3] = 3.0, 4.0                           # rint: 2.5 -> 2 (half to even)
    assert np.array_equal(img, expected)


def test_frame_masks_are_the_whole_image_expressions():
    za, zr, back = _depth_images(4)
    za[3, 3], zr[4, 4] = 20.0, 20.0                                   # beyond the PNG's range
    budget = 2e-4 + 1e-4 * za
    step, z_max = 1e-3, 13.1
    out, cand = frame_masks(za, zr, budget, back, z_max, step)
    hit_a, hit_r = za > 0, zr > 0
    expected_out = (za >= z_max) | (zr >= z_max) | back
    expected_cand = ((hit_a != hit_r) | (hit_a & hit_r & (np.abs(zr - za) > np.maximum(step, budget)))) & ~expected_out
    assert expected_out.sum() > 2 and expected_cand.sum() > 10
    assert np.array_equal(out, expected_out) and np.array_equal(cand, expected_cand)
