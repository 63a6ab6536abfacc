"""Training losses of the segmentation nets: FasterSeg's OHEM cross-entropy and the
teacher-student distillation term.

OHEM (online hard example mining, Shrivastava et al. 2016, as FasterSeg and OCNet use it for
segmentation): only the pixels the network finds hard enter the cross-entropy, those whose
predicted probability of the true class is at most ``thresh`` (0.7), and never fewer than
``min_kept`` of them (FasterSeg: ``B*H*W / 16``); when too few pixels are that hard, the
threshold rises to the ``min_kept``-th smallest true-class probability. An optional per-pixel
``weight`` turns the mean over the kept pixels into a weighted mean (hetnav's small-instance
weighting, :attr:`hetnav.config.SegTrainConfig.small_instance_px`); which pixels are kept
does not depend on it.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

__all__ = ["IGNORE_INDEX", "distillation_kl", "ohem_cross_entropy", "ohem_keep_mask"]

IGNORE_INDEX = 255


def ohem_keep_mask(
    p_true: torch.Tensor, valid: torch.Tensor, thresh: float, min_kept: int
) -> torch.Tensor:
    """Pixels OHEM keeps.

    Parameters
    ----------
    p_true : (B, H, W) tensor of float, predicted probability of each pixel's true class
    valid : (B, H, W) tensor of bool, pixels with a label (not ``IGNORE_INDEX``)
    thresh : keep pixels with ``p_true <= thresh``...
    min_kept : ...and at least this many (all valid pixels when fewer exist)

    Returns
    -------
    keep : (B, H, W) tensor of bool, a subset of ``valid``
    """
    limit = float(thresh)
    n_valid = int(valid.sum())
    k = min(int(min_kept), n_valid)
    if k > 0 and int((valid & (p_true <= limit)).sum()) < k:
        # too few hard pixels: raise the threshold to the k-th smallest valid probability
        # (void pixels are pushed above every probability, so they never rank)
        ranked = torch.where(valid, p_true, torch.full_like(p_true, 2.0)).reshape(-1)
        limit = max(limit, float(torch.kthvalue(ranked, k).values))
    return valid & (p_true <= limit)


def ohem_cross_entropy(
    logits: torch.Tensor,
    target: torch.Tensor,
    *,
    thresh: float = 0.7,
    min_kept: int = 0,
    ignore_index: int = IGNORE_INDEX,
    weight: torch.Tensor | None = None,
) -> torch.Tensor:
    """Mean cross-entropy over the pixels :func:`ohem_keep_mask` keeps.

    logits : (B, C, H, W) tensor of float
    target : (B, H, W) tensor of int64, class indices or ``ignore_index``
    weight : (B, H, W) tensor of float >= 0, optional; the mean is then
        ``sum(w * ce) / sum(w)`` over the kept pixels
    """
    ce = F.cross_entropy(logits, target, ignore_index=ignore_index, reduction="none")
    valid = target != ignore_index
    with torch.no_grad():
        keep = ohem_keep_mask(torch.exp(-ce), valid, thresh, min_kept)
    if weight is None:
        n = keep.sum()
        if int(n) == 0:
            return logits.sum() * 0.0
        return (ce * keep).sum() / n
    w = weight.to(ce.dtype) * keep
    n = w.sum()
    if float(n) <= 0.0:
        return logits.sum() * 0.0
    return (ce * w).sum() / n


def distillation_kl(
    student: torch.Tensor,
    teacher: torch.Tensor,
    valid: torch.Tensor,
    temperature: float,
) -> torch.Tensor:
    """``T^2 KL(softmax(teacher / T) || softmax(student / T))`` averaged over ``valid`` pixels.

    student, teacher : (B, C, H, W) tensor of float logits
    valid : (B, H, W) tensor of bool
    """
    t = float(temperature)
    log_s = F.log_softmax(student / t, dim=1)
    log_t = F.log_softmax(teacher / t, dim=1)
    kl = (log_t.exp() * (log_t - log_s)).sum(dim=1)
    n = valid.sum()
    if int(n) == 0:
        return student.sum() * 0.0
    return (kl * valid).sum() / n * (t * t)
