"""NUC / FFC handling: frozen frames and the offset jump of a flat-field correction.

During an FFC a FLIR Boson closes its shutter and, for about 0.3 s, repeats the last frame
bit for bit; when the stream resumes, the drift the camera accumulated since the last FFC
is gone in one jump of the raw level. Both break downstream stages: repeated frames are
not new observations (ORB-SLAM3 would see a camera that stopped dead), and a level jump
smears anything that learnt the raw level over time (the ``temporal`` refiner, the depth
network's recurrent state). ``NucDetector`` is fed every raw frame in order and says, per
frame, whether it is frozen (drop it) and whether an FFC just ended (reset those stages
before using this frame). Events carry what ``thermbench.json`` records.

Levels are compared through the median of pixel differences, which a hot object entering
part of the view, or the camera moving, barely moves, unlike the mean. It deliberately
does not correct the jump (the refiners and the network re-acquire after a reset), model
the camera's FFC schedule, or read any FFC telemetry a driver may publish.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from thermbench.errors import InputError

if TYPE_CHECKING:
    import numpy.typing as npt


@dataclass(frozen=True)
class NucEvent:
    """One flat-field correction (or, when enabled, an unfrozen level jump).

    Attributes:
        start_s: Stamp of the first frozen frame (the first repeat of the last live frame);
            for an unfrozen jump, the stamp of the frame after it.
        end_s: Stamp of the first live frame after the freeze; the last frozen frame's
            stamp when the stream ended frozen.
        frozen_frames: How many frames were repeats (the caller drops them).
        jump_counts: Level change, first live frame after minus last live frame before,
            as the median of pixel differences (raw counts); None when the stream ended
            before the freeze did.
        noise_counts: How much the level normally changes between consecutive live frames
            (a robust standard deviation over the recent ones, counts): the scale the jump
            is measured against. None with too little history.

    """

    start_s: float
    end_s: float
    frozen_frames: int
    jump_counts: float | None
    noise_counts: float | None

    @property
    def jump_sigma(self) -> float | None:
        """The jump in units of the normal frame-to-frame level change."""
        if self.jump_counts is None or not self.noise_counts:
            return None
        return abs(self.jump_counts) / self.noise_counts

    def to_dict(self) -> dict[str, float | int | None]:
        """A plain dict for ``thermbench.json``."""
        return asdict(self)


@dataclass(frozen=True)
class FrameStatus:
    """What ``NucDetector.update`` learnt from one frame.

    Attributes:
        frozen: The frame repeats its predecessor: drop it.
        level_change_counts: Median pixel difference to the previous live frame; None
            for the first frame and for frozen ones.
        event: An FFC that ended with this (live) frame: reset stateful stages (refiners,
            recurrent depth) before this frame goes through them.

    """

    frozen: bool
    level_change_counts: float | None = None
    event: NucEvent | None = None

    @property
    def reset(self) -> bool:
        """Whether stateful stages must be reset before this frame."""
        return self.event is not None


def median_difference(a: npt.NDArray[np.integer], b: npt.NDArray[np.integer]) -> float:
    """Median of ``a - b`` over all pixels, interpolated within the integer bin.

    Pixel differences are integers, so a plain median moves in whole counts and the
    frame-to-frame level (which wanders by a fraction of a count) would read 0; treating
    each integer as the centre of a unit bin gives the median to a small fraction of a
    count. Computed from a histogram: a few ms for 640x512, no sort.
    """
    if a.ndim == 2 and a.size > 80_000:
        # A quarter of a large frame's pixels pins the median just as well, in a quarter
        # of the time (this runs on every frame of a conversion).
        a, b = a[::2, ::2], b[::2, ::2]
    d = a.astype(np.int32).ravel() - b.astype(np.int32).ravel()
    lo = int(d.min())
    hist = np.bincount(d - lo)
    cum = np.cumsum(hist)
    half = 0.5 * float(cum[-1])
    k = int(np.searchsorted(cum, half))
    below = float(cum[k] - hist[k])
    return lo + k - 0.5 + (half - below) / float(hist[k])


class NucDetector:
    """Finds frozen frames and FFC offset jumps in a raw stream fed in time order.

    A frame is frozen when its mean absolute difference to the previous frame is below
    ``freeze_tolerance_counts`` (a Boson repeats the frame exactly; live frames differ by
    about 3 counts on average from temporal noise alone, so a tolerance of 0.1 never fires
    on them). A run of frozen frames lasting at least ``min_freeze_s`` (from the last live
    frame before to the first after) is an FFC; shorter runs, such as a driver publishing
    a frame twice, are flagged frozen but raise no event. The jump is measured when the
    stream resumes. With ``jump_sigma`` set, a level change of more than ``jump_sigma``
    times the normal frame-to-frame change (and at least ``min_jump_counts``) between two
    live frames is an event too, for drivers that drop the repeated frames themselves;
    off by default, because a fast pan over a large warm surface can do the same.

    ``events`` collects every event so far; call ``finish()`` after the last frame to
    close a freeze the stream ended in.

    """

    def __init__(
        self,
        *,
        freeze_tolerance_counts: float = 0.1,
        min_freeze_s: float = 0.15,
        jump_sigma: float | None = None,
        min_jump_counts: float = 20.0,
        noise_window: int = 30,
    ) -> None:
        if freeze_tolerance_counts < 0 or min_freeze_s < 0 or min_jump_counts < 0:
            msg = 'NUC tolerances must be >= 0'
            raise InputError(msg)
        if noise_window < 5:
            msg = f'the NUC noise window needs >= 5 frames, got {noise_window}'
            raise InputError(msg)
        self.freeze_tolerance_counts = freeze_tolerance_counts
        self.min_freeze_s = min_freeze_s
        self.jump_sigma = jump_sigma
        self.min_jump_counts = min_jump_counts
        self.events: list[NucEvent] = []
        self._levels: deque[float] = deque(maxlen=noise_window)
        self._previous: npt.NDArray[np.unsignedinteger] | None = None
        self._last_live_s = 0.0
        self._last_frozen_s = 0.0
        self._freeze_start_s: float | None = None
        self._frozen_count = 0

    def reset(self) -> None:
        """Start a new stream: forget the previous frame, the level history and events."""
        self.events = []
        self._levels.clear()
        self._previous = None
        self._freeze_start_s = None
        self._frozen_count = 0

    def noise_counts(self) -> float | None:
        """Robust standard deviation of recent frame-to-frame level changes (counts)."""
        if len(self._levels) < 5:
            return None
        levels = np.fromiter(self._levels, dtype=np.float64)
        return float(1.4826 * np.median(np.abs(levels - np.median(levels))))

    def update(self, frame: npt.NDArray[np.unsignedinteger], stamp_s: float) -> FrameStatus:
        """Classify the next frame of the stream.

        Args:
            frame: (H, W) raw frame, uint16 (or uint8), in time order.
            stamp_s: Its stamp in seconds.

        Returns:
            Whether it is frozen, its level change, and the FFC event it ends, if any.

        Raises:
            InputError: A frame that is not a 2-D uint16 or uint8 image.

        """
        dtype = frame.dtype
        if frame.ndim != 2 or dtype.kind != 'u' or dtype.itemsize > 2 or frame.size == 0:
            msg = f'NUC detection needs 2-D uint16 or uint8 frames, got {dtype} {frame.shape}'
            raise InputError(msg)
        if not dtype.isnative:  # a big-endian mono16 buffer: cv2 wants native order
            frame = frame.astype(np.uint16)
        previous = self._previous
        if previous is None or previous.shape != frame.shape:
            # A copy: decoders may hand out views of buffers they reuse. A new size is a
            # new stream: a freeze in progress in the old one ends without an event.
            self._previous = frame.copy()
            self._last_live_s = stamp_s
            self._freeze_start_s = None
            return FrameStatus(frozen=False)
        # cv2's L1 norm: exact for integer frames and ~10x faster than numpy's abs-mean.
        mean_abs = float(cv2.norm(frame, previous, cv2.NORM_L1)) / frame.size
        if mean_abs < self.freeze_tolerance_counts:
            if self._freeze_start_s is None:
                self._freeze_start_s = stamp_s
                self._frozen_count = 0
            self._frozen_count += 1
            self._last_frozen_s = stamp_s
            return FrameStatus(frozen=True)

        level = median_difference(frame, previous)
        self._previous = frame.copy()
        event = None
        if self._freeze_start_s is not None:
            if stamp_s - self._last_live_s >= self.min_freeze_s:
                event = NucEvent(
                    start_s=self._freeze_start_s,
                    end_s=stamp_s,
                    frozen_frames=self._frozen_count,
                    jump_counts=level,
                    noise_counts=self.noise_counts(),
                )
            self._freeze_start_s = None
            # The level change across a freeze spans several frame periods: not noise.
        elif self._is_jump(level):
            event = NucEvent(stamp_s, stamp_s, 0, level, self.noise_counts())
        else:
            self._levels.append(level)
        self._last_live_s = stamp_s
        if event is not None:
            self.events.append(event)
        return FrameStatus(frozen=False, level_change_counts=level, event=event)

    def _is_jump(self, level: float) -> bool:
        if self.jump_sigma is None:
            return False
        noise = self.noise_counts()
        if noise is None:
            return False
        return abs(level) > max(self.min_jump_counts, self.jump_sigma * noise)

    def finish(self) -> NucEvent | None:
        """Close a freeze the stream ended in (an event without a jump), if any."""
        if self._freeze_start_s is None:
            return None
        event = None
        if self._last_frozen_s - self._last_live_s >= self.min_freeze_s:
            event = NucEvent(
                start_s=self._freeze_start_s,
                end_s=self._last_frozen_s,
                frozen_frames=self._frozen_count,
                jump_counts=None,
                noise_counts=self.noise_counts(),
            )
            self.events.append(event)
        self._freeze_start_s = None
        return event


__all__ = ['FrameStatus', 'NucDetector', 'NucEvent', 'median_difference']
