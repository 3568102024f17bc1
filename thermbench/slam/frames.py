"""The frames of a TUM RGB-D sequence as ORB-SLAM3 reads them, checked before it runs.

ORB-SLAM3 and its TUM examples stop at the first image they cannot read, which may be
minutes into a run; ``check_frames`` finds a missing, truncated or foreign file, or a frame
of another size, in every listed file before any run starts, from each PNG's first and last
bytes (signature, ``IHDR``, ``IEND``) without decoding it.

``read_image`` is how thermbench decodes a frame: the file's bytes, then ``cv2.imdecode``.
``cv2.imread`` segfaults on a path that is not valid UTF-8 and prints a WARN line on stderr
for a file it cannot open.

Deliberately not here: whether the pixels make sense for tracking (ORB-SLAM3 reports that
as tracking state), and the meaning of depth values (``thermbench.slam.settings``).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from thermbench.errors import InputError
from thermbench.io.tum import read_associations, read_image_list

if TYPE_CHECKING:
    from pathlib import Path

    import numpy.typing as npt

    from thermbench.slam.backend import Mode

_SIGNATURE = b'\x89PNG\r\n\x1a\n'
#: A PNG's last chunk: zero length, ``IEND``, its CRC.
_IEND = b'\x00\x00\x00\x00IEND\xaeB`\x82'


@dataclass(frozen=True)
class Frame:
    """One frame ORB-SLAM3 tracks: its stamp, image and (RGB-D) depth image."""

    stamp_s: float
    image: Path
    depth: Path | None


def listing_name(mode: Mode) -> str:
    """The frame list ORB-SLAM3 reads in ``mode``."""
    return 'associations.txt' if mode == 'rgbd' else 'rgb.txt'


def list_frames(sequence: Path, mode: Mode) -> list[Frame]:
    """The frames of ``sequence`` in file order, from ``associations.txt`` or ``rgb.txt``.

    Raises:
        InputError: A line that is not a TUM listing line (the message names file and line).

    """
    if mode == 'rgbd':
        return [
            Frame(a.rgb_stamp_s, sequence / a.rgb_file, sequence / a.depth_file)
            for a in read_associations(sequence / 'associations.txt')
        ]
    return [Frame(t, sequence / name, None) for t, name in read_image_list(sequence / 'rgb.txt')]


def png_size(path: Path) -> tuple[int, int]:
    """Width and height of a whole PNG file, read from its header; the pixels are not read.

    Raises:
        InputError: Missing, unreadable, not a PNG, or cut short (no ``IEND`` at its end).

    """
    try:
        with path.open('rb') as f:
            head = f.read(24)
            f.seek(0, 2)
            end = f.tell()
            f.seek(max(end - len(_IEND), 0))
            tail = f.read()
    except FileNotFoundError:
        msg = f'{path} does not exist'
        raise InputError(msg) from None
    except OSError as err:
        msg = f'{path}: cannot read it ({err.strerror or err})'
        raise InputError(msg) from None
    if len(head) < 24 or not head.startswith(_SIGNATURE) or head[12:16] != b'IHDR':
        msg = f'{path} is not a PNG image ({end} bytes)'
        raise InputError(msg)
    if tail != _IEND:
        msg = f'{path} is cut short ({end} bytes, no PNG end chunk)'
        raise InputError(msg)
    width, height = struct.unpack('>II', head[16:24])
    return int(width), int(height)


def _size(path: Path) -> tuple[int, int]:
    if path.suffix.lower() == '.png':
        return png_size(path)
    # Not a PNG (TUM sequences are PNG, a user's may not be): decode it to know.
    image = read_image(path)
    if image is None:
        msg = f'{path} is not a readable image'
        raise InputError(msg)
    return int(image.shape[1]), int(image.shape[0])


def check_frames(frames: list[Frame], listing: Path) -> tuple[int, int]:
    """Image size (width, height) shared by every frame, after checking each file.

    Raises:
        InputError: No frames; a file missing, not a PNG or cut short; a frame (or its
            depth) of another size than the first. The message names the file and the line
            of ``listing`` it is on.

    """
    if not frames:
        msg = f'{listing} lists no frames'
        raise InputError(msg)
    size: tuple[int, int] | None = None
    for number, frame in enumerate(frames, start=1):
        for path in (frame.image, frame.depth):
            if path is None:
                continue
            try:
                found = _size(path)
            except InputError as err:
                where = f'frame {number} of {len(frames)} in {listing}'
                msg = f'{err} ({where}); ORB-SLAM3 would stop there'
                raise InputError(msg) from None
            size = size or found
            if found != size:
                msg = (
                    f'{path} is {found[0]}x{found[1]} but the sequence is {size[0]}x{size[1]} '
                    f'(frame {number} of {len(frames)} in {listing}); ORB-SLAM3 needs one size'
                )
                raise InputError(msg)
    assert size is not None
    return size


def read_image(path: Path) -> npt.NDArray[Any] | None:
    """The image at ``path`` as stored (8 or 16 bit, 1 or 3 channels); None if unreadable."""
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError:
        return None
    if data.size == 0:
        return None
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    return None if image is None else np.asarray(image)
