"""The composite depth loss of the paper (Algorithm 1), with holes masked.

L = w_silog * SIlog + w_ssim * (1 - SSIM) / 2 + w_ord * ordering + w_smooth * smoothness,
by default 0.9, 0.4, 0.1 and 0.1 as in the paper. Every term takes (B, 1, H, W) tensors
and a validity mask (ground truth > 0); pixels without ground truth contribute nothing.

- SIlog (Eigen et al., 2014): sqrt(mean(d^2) - lam * mean(d)^2), d = log p - log g. With
  lam < 1 a global scale error c still costs sqrt(1 - lam) * |log c|, which is what keeps
  the predicted depth metric.
- SSIM (as in Monodepth2: 3x3 windows, C1 = 0.01^2, C2 = 0.03^2) on depth / max_depth,
  averaged over windows that hold only valid pixels.
- Depth ordering (Xian et al., 2020, structure-guided ranking): random pixel pairs; where
  the ground truth orders them by more than ``ordinal_ratio`` a logistic ranking loss on
  log depth, otherwise a squared difference of log depth.
- Edge-aware smoothness (Godard et al., 2017) of mean-normalised inverse depth, weighted
  by exp(-|image gradient|) of the input image.
"""

from __future__ import annotations

import torch
from torch import Tensor
from torch.nn import functional as F  # noqa: N812

from thermbench.train.config import LossWeights

__all__ = [
    'LossWeights',
    'depth_loss',
    'ordering_loss',
    'silog_loss',
    'smoothness_loss',
    'ssim_loss',
]


def silog_loss(pred: Tensor, gt: Tensor, mask: Tensor, *, lam: float = 0.85) -> Tensor:
    """Scale-invariant log error over the valid pixels of the whole batch."""
    d = torch.log(pred.clamp_min(1e-6)) - torch.log(gt.clamp_min(1e-6))
    n = mask.sum().clamp_min(1.0)
    mean = (d * mask).sum() / n
    mean_sq = (d * d * mask).sum() / n
    return torch.sqrt((mean_sq - lam * mean * mean).clamp_min(1e-12))


def ssim_loss(pred: Tensor, gt: Tensor, mask: Tensor, *, scale: float = 10.0) -> Tensor:
    """(1 - SSIM) / 2 of pred and gt divided by ``scale``, over all-valid 3x3 windows."""
    x, y = pred / scale, gt / scale
    c1, c2 = 0.01**2, 0.03**2
    x = x * mask  # holes must not leak into the window statistics
    mu_x, mu_y = F.avg_pool2d(x, 3, 1, 1), F.avg_pool2d(y, 3, 1, 1)
    sig_x = F.avg_pool2d(x * x, 3, 1, 1) - mu_x**2
    sig_y = F.avg_pool2d(y * y, 3, 1, 1) - mu_y**2
    sig_xy = F.avg_pool2d(x * y, 3, 1, 1) - mu_x * mu_y
    ssim = ((2 * mu_x * mu_y + c1) * (2 * sig_xy + c2)) / (
        (mu_x**2 + mu_y**2 + c1) * (sig_x + sig_y + c2)
    )
    full = -F.max_pool2d(-mask, 3, 1, 1)  # 1 where the whole window is valid
    full = full * F.pad(torch.ones_like(mask[..., 1:-1, 1:-1]), (1, 1, 1, 1))
    loss = ((1 - ssim) / 2).clamp(0, 1)
    return (loss * full).sum() / full.sum().clamp_min(1.0)


def ordering_loss(
    pred: Tensor,
    gt: Tensor,
    mask: Tensor,
    *,
    pairs: int = 2000,
    ratio: float = 0.03,
    generator: torch.Generator | None = None,
) -> Tensor:
    """Ranking loss over random pixel pairs (both valid) of each image."""
    b = pred.shape[0]
    p = torch.log(pred.clamp_min(1e-6)).reshape(b, -1)
    g = torch.log(gt.clamp_min(1e-6)).reshape(b, -1)
    m = mask.reshape(b, -1)
    n = p.shape[1]
    i = torch.randint(0, n, (b, pairs), generator=generator, device=pred.device)
    j = torch.randint(0, n, (b, pairs), generator=generator, device=pred.device)
    valid = torch.gather(m, 1, i) * torch.gather(m, 1, j)
    dp = torch.gather(p, 1, i) - torch.gather(p, 1, j)
    dg = torch.gather(g, 1, i) - torch.gather(g, 1, j)
    thr = float(torch.log1p(torch.tensor(ratio)))
    label = torch.sign(dg) * (dg.abs() > thr)
    ranked = F.softplus(-label * dp)
    equal = dp * dp
    per_pair = torch.where(label != 0, ranked, equal)
    return (per_pair * valid).sum() / valid.sum().clamp_min(1.0)


def smoothness_loss(pred: Tensor, image: Tensor) -> Tensor:
    """Edge-aware smoothness of mean-normalised inverse depth (Godard et al., 2017)."""
    disp = 1.0 / pred.clamp_min(1e-6)
    disp = disp / disp.mean(dim=(2, 3), keepdim=True).clamp_min(1e-6)
    dx = (disp[..., :, 1:] - disp[..., :, :-1]).abs()
    dy = (disp[..., 1:, :] - disp[..., :-1, :]).abs()
    ix = (image[..., :, 1:] - image[..., :, :-1]).abs().mean(1, keepdim=True)
    iy = (image[..., 1:, :] - image[..., :-1, :]).abs().mean(1, keepdim=True)
    return (dx * torch.exp(-ix)).mean() + (dy * torch.exp(-iy)).mean()


def depth_loss(
    pred: Tensor,
    gt: Tensor,
    image: Tensor,
    weights: LossWeights,
    *,
    max_depth: float = 10.0,
    generator: torch.Generator | None = None,
) -> tuple[Tensor, dict[str, float]]:
    """The weighted total and each term's value (for the progress log).

    Args:
        pred: (B, 1, H, W) predicted depth (metres).
        gt: The same shape: ground truth, 0 in holes.
        image: (B, 1, H, W) the network's input image (for the edge weights).
        weights: Term weights and parameters.
        max_depth: SSIM's scale (and the largest valid ground truth).
        generator: Seeds the ordering loss's pair sampling.

    """
    mask = ((gt > 0) & (gt < max_depth)).to(pred.dtype)
    terms = {
        'silog': silog_loss(pred, gt, mask, lam=weights.silog_lambda),
        'ssim': ssim_loss(pred, gt, mask, scale=max_depth),
        'ordering': ordering_loss(
            pred,
            gt,
            mask,
            pairs=weights.ordinal_pairs,
            ratio=weights.ordinal_ratio,
            generator=generator,
        ),
        'smoothness': smoothness_loss(pred, image),
    }
    total = (
        weights.silog * terms['silog']
        + weights.ssim * terms['ssim']
        + weights.ordering * terms['ordering']
        + weights.smoothness * terms['smoothness']
    )
    return total, {k: float(v.detach()) for k, v in terms.items()}
