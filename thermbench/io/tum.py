"""TUM RGB-D sequences and TUM trajectory files.

A sequence (docs/sequence-format.md) is what ``convert`` writes and ``run-slam`` reads::

    SEQ/rgb/<t>.png  depth/<t>.png  thermal_raw/<t>.png   <t> = stamp, 6 decimals
    SEQ/depth_gt/<t>.png         sensor depth beside predicted depth/ (for depth-eval)
    SEQ/rgb.txt depth.txt        three "#" header lines as in the TUM benchmark
    SEQ/associations.txt         "t rgb/<t>.png t depth/<t>.png", no header: ORB-SLAM3's
                                 rgbd_tum reads every line as a frame
    SEQ/groundtruth.txt ...      added by the caller (``write_text``, ``write_trajectory``)

``SequenceWriter`` writes it into ``SEQ.partial/`` and renames it to ``SEQ`` only when
the with-block ends without an exception and every file the listings name is there, so a
directory named ``SEQ`` is always complete. While it writes it holds an exclusive lock
(``fcntl.flock`` on ``.SEQ.lock`` beside it): a second writer of the same ``SEQ`` is
refused with the first one's pid, and only a ``SEQ.partial`` whose lock nobody holds (left
by a killed run) is removed. PNG encoding (the slow part) runs on a few threads, with a
bounded number of frames in flight so memory stays flat however long the sequence.

Trajectories are ``timestamp tx ty tz qx qy qz qw`` lines (camera-to-world), read
tolerantly (comments, blank lines, comma or tab separators) but strictly (eight finite
numbers per line and a unit quaternion, or a ``TrajectoryError`` naming file and line).
These are the rules every trajectory reader shares (``tum_values``): the evaluation's
reader (``thermbench.evaluation.formats``) takes the same lines and adds evo's tolerance
of stamps out of order, repeated and in nanoseconds.

Deliberately not here: choosing frames, refining thermal images or registering depth
(``convert`` does that and hands finished arrays to ``add``), and reading sequences for
SLAM beyond the list files.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import logging
import os
import re
import shutil
import threading
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any, Self

import cv2
import numpy as np
import numpy.typing as npt

from thermbench.errors import InputError, SequenceError, ThermbenchError, TrajectoryError
from thermbench.geometry import matrix_to_pose, pose_matrix
from thermbench.io.depthpng import depth_to_png

if TYPE_CHECKING:
    from collections.abc import Callable
    from types import TracebackType

    from thermbench.geometry import FloatArray

log = logging.getLogger(__name__)

#: The list files ``SequenceWriter`` owns; ``write_text`` may not replace them.
LIST_FILES = ('rgb.txt', 'depth.txt', 'associations.txt')
TRAJECTORY_HEADER = '# timestamp tx ty tz qx qy qz qw'
# Encoding speed bounds conversion speed. One fixed row filter and zlib strategy per image
# kind, chosen by CPU time per frame on a simulated 640x512 uav_corridor conversion (issue
# 19; lossless all, so the pixels are the same whatever the choice): 8-bit gray thermal
# Huffman-only + "up" 3.7 ms / 134 KB against 4.8 ms / 143 KB for zlib level 1 + "up";
# 16-bit depth RLE + "up" 7.3 ms / 255 KB against 9.0 ms / 262 KB for level 1 + no filter.
# Colour (BGR) images keep level 1 + "up": Huffman-only is 20 % larger on colour-mapped
# thermal frames, and no faster.
_PNG_GRAY = [
    cv2.IMWRITE_PNG_COMPRESSION, 1,
    cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
    cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP,
]  # fmt: skip
_PNG_BGR = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP]
_PNG_16 = [
    cv2.IMWRITE_PNG_COMPRESSION, 1,
    cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE,
    cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP,
]  # fmt: skip


def stamp_name(stamp_s: float) -> str:
    """A stamp as it names files and fills the list files: seconds with 6 decimals."""
    return f'{stamp_s:.6f}'


def _list_header(kind: str, source: str) -> str:
    # Three lines, as in the TUM benchmark: ORB-SLAM3's mono_tum skips exactly three.
    return f'# {kind}\n# file: {source!r}\n# timestamp filename\n'


def _encode_png(path: Path, image: npt.NDArray[Any]) -> None:
    params = _PNG_GRAY if image.ndim == 2 else _PNG_BGR
    if image.dtype == np.uint16:
        params = _PNG_16
    ok, buf = cv2.imencode('.png', image, params)  # releases the GIL while it compresses
    if not ok:
        msg = f'{path}: OpenCV could not encode the image as PNG'
        raise ThermbenchError(msg)
    path.write_bytes(buf.data)  # the encoder's buffer itself, not a copy of it


def _write_error(path: Path, err: OSError) -> InputError:
    """A failed write as the one-line error the user can act on (a full disk, no rights)."""
    reason = err.strerror or str(err)
    hint = (
        '; free some space or write the sequence elsewhere'
        if err.errno in {errno.ENOSPC, errno.EDQUOT}
        else '; choose a writable directory'
    )
    return InputError(f'{path}: cannot write ({reason}){hint}')


def _write_file(path: Path, text: str) -> None:
    try:
        path.write_text(text, encoding='utf-8')
    except OSError as err:
        raise _write_error(path, err) from None


class _Lock:
    """An exclusive ``fcntl.flock`` on ``path``, taken without waiting; holds the pid.

    The kernel drops the lock when its holder dies, however it dies, so a lock file that
    nobody holds is stale whatever it says. The holder deletes the file on release; a
    writer that locked a file someone deleted meanwhile takes the new one instead.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd: int | None = None

    def acquire(self, *, busy: str) -> None:
        """Take the lock.

        Raises:
            InputError: Another process holds it (``busy`` says what it is doing, with
                its pid), or the lock file cannot be created.

        """
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as err:
                raise _write_error(self.path, err) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                owner = os.read(fd, 32).decode('ascii', 'replace').strip()
                os.close(fd)
                who = f'pid {owner}' if owner.isdigit() else 'pid unknown'
                msg = busy.replace('{who}', who)
                raise InputError(msg) from None
            except BaseException:
                os.close(fd)
                raise
            try:
                held, named = os.fstat(fd), self.path.stat()
                same = (held.st_dev, held.st_ino) == (named.st_dev, named.st_ino)
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the holder before us removed this file: lock the current one
        self._fd = fd
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
            os.write(fd, f'{os.getpid()}\n'.encode())

    def release(self) -> None:
        """Delete the lock file and let go (in that order; see the class docstring)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink()
        os.close(fd)


class WorkPool:
    """Calls run on a few threads with a bound on calls in flight; failures reach the caller.

    ``submit`` waits while ``limit`` calls are queued or running, so memory stays flat when
    the work is slower than what feeds it, and re-raises the first failure of an earlier
    call that has finished. ``workers=0`` runs each call at once in the caller's thread.
    End with ``finish`` (wait for all, re-raise the first failure) or ``close`` (wait for
    the calls running, drop the queued ones: the caller's exception is the one that counts).
    """

    def __init__(self, workers: int, *, limit: int, name: str) -> None:
        self._pool = ThreadPoolExecutor(workers, thread_name_prefix=name) if workers > 0 else None
        self._slots = threading.BoundedSemaphore(max(limit, 1))
        self._pending: deque[Future[None]] = deque()

    def submit(self, fn: Callable[..., None], *args: Any) -> None:
        """Run ``fn(*args)`` in the background (at once with no workers)."""
        if self._pool is None:
            fn(*args)
            return
        self.raise_failures(block=False)
        self._slots.acquire()
        try:
            future = self._pool.submit(fn, *args)
        except BaseException:
            self._slots.release()
            raise
        future.add_done_callback(lambda _: self._slots.release())
        self._pending.append(future)

    def raise_failures(self, *, block: bool) -> None:
        """Re-raise the first failed call; with ``block``, wait for all of them."""
        while self._pending and (block or self._pending[0].done()):
            self._pending.popleft().result()

    def finish(self) -> None:
        """Wait for every call, re-raise the first failure, and stop the threads."""
        try:
            self.raise_failures(block=True)
        finally:
            self.close()

    def close(self) -> None:
        """Wait for the calls running, drop the queued ones, and stop the threads."""
        try:
            if self._pool is not None:
                self._pool.shutdown(wait=True, cancel_futures=True)
                self._pool = None
        finally:
            self._pending.clear()


def staging_paths(path: Path) -> tuple[Path, Path, Path]:
    """What ``SequenceWriter`` creates and removes beside ``path``: partial, replaced, lock."""
    path = Path(path)
    return (
        path.with_name(f'{path.name}.partial'),
        path.with_name(f'{path.name}.replaced'),
        path.with_name(f'.{path.name}.lock'),
    )


class SequenceWriter:
    """Write a TUM RGB-D sequence atomically: ``PATH.partial/``, renamed on success.

    Use as a context manager::

        with SequenceWriter(out, force=args.force) as seq:
            for stamp, image, depth in frames:
                seq.add(stamp, image, depth)
            seq.write_trajectory('groundtruth.txt', stamps, poses)
            seq.write_json('thermbench.json', provenance)

    Args:
        path: The sequence directory to create.
        force: Replace an existing ``path`` (only once the new sequence is complete).
        depth_factor: Depth PNG units per metre (5000 as in TUM).
        keep_raw: Also write the raw 16-bit thermal frames to ``thermal_raw/``.
        depth_gt: Also write ground-truth depth beside predicted depth (``depth_gt/``).
        workers: Threads encoding PNGs; 0 encodes in the calling thread (``add`` may
            then be called from several threads at once, each encoding its own frame).
        source: What the sequence was made from (the bag's name), for the list files'
            ``# file:`` line; empty by default, so that the files do not depend on where
            the sequence is written.

    Raises:
        InputError: On entering: ``path`` exists and ``force`` is False, or another
            process is writing ``path`` (the message gives its pid). On leaving: a file
            could not be written (a full disk, no rights).
        ThermbenchError: On leaving: a file the listings name is missing; nothing is
            published.

    """

    def __init__(
        self,
        path: Path,
        *,
        force: bool = False,
        depth_factor: float = 5000.0,
        keep_raw: bool = False,
        workers: int = 2,
        source: str = '',
        depth_gt: bool = False,
    ) -> None:
        if not (np.isfinite(depth_factor) and depth_factor > 0):
            msg = f'depth factor must be positive, got {depth_factor}'
            raise InputError(msg)
        self.path = Path(path)
        self.partial, self._replaced, lock = staging_paths(self.path)
        self._lock = _Lock(lock)
        self.force = force
        self.depth_factor = float(depth_factor)
        self.keep_raw = keep_raw
        self.depth_gt = depth_gt
        self.workers = max(int(workers), 0)
        self.source = source
        self._rgb: dict[str, bool] = {}  # stamp name -> has depth
        self._gt: set[str] = set()  # stamp names with ground-truth depth
        self._pool: WorkPool | None = None
        self._names = threading.Lock()  # add() from several threads (workers=0)
        self._open = False

    def __enter__(self) -> Self:
        if self.path.exists() and not self.force:
            msg = f'{self.path} exists; pass --force to replace it'
            raise InputError(msg)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            msg = f'{self.path.parent}: cannot create the directory ({err.strerror})'
            raise InputError(msg) from None
        self._lock.acquire(
            busy=f'{self.path} is being written by another thermbench process '
            '({who}); wait for it to finish or choose another output'
        )
        try:
            if self.partial.exists() or self.partial.is_symlink():
                # Left by a run that was killed (its lock is gone): ours to remove.
                _remove(self.partial)
            self.partial.mkdir()
            (self.partial / 'rgb').mkdir()
            if self.keep_raw:
                (self.partial / 'thermal_raw').mkdir()
            if self.depth_gt:
                (self.partial / 'depth_gt').mkdir()
        except OSError as err:
            self._abort()
            msg = f'{self.partial}: cannot create the sequence directory ({err.strerror})'
            raise InputError(msg) from None
        except BaseException:
            self._abort()
            raise
        # PNGs in flight at most: enough to keep every worker busy, few enough that memory
        # stays flat when encoding is slower than producing (add() then waits).
        self._pool = WorkPool(self.workers, limit=2 * self.workers, name='png')
        self._open = True
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            try:
                self._finish()
            except BaseException:
                self._abort()
                raise
        else:
            self._abort()

    @property
    def frames(self) -> int:
        """Frames added so far."""
        return len(self._rgb)

    def add(
        self,
        stamp_s: float,
        image: npt.NDArray[np.uint8],
        depth_m: npt.NDArray[np.float32] | None = None,
        raw: npt.NDArray[np.uint16] | None = None,
        *,
        depth_gt_m: npt.NDArray[np.float32] | None = None,
    ) -> None:
        """Add one frame; its PNGs are encoded in the background.

        Args:
            stamp_s: The frame's stamp (seconds); names its files.
            image: The 8-bit "rgb" image: gray (H, W) or BGR (H, W, 3).
            depth_m: Depth in metres in the same camera, (H, W) float32, 0 = no data; or
                None for a frame without depth (it appears in rgb.txt only).
            raw: The raw 16-bit thermal frame, written when ``keep_raw``.
            depth_gt_m: Ground-truth depth beside a predicted ``depth_m`` (``depth_gt/``,
                same encoding), when the writer was made with ``depth_gt``.

        Raises:
            InputError: Two frames with the same stamp at microsecond resolution.
            ValueError: Wrong dtype or shape, or NaN/negative depth.
            ThermbenchError: Writing an earlier frame failed.

        """
        if not self._open:
            msg = 'SequenceWriter.add() outside its with-block'
            raise RuntimeError(msg)
        if self._pool is not None:
            self._pool.raise_failures(block=False)
        name = stamp_name(stamp_s)
        img = np.asarray(image)
        if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
            msg = f'image must be uint8 (H, W) or (H, W, 3), got {img.dtype} {img.shape}'
            raise ValueError(msg)
        jobs: list[tuple[Path, npt.NDArray[Any]]] = [(self.partial / 'rgb' / f'{name}.png', img)]
        if depth_m is not None:
            if np.shape(depth_m) != img.shape[:2]:
                msg = f'depth {np.shape(depth_m)} and image {img.shape[:2]} differ in size'
                raise ValueError(msg)
            (self.partial / 'depth').mkdir(exist_ok=True)
            png = depth_to_png(depth_m, self.depth_factor)  # validates here, not in a thread
            jobs.append((self.partial / 'depth' / f'{name}.png', png))
        if depth_gt_m is not None:
            if not self.depth_gt:
                msg = 'depth_gt_m given but the writer was made without depth_gt'
                raise ValueError(msg)
            if np.shape(depth_gt_m) != img.shape[:2]:
                msg = f'depth_gt {np.shape(depth_gt_m)} and image {img.shape[:2]} differ in size'
                raise ValueError(msg)
            png_gt = depth_to_png(depth_gt_m, self.depth_factor)
            jobs.append((self.partial / 'depth_gt' / f'{name}.png', png_gt))
        if self.keep_raw:
            if raw is None:
                msg = 'keep_raw is set but the frame has no raw image'
                raise ValueError(msg)
            raw_arr = np.asarray(raw)
            if raw_arr.dtype != np.uint16 or raw_arr.ndim != 2:
                msg = f'raw must be uint16 (H, W), got {raw_arr.dtype} {raw_arr.shape}'
                raise ValueError(msg)
            jobs.append((self.partial / 'thermal_raw' / f'{name}.png', raw_arr))
        with self._names:
            if name in self._rgb:
                msg = (
                    f'{self.path}: two frames have the stamp {name}; frames need distinct '
                    'stamps at microsecond resolution'
                )
                raise InputError(msg)
            self._rgb[name] = depth_m is not None
            if depth_gt_m is not None:
                self._gt.add(name)
        for path, array in jobs:
            self._submit(path, array)

    def write_text(self, name: str, text: str) -> Path:
        """Write an extra file into the sequence (e.g. ``orbslam3.yaml``) now.

        Raises:
            ValueError: ``name`` leaves the sequence or is one of the list files.

        """
        path = self._extra(name)
        _write_file(path, text)
        return path

    def write_json(self, name: str, obj: Any) -> Path:
        """Write ``obj`` as indented JSON into the sequence (e.g. ``thermbench.json``)."""
        return self.write_text(name, json.dumps(obj, indent=2) + '\n')

    def write_trajectory(self, name: str, stamps_s: npt.ArrayLike, poses: npt.ArrayLike) -> Path:
        """Write a TUM trajectory into the sequence (e.g. ``groundtruth.txt``)."""
        return self.write_text(name, trajectory_text(stamps_s, poses))

    def _extra(self, name: str) -> Path:
        if not self._open:
            msg = 'SequenceWriter: write_text()/write_json() outside its with-block'
            raise RuntimeError(msg)
        rel = PurePosixPath(name)
        if rel.is_absolute() or '..' in rel.parts or not rel.parts:
            msg = f'extra file name {name!r} must be a relative path inside the sequence'
            raise ValueError(msg)
        if str(rel) in LIST_FILES:
            msg = f'{name} is written by SequenceWriter itself'
            raise ValueError(msg)
        path = self.partial.joinpath(*rel.parts)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise _write_error(path.parent, err) from None
        return path

    def _submit(self, path: Path, array: npt.NDArray[Any]) -> None:
        assert self._pool is not None  # made on entering, like _open
        # Encoded later: a copy, as callers may reuse their buffers for the next frame.
        # Encoded now: the caller's array as it is.
        array = np.array(array, copy=True, order='C') if self.workers else np.asarray(array)
        self._pool.submit(self._encode, path, array)

    @staticmethod
    def _encode(path: Path, array: npt.NDArray[Any]) -> None:
        try:
            _encode_png(path, array)
        except OSError as err:
            raise _write_error(path, err) from None

    def _finish(self) -> None:
        if self._pool is not None:
            self._pool.finish()
        names = sorted(self._rgb, key=float)
        rgb = [f'{n} rgb/{n}.png\n' for n in names]
        with_depth = [n for n in names if self._rgb[n]]
        _write_file(
            self.partial / 'rgb.txt', _list_header('color images', self.source) + ''.join(rgb)
        )
        if with_depth:
            depth = [f'{n} depth/{n}.png\n' for n in with_depth]
            assoc = [f'{n} rgb/{n}.png {n} depth/{n}.png\n' for n in with_depth]
            _write_file(
                self.partial / 'depth.txt', _list_header('depth maps', self.source) + ''.join(depth)
            )
            _write_file(self.partial / 'associations.txt', ''.join(assoc))
        self._check_complete(names)
        self._publish()

    def _check_complete(self, names: list[str]) -> None:
        """Refuse to publish a sequence that lacks a file its listings name.

        Every encoding reported success by now, so a missing file means something outside
        this writer removed it (another process, a user); the sequence is then not what
        the listings say and must not appear under its final name.
        """
        dirs = ['rgb'] + (['thermal_raw'] if self.keep_raw else [])
        expected = [self.partial / d / f'{n}.png' for n in names for d in dirs]
        expected += [self.partial / 'depth' / f'{n}.png' for n in names if self._rgb[n]]
        expected += [self.partial / 'depth_gt' / f'{n}.png' for n in names if n in self._gt]
        if missing := [p for p in expected if not p.is_file()]:
            msg = (
                f'{self.partial}: {len(missing)} of {len(expected)} files the listings name '
                f'are missing (first: {missing[0].relative_to(self.partial)}); was it changed '
                f'by another process? {self.path} was not written'
            )
            raise ThermbenchError(msg)

    def _publish(self) -> None:
        """Rename the finished ``PATH.partial`` to ``PATH`` (replacing it with ``force``)."""
        old: Path | None = None
        if self.path.exists() or self.path.is_symlink():
            if not self.force:
                msg = f'{self.path} appeared while writing; pass --force to replace it'
                raise InputError(msg)
            old = self._replaced
            if old.exists():
                _remove(old)
            self.path.rename(old)
        try:
            self.partial.rename(self.path)
        except OSError as err:
            if old is not None:
                old.rename(self.path)  # put the previous sequence back
            raise _write_error(self.path, err) from None
        self._open = False
        try:
            if old is not None:
                _remove(old)
        finally:
            self._lock.release()

    def _abort(self) -> None:
        """Stop the encoders, remove ``PATH.partial`` and let go of the lock.

        Runs for any exception (Ctrl-C and SIGTERM included), so each step runs even when
        the one before it is interrupted.
        """
        self._open = False
        try:
            if self._pool is not None:
                self._pool.close()
        finally:
            try:
                if self.partial.exists() or self.partial.is_symlink():
                    _remove(self.partial)
            except OSError as err:
                # Never hide the exception that brought us here; the next run removes
                # the partial directory as stale once the lock is gone.
                log.warning('could not remove %s: %s', self.partial, err)
            finally:
                self._lock.release()


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        # An encoder interrupted mid-write may still add a file while the tree goes: retry.
        for _ in range(3):
            try:
                shutil.rmtree(path)
            except FileNotFoundError:
                return
            except OSError:
                continue
            return
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


# --- trajectories ---------------------------------------------------------------------


def trajectory_text(stamps_s: npt.ArrayLike, poses: npt.ArrayLike, *, header: bool = True) -> str:
    """Poses as TUM trajectory text, one ``timestamp tx ty tz qx qy qz qw`` line each.

    Args:
        stamps_s: (N,) stamps in seconds.
        poses: (N, 4, 4) camera-to-world transforms.
        header: Start with ``# timestamp tx ty tz qx qy qz qw`` (as groundtruth.txt).

    Raises:
        ValueError: Shapes disagree or a value is not finite.

    """
    stamps = np.asarray(stamps_s, dtype=np.float64).reshape(-1)
    mats = np.asarray(poses, dtype=np.float64)
    if mats.shape != (len(stamps), 4, 4):
        msg = f'expected {len(stamps)} poses of shape (4, 4), got {mats.shape}'
        raise ValueError(msg)
    if not (np.isfinite(stamps).all() and np.isfinite(mats).all()):
        msg = 'trajectory has non-finite stamps or poses'
        raise ValueError(msg)
    lines = [TRAJECTORY_HEADER] if header else []
    for stamp, mat in zip(stamps, mats, strict=True):
        t, q = matrix_to_pose(mat)
        # Enough digits that reading back reproduces the pose to better than 1e-9.
        lines.append(
            f'{stamp:.9f} {t[0]:.10f} {t[1]:.10f} {t[2]:.10f} '
            f'{q[0]:.12f} {q[1]:.12f} {q[2]:.12f} {q[3]:.12f}'
        )
    return '\n'.join(lines) + '\n' if lines else ''


def write_trajectory(
    path: Path, stamps_s: npt.ArrayLike, poses: npt.ArrayLike, *, header: bool = True
) -> None:
    """Write a TUM trajectory file (see ``trajectory_text``).

    Raises:
        InputError: The file cannot be written (a full disk, no rights).

    """
    _write_file(Path(path), trajectory_text(stamps_s, poses, header=header))


_SPLIT = re.compile(r'[\s,]+')
#: What a TUM trajectory line holds, for messages.
TUM_COLUMNS = 'timestamp tx ty tz qx qy qz qw'


@dataclass(frozen=True)
class TextTable:
    """The data lines of a sequence text file, split into fields by the TUM tools' rules.

    Commas and tabs separate like spaces; blank lines and lines starting with ``#`` are
    skipped; a UTF-8 byte order mark is ignored.

    Attributes:
        rows: Each data line's fields.
        numbers: Their 1-based line numbers.
        comment: The last ``#`` line before the first data line, without the ``#`` (where
            a CSV names its columns); None if there is none.
        commas: Whether the first data line is comma-separated.

    """

    rows: list[list[str]]
    numbers: list[int]
    comment: str | None
    commas: bool


def read_table(path: Path, *, error: type[InputError] = SequenceError, what: str = '') -> TextTable:
    """The data lines of a text file; see ``TextTable``. An empty file gives no rows.

    Args:
        path: The file.
        error: The class raised when it cannot be read.
        what: Said after "cannot read" in that message (e.g. ``' the trajectory'``).

    Raises:
        InputError: ``error``: unreadable, or not UTF-8 text.

    """
    try:
        text = Path(path).read_text(encoding='utf-8-sig')
    except (OSError, UnicodeDecodeError) as err:
        msg = f'{path}: cannot read{what} ({err})'
        raise error(msg) from None
    rows: list[list[str]] = []
    numbers: list[int] = []
    comment: str | None = None
    commas = False
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith('#'):
            if not rows:
                comment = stripped.lstrip('#').strip()
            continue
        comma = ',' in stripped
        if not rows:
            commas = comma
        # str.split is several times faster than the regular expression
        rows.append([f for f in _SPLIT.split(stripped) if f] if comma else stripped.split())
        numbers.append(number)
    return TextTable(rows=rows, numbers=numbers, comment=comment if rows else None, commas=commas)


def table_values(
    path: Path | str,
    rows: list[list[str]],
    numbers: list[int],
    *,
    error: type[InputError] = TrajectoryError,
) -> FloatArray:
    """Rows of equally many fields as a float64 (N, columns) array (N = 0: shape (0, 0)).

    Raises:
        InputError: ``error``: a field that is not a number; names file and line.

    """
    if not rows:
        return np.empty((0, 0))
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError:
        bad = next((i for i, r in enumerate(rows) if not _all_floats(r)), None)
        if bad is None:  # every field a number: the lines differ in length
            msg = f'{path}: lines of {len(rows[0])} and of other numbers of columns'
            raise error(msg) from None
        msg = f'{path}:{numbers[bad]}: not a number in {" ".join(rows[bad])!r}'
        raise error(msg) from None


def _all_floats(fields: list[str]) -> bool:
    try:
        [float(f) for f in fields]
    except ValueError:
        return False
    return True


def tum_values(
    path: Path | str, rows: list[list[str]], numbers: list[int], *, twelve: str = ''
) -> FloatArray:
    """TUM trajectory lines as a float64 (N, 8) array in file order: the rules every reader shares.

    Eight fields per line, each a finite number. What a reader does beyond (units, order,
    repeats, quaternion length) is its own: ``read_trajectory`` below for a sequence,
    ``thermbench.evaluation.formats`` for evaluation.

    Args:
        path: The file, for messages.
        rows: Its lines' fields (``TextTable.rows``).
        numbers: Their line numbers.
        twelve: Added to the message for a line of 12 numbers (a reader's remedy).

    Raises:
        TrajectoryError: A line without eight fields, one that is not a number, NaN or
            infinite; names file and line.

    """
    for fields, number in zip(rows, numbers, strict=True):
        if len(fields) != 8:
            msg = f'{path}:{number}: expected 8 columns ({TUM_COLUMNS}), got {len(fields)}'
            if len(fields) == 12:
                msg += twelve
            raise TrajectoryError(msg)
    return finite_values(path, table_values(path, rows, numbers).reshape(-1, 8), numbers)


def finite_values(path: Path | str, values: FloatArray, numbers: list[int]) -> FloatArray:
    """``values`` (one row per line of ``numbers``) if every one is finite.

    Raises:
        TrajectoryError: A NaN or infinite value; names file and line.

    """
    finite = np.isfinite(values).all(axis=1)
    if not finite.all():
        msg = f'{path}:{numbers[int(np.argmin(finite))]}: NaN or infinite value'
        raise TrajectoryError(msg)
    return values


@dataclass(frozen=True)
class PlainTable:
    """A text file of plain lines of numbers, read at once (``read_plain``).

    Attributes:
        values: float64 (N, columns), one row per data line.
        numbers: The data lines' 1-based line numbers.
        comment: As ``TextTable.comment``.

    """

    values: FloatArray
    numbers: list[int]
    comment: str | None


_NUMBER_BYTES = b'0123456789.-+eE'
_BOM = b'\xef\xbb\xbf'


def read_plain(path: Path) -> PlainTable | None:
    """The numbers of a plain file at once, or None: a fast path to ``read_table``.

    Plain: ASCII; ``#`` lines only before the first data line; then lines of as many
    fields as the first of them, of digits, signs, points and exponents separated by single spaces,
    ending in ``\\n``, none blank (what ORB-SLAM3, ``np.savetxt`` and thermbench write).
    Such a file gives the values ``read_table`` and ``table_values`` give, from one split
    and one conversion instead of a split per line (0.2 s less per 100k lines). Any
    other file, or one that cannot be read, gives None: read it with ``read_table``,
    which gives the same values or the message that names the line.
    """
    try:
        data = Path(path).read_bytes()
    except OSError:
        return None
    start = len(_BOM) if data.startswith(_BOM) else 0
    comment: str | None = None
    first = 1
    while data.startswith(b'#', start):
        end = data.find(b'\n', start)
        line = data[start:end]
        if end < 0 or not line.isascii() or any(c < 32 for c in line):
            return None  # splitlines would break such a line where a split on \n does not
        comment = line.decode('ascii').strip().lstrip('#').strip()
        start, first = end + 1, first + 1
    body = data[start:-1] if data.endswith(b'\n') else data[start:]
    lines = body.count(b'\n') + 1
    columns = body[: body.find(b'\n')].count(b' ') + 1 if lines > 1 else body.count(b' ') + 1
    between = b' ' * (columns - 1)
    if not body or body.translate(None, _NUMBER_BYTES) != (between + b'\n') * (lines - 1) + between:
        return None
    fields = body.split()
    if len(fields) != lines * columns:
        return None  # two spaces in a row, or one at a line's end: an empty field
    try:
        # numpy parses bytes as it parses str (correctly rounded), twice as fast
        values = np.array(fields, dtype=np.float64)
    except ValueError:
        return None  # e.g. '1e': read_table's path names the line
    return PlainTable(values.reshape(lines, columns), list(range(first, first + lines)), comment)


def read_trajectory(path: Path) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Read a TUM trajectory strictly: (N,) stamps and (N, 4, 4) camera-to-world poses.

    The lines as ``tum_values`` reads them, each quaternion of unit length, in file order;
    a file without pose lines gives N = 0 (slam decides whether that is a failed run).

    Raises:
        TrajectoryError: Unreadable, a line without exactly eight numbers, a NaN or
            infinite value, or a quaternion far from unit length; names file and line.

    """
    table = read_table(path, error=TrajectoryError)
    values = tum_values(path, table.rows, table.numbers)
    if not len(values):
        return np.empty(0), np.empty((0, 4, 4))
    # Row by row, as poses were always normalised: the same bits as before.
    norms = np.array([float(np.linalg.norm(v[4:])) for v in values])
    if (far := np.abs(norms - 1.0) > 1e-2).any():
        bad = int(np.argmax(far))
        msg = (
            f'{path}:{table.numbers[bad]}: quaternion (qx qy qz qw) has length '
            f'{norms[bad]:.4g}, not 1; is the column order {TUM_COLUMNS}?'
        )
        raise TrajectoryError(msg)
    poses = [pose_matrix(v[1:4], v[4:] / n) for v, n in zip(values, norms, strict=True)]
    return values[:, 0].copy(), np.stack(poses)


@dataclass(frozen=True)
class Association:
    """One line of ``associations.txt``: an rgb image and the depth image that goes with it."""

    rgb_stamp_s: float
    rgb_file: str
    depth_stamp_s: float
    depth_file: str


def read_associations(path: Path) -> list[Association]:
    """Read an associations file by the TUM benchmark's ``associate.py`` rules.

    Raises:
        SequenceError: A line that is not ``t rgb_file t depth_file``; names file and line.

    """
    table = read_table(path)
    out: list[Association] = []
    for fields, number in zip(table.rows, table.numbers, strict=True):
        where = f'{path}:{number}'
        if len(fields) != 4:
            msg = f'{where}: expected "t rgb_file t depth_file", got {len(fields)} columns'
            raise SequenceError(msg)
        try:
            out.append(Association(float(fields[0]), fields[1], float(fields[2]), fields[3]))
        except ValueError:
            msg = f'{where}: a stamp is not a number'
            raise SequenceError(msg) from None
    return out


def read_image_list(path: Path) -> list[tuple[float, str]]:
    """Read ``rgb.txt`` or ``depth.txt``: (stamp, file) pairs in file order.

    Raises:
        SequenceError: A line that is not ``timestamp filename``; names file and line.

    """
    table = read_table(path)
    out: list[tuple[float, str]] = []
    for fields, number in zip(table.rows, table.numbers, strict=True):
        if len(fields) != 2:
            msg = f'{path}:{number}: expected "timestamp filename", got {len(fields)} columns'
            raise SequenceError(msg)
        try:
            out.append((float(fields[0]), fields[1]))
        except ValueError:
            msg = f'{path}:{number}: the stamp {fields[0]!r} is not a number'
            raise SequenceError(msg) from None
    return out
