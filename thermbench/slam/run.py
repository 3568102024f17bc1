"""``run-slam`` as a library: settings, vocabulary, run directories, repeats, honest counts.

One call runs ORB-SLAM3 ``runs`` times on a TUM sequence (ORB-SLAM3 is not deterministic,
so one run proves little) and leaves, KISS-ICP style::

    OUT/<sequence>/<timestamp>/          the session (``OUT/<sequence>/latest`` points here)
        settings.yaml                    the settings used (overrides applied)
        session.json                     what was asked for (written first: runs planned)
        summary.json                     every run's counts and their spread
        run_01/ ...                      one directory per run: CameraTrajectory.txt,
                                         KeyFrameTrajectory.txt, tracking.csv, orbslam3.log,
                                         run.json

A session is written as ``<timestamp>.partial`` and renamed when done; one whose runs all
failed, or that was interrupted (Ctrl-C, SIGTERM: every ORB-SLAM3 child is ended first), is
renamed ``<timestamp>.failed`` and kept, logs and all, for a look. A run is done only when
its trajectory parses. Input problems (sequence, frames, settings, vocabulary, executable,
options, an output that overlaps the input or cannot be written) are found before any run
starts and leave no session behind.

Tracking is counted honestly: a frame is tracked only if ORB-SLAM3 says OK *and* it has
map points behind it (it says OK on frames with none), RECENTLY_LOST frames are counted
apart (their poses are in the trajectory), and lost segments and new maps are listed.
"""

from __future__ import annotations

import csv
import errno
import hashlib
import json
import logging
import math
import os
import shutil
import signal
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import suppress
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Literal

import numpy as np

from thermbench import __version__
from thermbench.errors import InputError, ThermbenchError
from thermbench.io.paths import check_output_apart
from thermbench.io.tum import read_trajectory
from thermbench.slam.backend import (
    KEYFRAME_TRAJECTORY,
    SESSION_JSON,
    Backend,
    Mode,
    SlamJob,
    SlamResult,
)
from thermbench.slam.frames import check_frames, list_frames, listing_name
from thermbench.slam.process import Cancelled, Children
from thermbench.slam.settings import apply_overrides, parse_settings, validate_settings
from thermbench.slam.vocabulary import check_vocabulary, default_vocabulary

log = logging.getLogger(__name__)

BackendName = Literal['embedded', 'binary']


@dataclass
class Tracking:
    """What the per-frame log of one run says."""

    frames: int = 0
    tracked_ok: int = 0
    ok_without_points: int = 0
    recently_lost: int = 0
    not_initialised: int = 0
    lost_segments: list[tuple[float, float]] = field(default_factory=list)
    maps: int = 0
    keyframes: int = 0
    ms_median: float | None = None
    ms_p95: float | None = None
    ms_max: float | None = None

    @property
    def ok_fraction(self) -> float:
        """Share of frames tracked with map points behind them."""
        return self.tracked_ok / self.frames if self.frames else 0.0


@dataclass
class RunReport:
    """One run: where it is, whether it worked, and its counts."""

    index: int
    run_dir: str
    ok: bool
    error: str | None = None
    warnings: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    tracking: Tracking | None = None


@dataclass
class SessionReport:
    """All runs of one ``run-slam`` call."""

    session_dir: Path
    sequence: str
    backend: str
    runs: list[RunReport]

    @property
    def succeeded(self) -> list[RunReport]:
        """The runs that produced a trajectory."""
        return [r for r in self.runs if r.ok]


def check_sequence(sequence: Path, mode: Mode) -> tuple[int, int]:
    """Image size (width, height) of a TUM sequence, after checking it is one.

    Every listed image (and depth image) is checked from its header (``check_frames``):
    a file ORB-SLAM3 cannot read stops it mid-run.

    Raises:
        InputError: Not a directory, no rgb.txt / associations.txt, a malformed line, a
            listed file missing, not a whole PNG, or of another size.

    """
    if not sequence.is_dir():
        msg = f'{sequence} is not a directory; run-slam takes a TUM RGB-D sequence directory'
        raise InputError(msg)
    listing = listing_name(mode)
    if not (sequence / listing).is_file():
        hint = (
            'convert it with thermbench convert bag'
            if not (sequence / 'rgb.txt').is_file()
            else 'it has no depth: use --mode mono, or convert with --depth sensor'
        )
        msg = f'{sequence} is not a TUM RGB-D sequence (no {listing}); {hint}'
        raise InputError(msg)
    return check_frames(list_frames(sequence, mode), sequence / listing)


def resolve_settings(
    sequence: Path,
    settings: Path | None,
    overrides: list[str],
    *,
    image_size: tuple[int, int],
    mode: Mode,
) -> str:
    """The settings text to run with: the sequence's or ``settings``, overrides applied.

    Raises:
        InputError: Missing file, malformed value, wrong type, size not the sequence's.

    """
    path = settings or sequence / 'orbslam3.yaml'
    if not path.is_file():
        msg = (
            f'no ORB-SLAM3 settings: {path} does not exist; pass --settings FILE (see '
            'orbslam3_configs/)'
        )
        raise InputError(msg)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        msg = f'{path}: cannot read the ORB-SLAM3 settings ({err})'
        raise InputError(msg) from None
    text = apply_overrides(text, overrides, source=str(path))
    validate_settings(
        parse_settings(text, source=str(path)),
        image_size=image_size,
        rgbd=mode == 'rgbd',
        source=str(path),
    )
    return text


def resolve_vocabulary(vocabulary: Path | None) -> Path:
    """The vocabulary to use (``--vocab``, else the shipped one), checked.

    Raises:
        InputError: Missing or malformed (a bad file would crash ORB-SLAM3).

    """
    path = vocabulary or default_vocabulary()
    check_vocabulary(path)
    return path


def tally_tracking(run_dir: Path) -> Tracking | None:
    """Counts from a run's ``tracking.csv``, which gains its keyframe column here.

    None where the backend wrote no per-frame log (a binary cannot).
    """
    path = run_dir / 'tracking.csv'
    if not path.is_file():
        return None
    with path.open() as f:
        rows = list(csv.DictReader(f))
    keyframe_stamps = set()
    kf = run_dir / KEYFRAME_TRAJECTORY
    if kf.is_file():
        keyframe_stamps = {
            f'{float(line.split()[0]):.6f}'
            for line in kf.read_text().splitlines()
            if line.strip() and not line.startswith('#')
        }
    tr = Tracking(frames=len(rows), keyframes=len(keyframe_stamps))
    initialised = False
    lost_from: float | None = None
    for row in rows:
        stamp, state, points = float(row['stamp']), row['state'], int(row['tracked_points'])
        good = state == 'OK' and points > 0
        tr.tracked_ok += good
        tr.ok_without_points += state == 'OK' and points == 0
        tr.recently_lost += state == 'RECENTLY_LOST'
        tr.not_initialised += state in {'NOT_INITIALIZED', 'NO_IMAGES_YET', 'SYSTEM_NOT_READY'}
        if good and not initialised:
            initialised = True
            tr.maps += 1
        elif initialised and state == 'NOT_INITIALIZED' and lost_from is None:
            tr.maps += 1  # ORB-SLAM3's Atlas starts a new map after losing track
        if initialised and not good and lost_from is None:
            lost_from = stamp
        elif good and lost_from is not None:
            tr.lost_segments.append((lost_from, stamp))
            lost_from = None
    if lost_from is not None and rows:
        tr.lost_segments.append((lost_from, float(rows[-1]['stamp'])))
    ms = np.array([float(r['ms']) for r in rows if r.get('ms')])
    if ms.size:
        tr.ms_median, tr.ms_p95, tr.ms_max = (
            float(np.median(ms)),
            float(np.percentile(ms, 95)),
            float(ms.max()),
        )
    # Mark keyframes in the per-frame log too.
    with path.open('w', newline='') as f:
        out = csv.writer(f)
        out.writerow(['stamp', 'state', 'tracked_points', 'ms', 'keyframe'])
        for row in rows:
            out.writerow(
                [
                    row['stamp'],
                    row['state'],
                    row['tracked_points'],
                    row['ms'],
                    int(row['stamp'] in keyframe_stamps),
                ]
            )
    return tr


def _versions(backend: str) -> dict[str, str]:
    out = {'thermbench': __version__}
    if backend == 'embedded':
        with suppress(metadata.PackageNotFoundError):
            out['pyorbslam3'] = metadata.version('pyorbslam3')
    return out


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def make_backend(
    name: BackendName, *, orbslam3_bin: Path | None = None, mode: Mode = 'rgbd'
) -> Backend:
    """The backend called ``name``, checked for ``mode`` before any run.

    Raises:
        InputError: Unknown name, the extra missing, the binary missing, not executable or
            the example of the other mode.

    """
    if name == 'embedded':
        from thermbench.slam.embedded import EmbeddedBackend

        return EmbeddedBackend()
    if name == 'binary':
        from thermbench.slam.binary import BinaryBackend

        binary = BinaryBackend(orbslam3_bin)
        binary.executable_for(mode)
        return binary
    msg = f'unknown backend {name!r}; choose embedded or binary'
    raise InputError(msg)


def run_slam(
    sequence: Path,
    *,
    backend: BackendName = 'embedded',
    out_root: Path = Path('runs'),
    settings: Path | None = None,
    overrides: list[str] | None = None,
    vocabulary: Path | None = None,
    mode: Mode = 'rgbd',
    runs: int = 1,
    jobs: int = 1,
    timeout_s: float | None = 600.0,
    orbslam3_bin: Path | None = None,
) -> SessionReport:
    """Run ORB-SLAM3 ``runs`` times on ``sequence``; see the module docstring.

    Raises:
        InputError: Bad sequence, settings, vocabulary, options or backend; an output that
            overlaps the sequence, or that cannot be written (read-only, disk full).
        ThermbenchError: Every run failed (the first failure's message, and where the
            session's logs are).
        KeyboardInterrupt: Interrupted; every ORB-SLAM3 child has been ended and the
            session renamed ``.failed``.

    """
    if runs < 1 or jobs < 1:
        msg = f'--runs and --jobs must be 1 or more, got {runs} and {jobs}'
        raise InputError(msg)
    if mode not in ('rgbd', 'mono'):
        msg = f'--mode {mode!r}: choose rgbd or mono'
        raise InputError(msg)
    if timeout_s is not None and not timeout_s > 0:  # NaN too
        msg = f'--timeout must be more than 0 seconds, got {timeout_s:g}'
        raise InputError(msg)
    if timeout_s is not None and math.isinf(timeout_s):
        timeout_s = None
    size = check_sequence(sequence, mode)
    text = resolve_settings(sequence, settings, overrides or [], image_size=size, mode=mode)
    vocab = resolve_vocabulary(vocabulary)
    impl = make_backend(backend, orbslam3_bin=orbslam3_bin, mode=mode)
    # The session's folder name is the sequence's, in text ORB-SLAM3 can take as a path.
    name = os.fsencode(sequence.resolve().name).decode('utf-8', 'replace')
    parent = out_root / name
    check_output_apart(parent, [sequence], what=f'--out {out_root}: the session folder')
    if impl.name == 'embedded':
        _check_utf8(vocab, what='--vocab')
        _check_utf8(out_root.resolve(), what='--out')

    partial, final, made = _new_session(parent)
    try:
        settings_path = partial / 'settings.yaml'
        _write(settings_path, text)
        # What was asked for, before any run starts: an interrupted session has no
        # summary, and `ate --allow-partial` still says how many runs of how many it has.
        plan = {'sequence': str(sequence), 'backend': impl.name, 'mode': mode, 'runs': runs}
        _write(partial / SESSION_JSON, json.dumps(plan, indent=2))
        context = _Session(
            sequence=sequence,
            partial=partial,
            final=final,
            settings=settings_path,
            vocabulary=vocab,
            mode=mode,
            timeout_s=timeout_s,
            backend=impl,
        )
        reports = _run_all(context, runs=runs, jobs=jobs)
        session = SessionReport(
            session_dir=final, sequence=str(sequence), backend=impl.name, runs=reports
        )
        _write(partial / 'summary.json', json.dumps(_summary(session), indent=2, default=str))
    except InputError:
        # An output that cannot be written, or an input a run found bad: nothing worth
        # keeping, and a full disk gets its space back.
        shutil.rmtree(partial, ignore_errors=True)
        for folder in made:
            with suppress(OSError):
                folder.rmdir()  # only if empty: another run may have used it meanwhile
        raise
    except BaseException:
        _set_aside(partial, final)
        raise
    if not session.succeeded:
        failed = _set_aside(partial, final)
        first = reports[0].error or 'unknown failure'
        msg = f'{first.replace(str(final), str(failed))} (all {runs} run(s) failed; see {failed})'
        raise ThermbenchError(msg)
    try:
        partial.rename(final)
    except OSError as err:
        msg = (
            f'cannot publish the session {final} ({err.strerror or err}); its runs are in {partial}'
        )
        raise InputError(msg) from None
    _point_latest(parent, final)
    return session


#: Below this much free space, a failed run is put down to the disk, not to ORB-SLAM3.
_DISK_FULL_BYTES = 1 << 20


def _write_error(path: Path, err: OSError) -> InputError:
    remedy = 'free some space or ' if err.errno in (errno.ENOSPC, errno.EDQUOT) else ''
    msg = f'cannot write {path} ({err.strerror or err}); {remedy}choose another --out'
    return InputError(msg)


def _write(path: Path, text: str) -> None:
    try:
        path.write_text(text, encoding='utf-8')
    except OSError as err:
        raise _write_error(path, err) from None


def _check_utf8(path: Path, *, what: str) -> None:
    try:
        os.fsencode(path).decode('utf-8')
    except UnicodeDecodeError:
        msg = (
            f'{what} {path} is not valid UTF-8, which the embedded ORB-SLAM3 needs for its '
            'paths; rename it or use --backend binary'
        )
        raise InputError(msg) from None


def _new_session(parent: Path) -> tuple[Path, Path, list[Path]]:
    """A new, empty ``<timestamp>.partial`` under ``parent``, the name it will get, and the
    folders above it that were made for it (to remove if the session is given up).

    Raises:
        InputError: ``parent`` cannot be written.

    """
    stamp = time.strftime('%Y%m%d-%H%M%S')
    made = [p for p in (parent, *parent.parents) if not p.exists()]
    for suffix in range(1, 1000):
        final = parent / (stamp if suffix == 1 else f'{stamp}-{suffix}')
        taken = [final.with_name(final.name + s) for s in ('', '.partial', '.failed')]
        if any(p.exists() or p.is_symlink() for p in taken):
            continue
        try:
            parent.mkdir(parents=True, exist_ok=True)
            taken[1].mkdir()
        except FileExistsError:
            continue  # another run-slam took this name in the same second
        except OSError as err:
            msg = (
                f'cannot create a session under {parent} ({err.strerror or err}); choose '
                'another --out'
            )
            raise InputError(msg) from None
        return taken[1], final, made
    msg = f'{parent} holds 999 sessions started at {stamp}; choose another --out'
    raise InputError(msg)


def _set_aside(partial: Path, final: Path) -> Path:
    """Rename a session that did not finish ``<timestamp>.failed`` (or leave it partial)."""
    failed = final.with_name(final.name + '.failed')
    try:
        partial.rename(failed)
    except OSError:
        return partial
    return failed


@dataclass(frozen=True)
class _Session:
    """What every run of one session shares."""

    sequence: Path
    partial: Path
    final: Path
    settings: Path
    vocabulary: Path
    mode: Mode
    timeout_s: float | None
    backend: Backend


def _run_all(session: _Session, *, runs: int, jobs: int) -> list[RunReport]:
    """Every run, ``jobs`` at a time, in worker threads.

    Python raises ``KeyboardInterrupt`` (and the CLI's SIGTERM exception) only in the
    main thread, which here waits for the results; then every child is ended before the
    exception goes on, and no run starts after it.
    """
    children = Children()
    pool = ThreadPoolExecutor(min(jobs, runs))
    futures: list[Future[RunReport]] = []
    try:
        for index in range(1, runs + 1):
            futures.append(pool.submit(_one_run, session, index, children))
        reports = [f.result() for f in futures]
    except BaseException:
        _cancel(children, pool)
        raise
    pool.shutdown()
    return reports


def _cancel(children: Children, pool: ThreadPoolExecutor) -> None:
    """End every child (SIGTERM, then SIGKILL) and wait for the workers to notice."""
    handlers: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        # Another Ctrl-C meanwhile means "now": SIGKILL, and no exception in the cleanup.
        for sig in (signal.SIGINT, signal.SIGTERM):
            handlers[sig] = signal.signal(sig, lambda *_: children.kill_now())
    try:
        children.cancel()
        pool.shutdown(wait=True, cancel_futures=True)
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


def _one_run(session: _Session, index: int, children: Children) -> RunReport:
    """Run ORB-SLAM3 once in ``run_<index>`` and judge it.

    Raises:
        Cancelled: The session was interrupted.
        InputError: The run cannot start or its results cannot be written (disk full).

    """
    if children.cancelled.is_set():
        raise Cancelled
    run_dir = session.partial / f'run_{index:02d}'
    try:
        run_dir.mkdir()
    except OSError as err:
        raise _write_error(run_dir, err) from None
    job = SlamJob(
        sequence=session.sequence,
        settings=session.settings,
        vocabulary=session.vocabulary,
        run_dir=run_dir,
        mode=session.mode,
        timeout_s=session.timeout_s,
        children=children,
    )
    report = RunReport(index=index, run_dir=str(session.final / run_dir.name), ok=False)
    started = time.perf_counter()
    result: SlamResult | None = None
    try:
        result = session.backend.run(job)
        _check_trajectory(result)
        report.ok = True
        report.warnings = result.warnings
    except (Cancelled, InputError):
        raise
    except ThermbenchError as err:
        report.error = str(err).replace(str(session.partial), str(session.final))
    except OSError as err:
        raise _write_error(Path(err.filename or run_dir), err) from None
    if children.cancelled.is_set():
        raise Cancelled
    if not report.ok:
        _check_disk(run_dir)
    report.wall_s = time.perf_counter() - started
    try:
        report.tracking = tally_tracking(run_dir)
    except OSError as err:
        raise _write_error(run_dir / 'tracking.csv', err) from None
    except (ValueError, KeyError, TypeError):  # a child that died mid-line
        report.warnings.append(f'{run_dir.name}/tracking.csv is cut short; no per-frame counts')
    vocab = session.vocabulary
    _write(
        run_dir / 'run.json',
        json.dumps(
            {
                'backend': session.backend.name,
                'versions': _versions(session.backend.name),
                'sequence': str(session.sequence),
                'mode': session.mode,
                'vocabulary': str(vocab),
                'vocabulary_sha256': _sha256(vocab),
                'returncode': result.returncode if result else None,
                **asdict(report),
            },
            indent=2,
            default=str,
        ),
    )
    return report


def _check_trajectory(result: SlamResult) -> None:
    """A run is done only when its trajectory parses and holds a pose.

    Raises:
        ThermbenchError: The trajectory is missing, malformed or empty (a failed run).

    """
    path = result.trajectory
    if path is None:
        msg = 'ORB-SLAM3 wrote no trajectory'
        raise ThermbenchError(msg)
    try:
        stamps, _ = read_trajectory(path)
    except InputError as err:
        msg = f'ORB-SLAM3 wrote a trajectory that does not parse: {err}'
        raise ThermbenchError(msg) from None
    if not len(stamps):
        msg = f'ORB-SLAM3 wrote a trajectory without poses: {path}'
        raise ThermbenchError(msg)


def _check_disk(run_dir: Path) -> None:
    """A failed run on a full disk is the disk's fault: say so (exit 2), not ORB-SLAM3's.

    Raises:
        InputError: Less than ``_DISK_FULL_BYTES`` free where the run wrote.

    """
    try:
        st = os.statvfs(run_dir)
    except OSError:
        return
    free = st.f_bavail * st.f_frsize
    if free < _DISK_FULL_BYTES:
        msg = (
            f'no space left for ORB-SLAM3 to write its results in {run_dir} ({free // 1024} '
            'KiB free); free some space or choose another --out'
        )
        raise InputError(msg)


def _summary(session: SessionReport) -> dict[str, Any]:
    ok = [r.tracking.ok_fraction for r in session.succeeded if r.tracking]
    walls = [r.wall_s for r in session.succeeded]
    spread = {}
    if ok:
        spread = {
            'ok_fraction_median': float(np.median(ok)),
            'ok_fraction_min': min(ok),
            'ok_fraction_max': max(ok),
            'wall_s_median': float(np.median(walls)),
        }
    return {
        'sequence': session.sequence,
        'backend': session.backend,
        'runs': [asdict(r) for r in session.runs],
        'succeeded': len(session.succeeded),
        **spread,
    }


def _point_latest(parent: Path, final: Path) -> None:
    link = parent / 'latest'
    tmp = parent / '.latest.tmp'
    try:
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        tmp.symlink_to(final.name)
        tmp.replace(link)
    except OSError:
        # No symlinks here (some file systems): a text file says where the latest is.
        if link.is_dir() and not link.is_symlink():
            shutil.rmtree(link)
        _write(link.with_suffix('.txt'), final.name + '\n')
