# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Correlation, warp, context pyramids and the residual-pyramid sum (paper Sec. 3-4.1)."""

import pytest
import torch
from model_fixtures import FULL_SIZE, tiny_model

from edgestereo_ros.model import correlation
from edgestereo_ros.model.context_pyramid import ContextPyramid, parse_context_pyramid
from edgestereo_ros.model.correlation import (
    correlation_1d,
    gathered_features_only,
    local_correlation,
    row_products,
    soft_argmin,
)
from edgestereo_ros.model.layers import resize_disparity
from edgestereo_ros.model.residual_pyramid import warp_right_to_left

torch.set_num_threads(1)


def naive_correlation(fl, fr, max_d):
    b, c, h, w = fl.shape
    out = torch.zeros(b, max_d + 1, h, w, dtype=fl.dtype)
    for d in range(max_d + 1):
        for y in range(h):
            for x in range(w):
                if x - d >= 0:
                    out[:, d, y, x] = (fl[:, :, y, x] * fr[:, :, y, x - d]).mean(dim=1)
    return out


def test_correlation_matches_naive_loop():
    torch.manual_seed(0)
    fl, fr = (
        torch.randn(2, 5, 3, 11, dtype=torch.float64),
        torch.randn(2, 5, 3, 11, dtype=torch.float64),
    )
    got = correlation_1d(fl, fr, 6)
    assert got.shape == (2, 7, 3, 11)
    torch.testing.assert_close(got, naive_correlation(fl, fr, 6))


def test_correlation_has_41_channels_and_zero_where_x_below_d():
    fl = torch.rand(1, 3, 2, 50)
    vol = correlation_1d(fl, fl, 40)
    assert vol.shape[1] == 41
    assert torch.all(vol[0, 40, :, :40] == 0)
    assert torch.all(vol[0, 40, :, 40:] != 0)


def test_correlation_peaks_at_true_shift():
    torch.manual_seed(1)
    right = torch.nn.functional.normalize(torch.randn(1, 256, 4, 60), dim=1)
    left = torch.roll(right, shifts=7, dims=-1)  # left[x] = right[x - 7]
    vol = correlation_1d(left, right, 20)
    assert torch.all(vol[0, :, :, 20:].argmax(dim=0) == 7)


def test_correlation_gradcheck():
    fl = torch.randn(1, 2, 2, 6, dtype=torch.float64, requires_grad=True)
    fr = torch.randn(1, 2, 2, 6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: correlation_1d(a, b, 3), (fl, fr))


def test_local_correlation_at_zero_estimate_is_the_cost_volume_band():
    torch.manual_seed(2)
    fl, fr = (
        torch.randn(2, 5, 3, 17, dtype=torch.float64),
        torch.randn(2, 5, 3, 17, dtype=torch.float64),
    )
    local = local_correlation(fl, fr, torch.zeros(2, 1, 3, 17, dtype=torch.float64), radius=3)
    assert local.shape == (2, 7, 3, 17)
    full = naive_correlation(fl, fr, 3)
    # shifts 0..3 where x - d lies inside
    torch.testing.assert_close(local[:, 3:, :, 3:], full[:, :, :, 3:])
    # zero outside, as the volume
    torch.testing.assert_close(local[:, 3:, :, :3], full[:, :, :, :3])


def test_local_correlation_peaks_at_the_residual_of_a_wrong_estimate():
    torch.manual_seed(3)
    right = torch.nn.functional.normalize(torch.randn(1, 64, 4, 60), dim=1) * 8.0
    left = torch.roll(right, shifts=9, dims=-1)  # left[x] = right[x - 9]: true disparity 9
    # estimate 2 px too far
    local = local_correlation(left, right, torch.full((1, 1, 4, 60), 11.0), radius=4)
    assert torch.all(local[0, :, :, 20:].argmax(dim=0) == 4 - 2)  # shift k - r = -2 samples x - 9


def test_local_correlation_interpolates_between_whole_pixel_estimates():
    torch.manual_seed(4)
    fl, fr = (
        torch.randn(1, 6, 3, 30, dtype=torch.float64),
        torch.randn(1, 6, 3, 30, dtype=torch.float64),
    )

    def at(d):
        return local_correlation(
            fl, fr, torch.full((1, 1, 3, 30), d, dtype=torch.float64), radius=2
        )[..., 15:]

    # bilinear in the right features
    torch.testing.assert_close(at(5.25), 0.75 * at(5.0) + 0.25 * at(6.0))


def naive_local_correlation(fl, fr, disp, radius):
    """The formula of ``local_correlation`` pixel by pixel: right features sampled linearly at
    x - disp - (k - r), each whole-pixel neighbour outside the row counting as zero."""
    b, c, h, w = fl.shape
    out = torch.zeros(b, 2 * radius + 1, h, w, dtype=fl.dtype)

    def pixel(i, y, x):
        return fr[i, :, y, x] if 0 <= x < w else torch.zeros(c, dtype=fl.dtype)

    for i in range(b):
        for y in range(h):
            for x in range(w):
                for k in range(2 * radius + 1):
                    pos = x - float(disp[i, 0, y, x]) - (k - radius)
                    x0 = int(torch.floor(torch.tensor(pos)))
                    t = pos - x0
                    sampled = (1 - t) * pixel(i, y, x0) + t * pixel(i, y, x0 + 1)
                    out[i, k, y, x] = (fl[i, :, y, x] * sampled).mean()
    return out


BOTH_PATHS = pytest.mark.parametrize("ratio", [0, 10**6], ids=["gathered features", "row products"])


@BOTH_PATHS
def test_local_correlation_matches_the_formula_across_both_image_borders(monkeypatch, ratio):
    monkeypatch.setattr(correlation, "ROW_PRODUCTS_MAX_RATIO", ratio)
    torch.manual_seed(6)
    fl, fr = (
        torch.randn(2, 4, 3, 13, dtype=torch.float64),
        torch.randn(2, 4, 3, 13, dtype=torch.float64),
    )
    # reaches past the left edge and, negative, past the right
    disp = torch.rand(2, 1, 3, 13, dtype=torch.float64) * 20.0 - 4.0
    # whole pixels, and an estimate far outside
    disp[0, 0, 0, :4] = torch.tensor([0.0, 3.0, 12.5, 40.0])
    torch.testing.assert_close(
        local_correlation(fl, fr, disp, 2), naive_local_correlation(fl, fr, disp, 2)
    )


def test_row_products_shared_by_two_estimates_give_each_its_own_formula():
    torch.manual_seed(7)
    fl, fr = (torch.randn(1, 4, 3, 15, dtype=torch.float64) for _ in range(2))
    products = row_products(fl, fr)
    for scale in (6.0, 14.0):
        disp = torch.rand(1, 1, 3, 15, dtype=torch.float64) * scale - 1.0
        torch.testing.assert_close(
            local_correlation(fl, fr, disp, 2, products), naive_local_correlation(fl, fr, disp, 2)
        )


@BOTH_PATHS
def test_local_correlation_gradcheck_in_features_and_estimate(monkeypatch, ratio):
    monkeypatch.setattr(correlation, "ROW_PRODUCTS_MAX_RATIO", ratio)
    torch.manual_seed(5)
    fl = torch.randn(1, 3, 2, 9, dtype=torch.float64, requires_grad=True)
    fr = torch.randn(1, 3, 2, 9, dtype=torch.float64, requires_grad=True)
    # off whole pixels
    disp = (
        (torch.randint(0, 4, (1, 1, 2, 9)) + 0.3 + 0.4 * torch.rand(1, 1, 2, 9))
        .double()
        .requires_grad_()
    )
    assert torch.autograd.gradcheck(lambda a, b, d: local_correlation(a, b, d, 2), (fl, fr, disp))


def test_soft_argmin_of_peaked_logits_ignores_displacements_outside_the_image():
    logits = torch.full((1, 41, 1, 50), -50.0)
    logits[0, 12] = 50.0
    disp = soft_argmin(logits)[0, 0, 0]
    torch.testing.assert_close(disp[12:], torch.full((38,), 12.0))
    assert torch.all(disp[:12] <= torch.arange(12.0))  # x < 12: only d <= x can match


def test_warp_recovers_left_from_shifted_right():
    torch.manual_seed(2)
    left = torch.rand(1, 3, 16, 64)
    d = 5
    right = torch.zeros_like(left)
    # right[x] = left[x + d], i.e. right pixel x - d matches left x
    right[..., : 64 - d] = left[..., d:]
    warped = warp_right_to_left(right, torch.full((1, 1, 16, 64), float(d)))
    torch.testing.assert_close(warped[..., d:], left[..., d:])


def test_warp_is_differentiable_in_disparity():
    right = torch.rand(1, 1, 4, 12, dtype=torch.float64)
    disp = torch.full((1, 1, 4, 12), 2.3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda d: warp_right_to_left(right, d), (disp,))


@pytest.mark.parametrize(
    "spec", ["C-7_5_3_1", "C-9_7_5_3", "P-2_4_8_16", "P-1_2_4_8", "D-12_9_6_3", "D-6_3_2_1"]
)
def test_every_context_pyramid_family(spec):
    cp = ContextPyramid(spec, in_ch=6, branch_ch=3)
    x = torch.rand(2, 6, 16, 24)
    y = cp(x)
    assert y.shape == (2, 6 + 4 * 3, 16, 24)
    torch.testing.assert_close(y[:, :6], x)  # F_m passes through, then the four branches
    model = tiny_model(context_pyramid=spec).eval()
    with torch.no_grad():
        assert model(torch.rand(1, 3, 64, 128), torch.rand(1, 3, 64, 128)).disparity.shape == (
            1,
            1,
            64,
            128,
        )


def test_pooling_pyramid_pools_to_the_named_cells():
    cp = ContextPyramid("P-2_4_8_16", in_ch=1, branch_ch=1)
    assert [b.cells for b in cp.branches] == [2, 4, 8, 16]
    family, values = parse_context_pyramid("D-12_9_6_3")
    assert family == "D" and values == (12, 9, 6, 3)


@pytest.mark.parametrize("spec", ["P-2_4_8", "X-1_2_3_4", "C-4_3_2_1", "P-0_2_4_8", ""])
def test_bad_context_pyramid_spec_is_refused(spec):
    with pytest.raises(ValueError, match="context_pyramid"):
        parse_context_pyramid(spec)


def test_residual_pyramid_sums_upsampled_disparity_and_residual():
    torch.manual_seed(3)
    model = tiny_model(**FULL_SIZE).train()
    for block in model.residual_pyramid.blocks:  # non-zero outputs so every residual matters
        torch.nn.init.normal_(block.out.weight, std=0.1)
    residuals = []
    hooks = [
        b.register_forward_hook(lambda m, i, o: residuals.append(o.detach()))
        for b in model.residual_pyramid.blocks
    ]
    out = model(torch.rand(1, 3, 128, 192), torch.rand(1, 3, 128, 192))
    for h in hooks:
        h.remove()
    ds = [d.detach() for d in out.disparities]
    assert len(ds) == 7 and ds[0].shape[-2:] == (2, 3) and ds[-1].shape[-2:] == (128, 192)
    torch.testing.assert_close(ds[0], residuals[0])  # d_6 regressed directly
    for s in range(1, 7):
        expected = resize_disparity(ds[s - 1], tuple(ds[s].shape[-2:])) + residuals[s]  # Eq. (1)
        torch.testing.assert_close(ds[s], expected)
    up = resize_disparity(torch.ones(1, 1, 2, 3), (4, 6))
    assert torch.allclose(up, torch.full_like(up, 2.0))  # u() doubles the values


def test_local_correlation_takes_either_path_at_the_camera_shapes_it_meets():
    """The shipped lite model meets both: 1/4 of a 640x480 camera (160 wide, 10 shifts)
    and 1/2 (320 wide, 4)."""
    torch.manual_seed(7)
    for c, h, w, radius in ((16, 6, 160, 4), (8, 6, 320, 1)):
        fl, fr = (
            torch.randn(1, c, h, w, dtype=torch.float64),
            torch.randn(1, c, h, w, dtype=torch.float64),
        )
        disp = torch.rand(1, 1, h, w, dtype=torch.float64) * 60.0 - 2.0
        expected = naive_local_correlation(fl, fr, disp, radius)
        torch.testing.assert_close(local_correlation(fl, fr, disp, radius), expected)
        with gathered_features_only():  # what the FLOP count runs
            torch.testing.assert_close(local_correlation(fl, fr, disp, radius), expected)
