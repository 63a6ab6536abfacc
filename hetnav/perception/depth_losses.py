"""The self-supervised stereo loss of Monodepth (Godard et al. 2017; the paper's Eq. 3).

Per scale ``s`` and view, with ``I~`` the view reconstructed from the other one by warping it
with the predicted disparity:

* appearance matching ``a * (1 - SSIM(I, I~)) / 2 + (1 - a) * |I - I~|``, ``a = 0.85``, with
  a 3x3 SSIM;
* edge-aware smoothness ``|dx d| exp(-|dx I|) + |dy d| exp(-|dy I|)``, weighted
  ``0.1 / 2**s``;
* left-right consistency ``|d_L - warp(d_R, -d_L)|`` (and its mirror), weighted 1.0.

Disparities are fractions of the image width. Warping is horizontal bilinear sampling with
``grid_sample(align_corners=True)``: there the normalised coordinate spans ``W - 1`` pixels,
so a shift of ``d * W`` pixels is ``2 d W / (W - 1)`` in normalised units. The left view is
reconstructed as ``I~_L(x) = I_R(x - d_L(x))`` (the right camera sits at +x), the right as
``I~_R(x) = I_L(x + d_R(x))``. Ground-truth depth never enters.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

__all__ = [
    "appearance_map",
    "edge_aware_smoothness",
    "hint_masks",
    "monodepth_loss",
    "region_smoothness",
    "ssim",
    "warp_horizontal",
]

_C1 = 0.01**2
_C2 = 0.03**2


def warp_horizontal(img: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
    """``img (N, C, H, W)`` sampled at ``x + disp * W`` (bilinear, border values outside).

    disp : (N, 1, H, W) horizontal shift as a fraction of the width (negative: to the left)
    """
    n, _, h, w = img.shape
    xs = torch.linspace(-1.0, 1.0, w, dtype=img.dtype, device=img.device)
    ys = torch.linspace(-1.0, 1.0, h, dtype=img.dtype, device=img.device)
    gx = xs.view(1, 1, w) + disp[:, 0] * (2.0 * w / max(w - 1, 1))
    gy = ys.view(1, h, 1).expand(n, h, w)
    grid = torch.stack([gx, gy], dim=-1)
    return F.grid_sample(img, grid, mode="bilinear", padding_mode="border", align_corners=True)


def ssim(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Per-pixel SSIM of ``x`` and ``y (N, C, H, W)`` over 3x3 windows (reflection padding,
    so the map has the images' size); 1 where ``x == y``."""
    x = F.pad(x, (1, 1, 1, 1), mode="reflect")
    y = F.pad(y, (1, 1, 1, 1), mode="reflect")
    mu_x = F.avg_pool2d(x, 3, 1)
    mu_y = F.avg_pool2d(y, 3, 1)
    sxx = F.avg_pool2d(x * x, 3, 1) - mu_x * mu_x
    syy = F.avg_pool2d(y * y, 3, 1) - mu_y * mu_y
    sxy = F.avg_pool2d(x * y, 3, 1) - mu_x * mu_y
    num = (2 * mu_x * mu_y + _C1) * (2 * sxy + _C2)
    den = (mu_x * mu_x + mu_y * mu_y + _C1) * (sxx + syy + _C2)
    return num / den


def appearance_map(img: torch.Tensor, est: torch.Tensor, alpha: float) -> torch.Tensor:
    """Per-pixel appearance error ``(N, 1, H, W)``: ``alpha * (1 - SSIM) / 2 + (1 - alpha) *
    L1``, averaged over the channels."""
    dssim = torch.clamp((1.0 - ssim(img, est)) / 2.0, 0.0, 1.0)
    return (alpha * dssim + (1.0 - alpha) * (img - est).abs()).mean(1, keepdim=True)


def hint_masks(
    disp: torch.Tensor,
    hints: torch.Tensor,
    left: torch.Tensor,
    right: torch.Tensor,
    alpha: float,
    forced_from: float | None = None,
    tie: float = 0.0,
    tie_nearer: bool = False,
) -> torch.Tensor:
    """Where the hints are used (Depth Hints, Watson et al. 2019): ``(N, 2, H, W) bool``, per
    view, the pixels whose proxy disparity (``hints``, NaN where none) reconstructs the view
    better than the full-resolution prediction ``disp (N, 2, H, W)`` does, and, with
    ``forced_from``, every hint at least that large (the bound that marks a surface nearer
    than the net can represent: :func:`hetnav.perception.depth_hints.beyond_cap_hints`).
    ``tie`` > 0 also uses a hint whose appearance error is at most that much above the
    prediction's: on an untextured surface both reconstruct it alike, and the strict test is
    a coin toss there (measured on the test pairs' obstacles: two thirds of their hinted
    pixels are within 0.005). ``tie_nearer``: the tolerance only for hints nearer than the
    prediction (larger disparity): a plain foreground surface takes on the background's
    disparity, which the photometric test cannot refute, while the matcher's false answers on
    the walls nearer than it can search are mostly too far."""
    with torch.no_grad():
        h0 = torch.nan_to_num(hints, nan=0.0)
        masks = []
        for c, (img, src, sign) in enumerate(((left, right, -1.0), (right, left, 1.0))):
            err_d = appearance_map(img, warp_horizontal(src, sign * disp[:, c : c + 1]), alpha)
            err_h = appearance_map(img, warp_horizontal(src, sign * h0[:, c : c + 1]), alpha)
            hc = hints[:, c : c + 1]
            better = err_h < err_d
            if tie:
                close = err_h < err_d + tie
                better = better | (
                    close & (h0[:, c : c + 1] > disp[:, c : c + 1]) if tie_nearer else close
                )
            use = torch.isfinite(hc) & better
            if forced_from is not None:
                use = use | (hc >= forced_from)
            masks.append(use)
        return torch.cat(masks, 1)


def edge_aware_smoothness(disp: torch.Tensor, img: torch.Tensor) -> torch.Tensor:
    """Mean ``|dx d| exp(-|dx I|) + |dy d| exp(-|dy I|)`` of ``disp (N, 1, H, W)`` and
    ``img (N, C, H, W)`` (image gradients averaged over channels)."""
    dx_d = (disp[..., :, 1:] - disp[..., :, :-1]).abs()
    dy_d = (disp[..., 1:, :] - disp[..., :-1, :]).abs()
    dx_i = (img[..., :, 1:] - img[..., :, :-1]).abs().mean(1, keepdim=True)
    dy_i = (img[..., 1:, :] - img[..., :-1, :]).abs().mean(1, keepdim=True)
    return (dx_d * torch.exp(-dx_i)).mean() + (dy_d * torch.exp(-dy_i)).mean()


def region_smoothness(disp: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``|dx d| + |dy d|`` of ``disp (N, 1, H, W)`` between neighbouring pixels that are both
    in ``mask (N, 1, H, W)`` (bool), summed and divided by the pixel count (so that it adds
    to :func:`edge_aware_smoothness` inside the mask), with no image-edge weighting."""
    m = mask.to(disp.dtype)
    mx = m[..., :, 1:] * m[..., :, :-1]
    my = m[..., 1:, :] * m[..., :-1, :]
    dx = (disp[..., :, 1:] - disp[..., :, :-1]).abs() * mx
    dy = (disp[..., 1:, :] - disp[..., :-1, :]).abs() * my
    return (dx.sum() + dy.sum()) / disp.numel()


def monodepth_loss(
    disps: list[torch.Tensor],
    left: torch.Tensor,
    right: torch.Tensor,
    *,
    ssim_weight: float = 0.85,
    smooth_weight: float = 0.1,
    lr_weight: float = 1.0,
    full_res: bool = False,
    hints: torch.Tensor | None = None,
    hint_weight: float = 1.0,
    hint_forced_from: float | None = None,
    hint_tie: float = 0.0,
    hint_tie_nearer: bool = False,
    regions: torch.Tensor | None = None,
    region_smooth_weight: float = 0.0,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Godard's loss summed over the scales of ``disps`` (``d_s (N, 2, H/2**s, W/2**s)``,
    channel 0 left, 1 right) for the pair ``left``, ``right (N, 3, H, W)`` in [0, 1].
    Returns the total and its parts.

    ``full_res=False`` (Godard 2017): the images are area-downsampled to each scale and every
    term is computed there. ``full_res=True`` (Monodepth2, Godard et al. 2019): each scale's
    disparity is upsampled (bilinear) to the input size and the appearance and left-right
    terms are computed at full resolution, so that the coarse scales are also driven by the
    full-resolution image edges, which Monodepth2 found fills low-texture regions (on our
    plain obstacles a fine-tuning with it put them farther off: assets/depth/MODEL_CARD.md);
    the smoothness term stays at the scale's own size, on the area-downsampled image.

    ``hints (N, 2, H, W)``: proxy disparities of both views from a classical stereo matcher
    (fractions of width, NaN where none), used as in Depth Hints (Watson et al. 2019): each
    scale's disparity, upsampled to the input size, is pulled towards the hint,
    ``hint_weight * log(1 + |d - hint| * W)`` (pixels), where the hint reconstructs the view
    better than the full-resolution prediction does (:func:`hint_masks`; Depth Hints decides
    per scale, one decision for all scales costs a quarter); hints at least
    ``hint_forced_from`` are used everywhere, and ``hint_tie`` widens the test
    (:func:`hint_masks`). The proxy comes from the stereo pair itself, like the photometric
    loss; ground truth never enters.

    ``regions (N, 2, H, W) bool``: per view, the pixels of regions whose disparity should vary
    little (the obstacles as a segmentation net sees them), where each scale adds
    ``region_smooth_weight / 2**s`` times :func:`region_smoothness` (a pixel at a scale is in
    a region where every input pixel under it is), reported as ``"region"``."""
    total = torch.zeros((), dtype=torch.float32)
    ap_sum = sm_sum = lr_sum = hint_sum = reg_sum = 0.0
    h, w = left.shape[-2:]
    use = None
    hints_0 = torch.nan_to_num(hints, nan=0.0) if hints is not None else None
    for s, d in enumerate(disps):
        d = d.float()
        if s == 0:
            il, ir = left, right
        else:
            il, ir = F.avg_pool2d(left, 2**s), F.avg_pool2d(right, 2**s)
        sm = edge_aware_smoothness(d[:, :1], il) + edge_aware_smoothness(d[:, 1:2], ir)
        if regions is not None and region_smooth_weight:
            r = regions if s == 0 else F.avg_pool2d(regions.float(), 2**s) > 1.0 - 1e-6
            reg = region_smoothness(d[:, :1], r[:, :1]) + region_smoothness(d[:, 1:2], r[:, 1:2])
            total = total + region_smooth_weight / 2**s * reg
            reg_sum += float(reg.detach())
        if full_res and s > 0:
            d = F.interpolate(d, size=(h, w), mode="bilinear", align_corners=False)
            il, ir = left, right
        dl, dr = d[:, :1], d[:, 1:2]
        left_est = warp_horizontal(ir, -dl)
        right_est = warp_horizontal(il, dr)
        ap = (
            appearance_map(il, left_est, ssim_weight).mean()
            + appearance_map(ir, right_est, ssim_weight).mean()
        )
        if hints is not None:
            if use is None:
                use = hint_masks(
                    disps[0].float(),
                    hints,
                    left,
                    right,
                    ssim_weight,
                    hint_forced_from,
                    hint_tie,
                    hint_tie_nearer,
                )
            up = (
                d
                if d.shape[-2:] == (h, w)
                else F.interpolate(d, size=(h, w), mode="bilinear", align_corners=False)
            )
            # log(1 + |d - hint| in pixels), averaged over both views' pixels
            hint = (torch.log1p((up - hints_0).abs() * w) * use).mean()
            total = total + hint_weight * hint
            hint_sum += float(hint.detach())
        lr = (dl - warp_horizontal(dr, -dl)).abs().mean() + (
            dr - warp_horizontal(dl, dr)
        ).abs().mean()
        total = total + ap + smooth_weight / 2**s * sm + lr_weight * lr
        ap_sum += float(ap.detach())
        sm_sum += float(sm.detach())
        lr_sum += float(lr.detach())
    parts = {
        "total": float(total.detach()),
        "appearance": ap_sum,
        "smooth": sm_sum,
        "lr": lr_sum,
        "hint": hint_sum,
        "region": reg_sum,
    }
    return total, parts
