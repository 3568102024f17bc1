"""Depth error of predicted depth maps against ground truth, as the literature reports it.

``depth_metrics`` computes AbsRel, SqRel, RMSE, RMSE(log) and the threshold accuracies
a1..a3 (max(d/d*, d*/d) < 1.25^k) per image over the valid ground-truth pixels and
averages over images (Eigen et al., 2014), optionally after per-image median scaling
(for scale-less monocular predictions), plus a temporal-consistency number.

Deliberately not here: reading files (``load_depth_stack``, the CLI) beyond plain PNG
and ``.npy`` stacks, cropping (Garg/Eigen crops are KITTI-specific), and plotting.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from thermbench.errors import InputError
from thermbench.io.depthpng import read_depth_png

if TYPE_CHECKING:
    import numpy.typing as npt

    DepthStack = npt.NDArray[np.float64]


@dataclass(frozen=True)
class DepthMetrics:
    """Depth errors averaged over images (metres where a unit applies).

    Attributes:
        abs_rel, sq_rel, rmse, rmse_log, a1, a2, a3: The Eigen et al. metrics.
        temporal: Mean over consecutive image pairs of |(p_t - p_t-1) - (g_t - g_t-1)| on
            pixels valid in all four maps: how much the prediction flickers beyond what
            the ground truth changes (metres; None for a single image).
        images: Images evaluated.
        valid_fraction: Mean share of pixels with valid ground truth.

    """

    abs_rel: float
    sq_rel: float
    rmse: float
    rmse_log: float
    a1: float
    a2: float
    a3: float
    temporal: float | None
    images: int
    valid_fraction: float


def _stack(a: npt.ArrayLike, what: str) -> DepthStack:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3:
        msg = f'{what}: expected (H, W) or (N, H, W) depth, got shape {arr.shape}'
        raise InputError(msg)
    return arr


def depth_metrics(
    *,
    pred: npt.ArrayLike,
    gt: npt.ArrayLike,
    min_depth: float = 1e-3,
    max_depth: float = 10.0,
    median_scaling: bool = False,
) -> DepthMetrics:
    """Eigen et al. depth metrics of ``pred`` against ``gt``; see the module docstring.

    Args:
        pred: (H, W) or (N, H, W) predicted depth in metres; clipped to the range.
        gt: The same shape: ground-truth depth, valid where min_depth < gt < max_depth.
        min_depth, max_depth: The valid range (metres).
        median_scaling: Scale each prediction by median(gt) / median(pred) on valid pixels.

    Raises:
        InputError: Different shapes, a bad range, or no valid ground-truth pixel at all.

    """
    p_all, g_all = _stack(pred, 'prediction'), _stack(gt, 'ground truth')
    if p_all.shape != g_all.shape:
        msg = f'prediction {p_all.shape} and ground truth {g_all.shape} differ in size'
        raise InputError(msg)
    if not (0 <= min_depth < max_depth):
        msg = f'need 0 <= --min-depth < --max-depth, got {min_depth} and {max_depth}'
        raise InputError(msg)
    if not np.isfinite(p_all).all():
        msg = 'prediction has NaN or infinite values'
        raise InputError(msg)
    rows: list[list[float]] = []
    valid_share: list[float] = []
    scaled = np.zeros_like(p_all)
    masks = np.zeros(p_all.shape, dtype=bool)
    for k, (p, g) in enumerate(zip(p_all, g_all, strict=True)):
        mask = np.isfinite(g) & (g > min_depth) & (g < max_depth)
        masks[k] = mask
        valid_share.append(float(mask.mean()))
        if not mask.any():
            continue  # an image without ground truth says nothing
        pv, gv = p[mask], g[mask]
        factor = 1.0
        if median_scaling:
            med = float(np.median(pv))
            factor = float(np.median(gv)) / med if med > 0 else 1.0
        pv = np.clip(pv * factor, max(min_depth, 1e-6), max_depth)
        scaled[k] = np.clip(p * factor, max(min_depth, 1e-6), max_depth)
        thresh = np.maximum(gv / pv, pv / gv)
        rows.append([
            float(np.mean(np.abs(gv - pv) / gv)),
            float(np.mean((gv - pv) ** 2 / gv)),
            float(np.sqrt(np.mean((gv - pv) ** 2))),
            float(np.sqrt(np.mean((np.log(gv) - np.log(pv)) ** 2))),
            *(float(np.mean(thresh < 1.25**i)) for i in (1, 2, 3)),
        ])  # fmt: skip
    if not rows:
        msg = f'the ground truth has no pixel within ({min_depth}, {max_depth}) m: all zero?'
        raise InputError(msg)
    temporal: float | None = None
    if len(p_all) > 1:
        both = masks[1:] & masks[:-1]
        change = np.abs((scaled[1:] - scaled[:-1]) - (g_all[1:] - g_all[:-1]))
        per_pair = [float(c[m].mean()) for c, m in zip(change, both, strict=True) if m.any()]
        temporal = float(np.mean(per_pair)) if per_pair else None
    m = np.mean(np.asarray(rows), axis=0)
    return DepthMetrics(
        abs_rel=float(m[0]),
        sq_rel=float(m[1]),
        rmse=float(m[2]),
        rmse_log=float(m[3]),
        a1=float(m[4]),
        a2=float(m[5]),
        a3=float(m[6]),
        temporal=temporal,
        images=len(rows),
        valid_fraction=float(np.mean(valid_share)),
    )


def depth_folder(path: Path, *, prefer: tuple[str, ...] = ('depth',)) -> Path:
    """The folder of depth PNGs ``path`` means: itself, or a sequence's ``depth*/`` folder."""
    path = Path(path)
    for sub in prefer:
        if (path / sub).is_dir():
            path = path / sub
            break
    if not path.is_dir():
        msg = f'{path}: not a directory of depth PNGs or a sequence directory'
        raise InputError(msg)
    return path


def depth_files(path: Path, *, prefer: tuple[str, ...] = ('depth',)) -> dict[str, Path]:
    """PNG depth maps by file name: a folder of PNGs, or a sequence's ``depth*/`` folder."""
    folder = depth_folder(path, prefer=prefer)
    return {p.name: p for p in sorted(folder.glob('*.png'))}


def load_pair(
    pred: Path, gt: Path, *, factor: float = 5000.0
) -> tuple[DepthStack, DepthStack, list[str]]:
    """Prediction and ground-truth stacks from ``.npy`` files or PNG folders / sequences.

    PNGs are matched by file name (a sequence's ``depth/`` for the prediction, its
    ``depth_gt/`` or else ``depth/`` for the ground truth); ``.npy`` stacks by index.

    Raises:
        InputError: Unreadable inputs, no common file names, different counts, or PRED
            and GT naming the same maps (a sequence without ``depth_gt/`` given twice).

    """
    if not (np.isfinite(factor) and factor > 0):
        msg = f'--factor must be positive, got {factor}'
        raise InputError(msg)
    pred, gt = Path(pred), Path(gt)
    if pred.suffix == '.npy' or gt.suffix == '.npy':
        if pred.suffix != '.npy' or gt.suffix != '.npy':
            msg = 'pass both PRED and GT as .npy files, or both as PNG folders/sequences'
            raise InputError(msg)
        if pred.resolve() == gt.resolve():
            msg = f'PRED and GT are the same file ({pred}): pass the ground-truth depth as GT'
            raise InputError(msg)
        p, g = _npy(pred), _npy(gt)
        if len(p) != len(g):
            msg = f'{pred} has {len(p)} maps, {gt} has {len(g)}'
            raise InputError(msg)
        return p, g, [str(i) for i in range(len(p))]
    pred_dir = depth_folder(pred, prefer=('depth', 'depth_pred'))
    gt_dir = depth_folder(gt, prefer=('depth_gt', 'depth'))
    if pred_dir.resolve() == gt_dir.resolve():
        # Without depth_gt/ a sequence's ground truth falls back to its depth/: the
        # prediction would be scored against itself (AbsRel 0).
        missing = f'{gt} has no depth_gt/, so ' if gt_dir != gt else ''
        msg = (
            f'{missing}PRED and GT are the same depth maps ({pred_dir}); pass the ground '
            'truth as GT: a sequence with depth_gt/ (convert --depth model writes the '
            'recorded sensor depth there) or a folder of ground-truth depth PNGs'
        )
        raise InputError(msg)
    pf = {p.name: p for p in sorted(pred_dir.glob('*.png'))}
    gf = {p.name: p for p in sorted(gt_dir.glob('*.png'))}
    names = sorted(set(pf) & set(gf))
    if not names:
        msg = f'no depth PNG names common to {pred} ({len(pf)} files) and {gt} ({len(gf)})'
        raise InputError(msg)
    p_list = [read_depth_png(pf[n], factor) for n in names]
    g_list = [read_depth_png(gf[n], factor) for n in names]
    shapes = {a.shape for a in p_list + g_list}
    if len(shapes) > 1:
        msg = f'depth maps differ in size: {sorted(shapes)}'
        raise InputError(msg)
    return np.stack(p_list), np.stack(g_list), names


def _npy(path: Path) -> DepthStack:
    try:
        return _stack(np.load(path, allow_pickle=False), str(path))
    except (OSError, ValueError) as err:
        msg = f'{path}: cannot read as a depth array ({err})'
        raise InputError(msg) from None
