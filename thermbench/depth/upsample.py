"""A model's refined image at the camera's size: its tone mapping carried by a guided fit.

A refinement network runs at its own small size (160x128 for the bundled T-RefNet); its
image enlarged by interpolation is blurred, and the network's padding leaves a bright
band along the border. ``guided_upsample`` keeps what the network does (its local tone
mapping) and takes the detail from the camera's own frame: it equalises the model-size
input's histogram (the same curve serves the full-size frame), fits ``refined ~ a *
equalised + b`` in every window of the model-size frame (least squares, ridge ``eps`` on
``a``: He, Sun and Tang's guided filter), smooths ``a`` and ``b``, enlarges them (they
vary slowly, so interpolation loses nothing) and applies them to the full-size
equalised frame.
The fit leaves out an outer ``band`` of the model's image, where the padding artefact
lives, and that band takes the coefficients of the interior next to it. At the model's
own size the network's image is kept as it is, its band alone replaced by the fit.

Deliberately not here: running the model (``runner``) and the depth output, which is
resized in inverse depth by the runner and never guided by the thermal image (a thermal
edge is not always a depth edge).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    import numpy.typing as npt

#: Window radius of the fit, in model pixels (a 9x9 window, twice: fit, then smoothing).
RADIUS = 4
#: Ridge on the local gain, in squared units of the equalised [0, 1] input (keeps the
#: gain finite in flat windows; see docs/model-contract.md for what was measured).
EPS = 1e-4
#: Outer band of the model's image left out of the fit (model pixels): the bundled
#: T-RefNet's padding brightens its outer 3 rows and columns (measured on real frames).
BAND = 4


def guided_upsample(
    guide_low: npt.NDArray[np.float32],
    target_low: npt.NDArray[np.float32],
    guide: npt.NDArray[np.float32],
    *,
    radius: int = RADIUS,
    eps: float = EPS,
    band: int = BAND,
    curve: bool = True,
) -> npt.NDArray[np.float32]:
    """``target_low``'s tone mapping of ``guide_low``, applied to ``guide``, in [0, 1].

    Args:
        guide_low: The model's input (h, w), float32, normalised to [0, 1].
        target_low: The model's refined image (h, w), float32 in [0, 1].
        guide: The same frame at the camera's size (H, W), normalised as ``guide_low``.
        radius: Window radius in model pixels.
        eps: Ridge on the local gain ``a`` (keeps noise in flat windows from being
            amplified without bound).
        band: Outer model pixels left out of the fit; 0 keeps every pixel. A band that
            leaves fewer than ``2 * radius + 1`` pixels across is narrowed to fit.
        curve: Fit the local linear model on the model-size frame's histogram
            equalisation (``equalise``, applied to both sizes) rather than on the
            min-max input: the ridge then acts on equalised contrast, not on the little
            span a hot object leaves to a wall.

    Returns:
        The refined image (H, W), float32 in [0, 1]. Where ``guide`` is the model's own
        size, the network's image inside the band, the fit only in the band.

    """
    h, w = guide_low.shape
    band = max(0, min(band, (min(h, w) - 2 * radius - 1) // 2))
    inner = (slice(band, h - band), slice(band, w - band))
    x = np.asarray(guide_low[inner], np.float32)
    y = np.asarray(target_low[inner], np.float32)
    if curve:
        eq = equalise(x, span=(float(guide.min()), float(guide.max())))
        x = apply_curve(eq, x)
        guide = apply_curve(eq, guide)
    size = (2 * radius + 1, 2 * radius + 1)

    def mean(a: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        return np.asarray(cv2.boxFilter(a, -1, size, borderType=cv2.BORDER_REFLECT), np.float32)

    mean_x, mean_y = mean(x), mean(y)
    var_x = np.maximum(mean(x * x) - mean_x * mean_x, np.float32(0))
    cov_xy = mean(x * y) - mean_x * mean_y
    gain = np.asarray(cov_xy / (var_x + np.float32(eps)), np.float32)
    offset = np.asarray(mean_y - gain * mean_x, np.float32)
    full_h, full_w = guide.shape

    def spread(c: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        # The band takes the interior's coefficients; then to the camera's size.
        if band:
            c = np.asarray(cv2.copyMakeBorder(c, band, band, band, band, cv2.BORDER_REPLICATE))
        if (full_w, full_h) != (w, h):
            c = np.asarray(cv2.resize(c, (full_w, full_h), interpolation=cv2.INTER_LINEAR))
        return np.asarray(c, np.float32)

    coeffs = [spread(mean(gain)), spread(mean(offset))]
    out = np.clip(coeffs[0] * guide.astype(np.float32, copy=False) + coeffs[1], 0.0, 1.0)
    if (full_w, full_h) == (w, h):
        # At the model's own size the network's image is kept; only its band is refitted.
        out[inner] = np.clip(target_low[inner], 0.0, 1.0)
    return np.asarray(out, np.float32)


def equalise(
    x_low: npt.NDArray[np.float32], *, span: tuple[float, float] | None = None
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """The model-size frame's own histogram equalisation, as a curve (levels, cdf).

    Each distinct level of ``x_low`` maps to the share of pixels below it (ties at their
    middle): a wall that holds half the frame spans half the output range however
    little of the input's span a hot object leaves it. ``span`` (the full-size frame's
    min and max, which area down-sampling pulls in) is mapped to 0 and 1.
    """
    levels, counts = np.unique(x_low.ravel(), return_counts=True)
    cdf = (np.cumsum(counts) - 0.5 * counts) / x_low.size
    if span is not None:
        lo, hi = span
        if lo < levels[0]:
            levels, cdf = np.r_[lo, levels], np.r_[0.0, cdf]
        if hi > levels[-1]:
            levels, cdf = np.r_[levels, hi], np.r_[cdf, 1.0]
    return levels.astype(np.float32), cdf.astype(np.float32)


def apply_curve(
    curve: tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]], x: npt.NDArray[np.float32]
) -> npt.NDArray[np.float32]:
    """``x`` through the curve, interpolated between its levels (clamped at its ends)."""
    levels, cdf = curve
    return np.interp(x, levels, cdf).astype(np.float32)
