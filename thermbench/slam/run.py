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

The layout, and how ``ate`` finds and reads it, are ``thermbench.slam.runs``'s. A
session is written as ``<timestamp>.partial`` and renamed when done; one whose runs all
failed, or that was interrupted (Ctrl-C, SIGTERM: every ORB-SLAM3 child is ended first), is
renamed ``<timestamp>.failed`` and kept, logs and all, for a look; either way the paths
its files name (``run.json``, ``summary.json``, the command heading each log) are the
final ones (``thermbench.slam.runs.retarget``). A run is done only when its trajectory
parses (``thermbench.slam.backend.judge``); a run that fails on the machine's set-up (no
display for the viewer) stops the session, since every other run would fail the same way.
Input problems (sequence, frames, settings, vocabulary, executable, options, an output
that overlaps the input or cannot be written) are found before any run starts and leave
no session behind.

Tracking is counted honestly: a frame is tracked only if ORB-SLAM3 says OK *and* it has
map points behind it (``thermbench.slam.runs.is_tracked``), RECENTLY_LOST frames are counted
apart (their poses are in the trajectory), and lost segments and new maps are listed. A
binary says nothing per frame: its counts come from its trajectory's stamps against the
sequence's frames, and say so (``Tracking.source``).
"""

from __future__ import annotations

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
from typing import TYPE_CHECKING, Any

import numpy as np

from thermbench import __version__
from thermbench.errors import InputError, SettingsError, SlamError, ThermbenchError
from thermbench.io.options import check_fields
from thermbench.io.paths import check_output_apart
from thermbench.io.tum import read_trajectory
from thermbench.progress import status
from thermbench.slam import runs as layout
from thermbench.slam.backend import (
    PACES,
    Backend,
    Pace,
    RunError,
    SlamJob,
    SlamResult,
    log_banner,
    maps_created,
)
from thermbench.slam.frames import check_frames, list_frames, listing_name
from thermbench.slam.options import BackendName, Mode, SlamOptions
from thermbench.slam.process import Cancelled, Children
from thermbench.slam.runs import Tracking
from thermbench.slam.settings import apply_overrides, parse_settings, validate_settings
from thermbench.slam.vocabulary import check_vocabulary, default_vocabulary
from thermbench.slam.watch import BarRows, RunWatch

if TYPE_CHECKING:
    from collections.abc import Sequence

log = logging.getLogger(__name__)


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
    #: Runs asked for; more than ``len(runs)`` when a set-up failure stopped the rest.
    planned: int = 0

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
        SettingsError: Missing file, malformed value, wrong type, size not the sequence's.

    """
    path = settings or sequence / 'orbslam3.yaml'
    if not path.is_file():
        msg = (
            f'no ORB-SLAM3 settings: {path} does not exist; pass --settings FILE (see '
            'orbslam3_configs/)'
        )
        raise SettingsError(msg)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        msg = f'{path}: cannot read the ORB-SLAM3 settings ({err})'
        raise SettingsError(msg) from None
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
        SettingsError: Missing or malformed (a bad file would crash ORB-SLAM3).

    """
    path = vocabulary or default_vocabulary()
    check_vocabulary(path)
    return path


def tally_tracking(run_dir: Path, frame_stamps_s: Sequence[float] = ()) -> Tracking | None:
    """Counts from a run's ``tracking.csv``, which gains its keyframe column here.

    Without one (a binary writes none), counts from ``CameraTrajectory.txt``'s stamps
    against ``frame_stamps_s``, the sequence's frames (``layout.tally_stamps``); None
    where neither is there.

    Raises:
        InputError: ``tracking.csv`` (cut short by a dying child) or
            ``KeyFrameTrajectory.txt`` does not parse; the message names the file.
        OSError: ``tracking.csv`` cannot be rewritten.

    """
    path = run_dir / layout.TRACKING_CSV
    if not path.is_file():
        return _tally_trajectory(run_dir, frame_stamps_s)
    try:
        frames = layout.read_tracking(path)
    except InputError:
        msg = f'{path.name} is cut short'
        raise InputError(msg) from None
    keyframes = run_dir / layout.KEYFRAME_TRAJECTORY
    try:
        stamps = read_trajectory(keyframes)[0].tolist() if keyframes.is_file() else []
    except InputError:
        msg = f'{keyframes.name} does not parse'
        raise InputError(msg) from None
    layout.mark_keyframes(path, frames, stamps)
    return _with_resets(layout.tally(frames, stamps), run_dir)


def _with_resets(tracking: Tracking, run_dir: Path) -> Tracking:
    """``tracking`` with the new maps ORB-SLAM3's log says it started after its first."""
    if (maps := layout.read_map_log(run_dir / layout.LOG)) is not None and maps.created:
        tracking.resets = maps.resets  # a log without Atlas lines (a stand-in) says nothing
    return tracking


def _tally_trajectory(run_dir: Path, frame_stamps_s: Sequence[float]) -> Tracking | None:
    """``tally_tracking`` for a run without ``tracking.csv``.

    Raises:
        InputError: A trajectory does not parse.

    """
    camera = run_dir / layout.CAMERA_TRAJECTORY
    if not frame_stamps_s or not camera.is_file():
        return None
    stamps: dict[str, list[float]] = {}
    for path in (camera, run_dir / layout.KEYFRAME_TRAJECTORY):
        try:
            stamps[path.name] = read_trajectory(path)[0].tolist() if path.is_file() else []
        except InputError:
            msg = f'{path.name} does not parse'
            raise InputError(msg) from None
    tracking = layout.tally_stamps(
        frame_stamps_s,
        stamps[camera.name],
        stamps[layout.KEYFRAME_TRAJECTORY],
        maps=maps_created(run_dir / layout.LOG) or None,
    )
    return _with_resets(tracking, run_dir)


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
    pace: Pace | None = None,
) -> SessionReport:
    """Run ORB-SLAM3 ``runs`` times on ``sequence``; see the module docstring.

    ``pace`` is how the embedded backend feeds frames (``realtime``: at the sequence's
    frame rate, as the upstream examples do; ``none``, the default: as fast as it takes
    them); a binary paces itself, recorded as ``realtime``.

    Raises:
        InputError: Bad sequence, settings, vocabulary, options or backend; an output that
            overlaps the sequence, or that cannot be written (read-only, disk full).
        SettingsError: The settings or the vocabulary cannot be used (an InputError).
        SlamError: Every run failed (the first failure's message, and where the
            session's logs are).
        KeyboardInterrupt: Interrupted; every ORB-SLAM3 child has been ended and the
            session renamed ``.failed``.

    """
    timeout_s = _check_options(runs=runs, jobs=jobs, mode=mode, timeout_s=timeout_s)
    size = check_sequence(sequence, mode)
    text = resolve_settings(sequence, settings, overrides or [], image_size=size, mode=mode)
    vocab = resolve_vocabulary(vocabulary)
    impl = make_backend(backend, orbslam3_bin=orbslam3_bin, mode=mode)
    pace = _check_pace(pace, impl.name)
    executable = impl.describe(mode)
    # The session's folder name is the sequence's, in text ORB-SLAM3 can take as a path.
    name = os.fsencode(sequence.resolve().name).decode('utf-8', 'replace')
    parent = out_root / name
    check_output_apart(parent, [sequence], what=f'--out {out_root}: the session folder')
    if impl.name == 'embedded':
        _check_utf8(vocab, what='--vocab')
        _check_utf8(out_root.resolve(), what='--out')

    partial, final, made = layout.new_session(parent)
    try:
        settings_path = partial / layout.SETTINGS_YAML
        layout.write_text(settings_path, text)
        # What was asked for, before any run starts: an interrupted session has no
        # summary, and `ate --allow-partial` still says how many runs of how many it has.
        plan = {
            'sequence': str(sequence),
            'backend': impl.name,
            'mode': mode,
            'runs': runs,
            'pace': pace,
        }
        layout.write_text(partial / layout.SESSION_JSON, json.dumps(plan, indent=2))
        context = _Session(
            sequence=sequence,
            partial=partial,
            settings=settings_path,
            vocabulary=vocab,
            mode=mode,
            timeout_s=timeout_s,
            backend=impl,
            executable=executable,
            pace=pace,
            frame_stamps_s=tuple(f.stamp_s for f in list_frames(sequence, mode)),
            runs=runs,
            opencv_threads=1 if min(jobs, runs) > 1 else None,
        )
        reports = _run_all(context, runs=runs, jobs=jobs)
        # Every path written into the session names it as it will be called.
        target = final if any(r.ok for r in reports) else layout.failed_name(final)
        _retarget(reports, partial, target)
        session = SessionReport(
            session_dir=target,
            sequence=str(sequence),
            backend=impl.name,
            runs=reports,
            planned=runs,
        )
        summary = json.dumps(_summary(session), indent=2, default=str)
        layout.write_text(partial / layout.SUMMARY_JSON, summary)
    except InputError:
        # An output that cannot be written, or an input a run found bad: nothing worth
        # keeping, and a full disk gets its space back.
        shutil.rmtree(partial, ignore_errors=True)
        for folder in made:
            with suppress(OSError):
                folder.rmdir()  # only if empty: another run may have used it meanwhile
        raise
    except BaseException:
        with suppress(OSError):
            layout.retarget(partial, layout.failed_name(final))
        layout.set_aside(partial, final)
        raise
    _publish(session, partial, final)
    return session


def _retarget(reports: list[RunReport], partial: Path, target: Path) -> None:
    """Make the runs' reports and files name ``target`` instead of ``partial``.

    Raises:
        InputError: A run's files cannot be rewritten.

    """
    try:
        layout.retarget(partial, target)
    except OSError as err:
        raise layout.write_error(Path(err.filename or partial), err) from None
    pairs = layout.path_pairs(partial, target)
    for r in reports:
        r.run_dir = layout.replace_paths(r.run_dir, pairs)
        r.error = layout.replace_paths(r.error, pairs)
        r.warnings = layout.replace_paths(r.warnings, pairs)


def _check_pace(pace: Pace | None, backend: str) -> Pace:
    """The pace to record: the embedded backend's as asked (default none), a binary's own.

    Raises:
        InputError: An unknown pace, or ``none`` for a binary, which paces itself.

    """
    if pace is not None and pace not in PACES:
        msg = f'--pace {pace!r}: choose {" or ".join(PACES)}'
        raise InputError(msg)
    if backend != 'binary':
        return pace or 'none'
    if pace == 'none':
        msg = (
            '--pace none is for the embedded backend: the binary examples (rgbd_tum, '
            "mono_tum) wait between frames to keep the sequence's frame rate themselves; "
            'drop --pace, or use --backend embedded'
        )
        raise InputError(msg)
    return 'realtime'


def _check_options(*, runs: int, jobs: int, mode: str, timeout_s: float | None) -> float | None:
    """The timeout to run with (None: none), after checking the options.

    The checks are the ``SlamOptions`` fields' rules, the ones ``[slam]`` is checked with.

    Raises:
        InputError: Fewer than one run or job, an unknown mode, a timeout not above 0.

    """
    check_fields(SlamOptions(runs=runs, jobs=jobs, mode=mode, timeout_s=timeout_s))  # type: ignore[arg-type]
    return None if timeout_s is None or math.isinf(timeout_s) else timeout_s


def _publish(session: SessionReport, partial: Path, final: Path) -> None:
    """Rename a session with a run that worked to its final name and point ``latest`` at it.

    Raises:
        SlamError: No run worked (the session is set aside as ``.failed``).
        InputError: It cannot be renamed.

    """
    if not session.succeeded:
        failed = layout.set_aside(partial, final)
        first = session.runs[0].error or 'unknown failure'
        ran = len(session.runs)
        why = (
            f'stopped after {ran} of {session.planned} run(s): the others would fail the same way'
            if ran < session.planned
            else f'all {ran} run(s) failed'
        )
        msg = f'{first} ({why}; see {failed})'
        raise SlamError(msg)
    try:
        partial.rename(final)
    except OSError as err:
        msg = (
            f'cannot publish the session {final} ({err.strerror or err}); its runs are in {partial}'
        )
        raise InputError(msg) from None
    layout.point_latest(final.parent, final)


#: Below this much free space, a failed run is put down to the disk, not to ORB-SLAM3.
_DISK_FULL_BYTES = 1 << 20


def _check_utf8(path: Path, *, what: str) -> None:
    try:
        os.fsencode(path).decode('utf-8')
    except UnicodeDecodeError:
        msg = (
            f'{what} {path} is not valid UTF-8, which the embedded ORB-SLAM3 needs for its '
            'paths; rename it or use --backend binary'
        )
        raise InputError(msg) from None


@dataclass(frozen=True)
class _Session:
    """What every run of one session shares."""

    sequence: Path
    partial: Path
    settings: Path
    vocabulary: Path
    mode: Mode
    timeout_s: float | None
    backend: Backend
    #: What ran (``Backend.describe``), recorded in every ``run.json``.
    executable: dict[str, Any]
    pace: Pace
    #: The sequence's frames, to count a binary's tracking from its trajectory.
    frame_stamps_s: tuple[float, ...] = ()
    #: Set when a run failed on the machine's set-up: no run starts after it.
    stop: threading.Event = field(default_factory=threading.Event, compare=False)
    #: Runs planned, and the terminal rows of their progress bars (``slam.watch``).
    runs: int = 1
    #: OpenCV's pool in each child (``SlamJob.opencv_threads``): 1 when runs share the
    #: cores, since ORB-SLAM3 barely uses the pool (0.02 of 3.5 CPU s in a run measured
    #: alone) and every ``parallel_for`` waits for a worker the other runs' threads keep
    #: off the cores; None: OpenCV's default.
    opencv_threads: int | None = None
    bars: BarRows = field(default_factory=BarRows, compare=False)


def _run_all(session: _Session, *, runs: int, jobs: int) -> list[RunReport]:
    """Every run, ``jobs`` at a time, in worker threads.

    Python raises ``KeyboardInterrupt`` (and the CLI's SIGTERM exception) only in the
    main thread, which here waits for the results; then every child is ended before the
    exception goes on, and no run starts after it.
    """
    children = Children()
    pool = ThreadPoolExecutor(min(jobs, runs))
    futures: list[Future[RunReport | None]] = []
    try:
        for index in range(1, runs + 1):
            futures.append(pool.submit(_one_run, session, index, children))
        reports = [r for f in futures if (r := f.result()) is not None]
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


def _one_run(session: _Session, index: int, children: Children) -> RunReport | None:
    """Run ORB-SLAM3 once in ``run_<index>`` and judge it (None: not run, ``session.stop``).

    Raises:
        Cancelled: The session was interrupted.
        InputError: The run cannot start or its results cannot be written (disk full).

    """
    if children.cancelled.is_set():
        raise Cancelled
    if session.stop.is_set():
        return None
    run_dir = session.partial / layout.run_dir_name(index)
    try:
        run_dir.mkdir()
    except OSError as err:
        raise layout.write_error(run_dir, err) from None
    job = SlamJob(
        sequence=session.sequence,
        settings=session.settings,
        vocabulary=session.vocabulary,
        run_dir=run_dir,
        mode=session.mode,
        timeout_s=session.timeout_s,
        pace=session.pace,
        children=children,
        opencv_threads=session.opencv_threads,
    )
    report = RunReport(index=index, run_dir=str(run_dir), ok=False)
    started = time.perf_counter()
    result: SlamResult | None = None
    returncode: int | None = None
    watch = RunWatch(
        run_dir / layout.TRACKING_CSV,
        total=len(session.frame_stamps_s),
        desc=f'run {index}/{session.runs}',
        rows=session.bars,
    )
    try:
        with watch:
            result = session.backend.run(job)
        report.ok = True
        report.warnings = result.warnings
        returncode = result.returncode
    except (Cancelled, InputError):
        raise
    except RunError as err:
        report.error, returncode = str(err), err.returncode
        if err.setup:
            session.stop.set()
    except ThermbenchError as err:
        report.error = str(err)
    except OSError as err:
        raise layout.write_error(Path(err.filename or run_dir), err) from None
    if children.cancelled.is_set():
        raise Cancelled
    if not report.ok:
        _check_disk(run_dir)
    report.wall_s = time.perf_counter() - started
    try:
        report.tracking = tally_tracking(run_dir, session.frame_stamps_s)
    except OSError as err:
        raise layout.write_error(run_dir / layout.TRACKING_CSV, err) from None
    except InputError as err:  # a child that died mid-line
        report.warnings.append(f'{run_dir.name}/{err}; no per-frame counts')
    status(_run_line(report, session.runs))
    vocab = session.vocabulary
    layout.write_text(
        run_dir / layout.RUN_JSON,
        json.dumps(
            {
                'backend': session.backend.name,
                'versions': _versions(session.backend.name),
                'sequence': str(session.sequence),
                'mode': session.mode,
                'vocabulary': str(vocab),
                'vocabulary_sha256': _sha256(vocab),
                'executable': {**session.executable, 'banner': log_banner(run_dir / layout.LOG)},
                'pace': session.pace,
                'returncode': returncode,
                # Maps holding tracked frames, and new maps started after the first
                # (None: not counted); per frame in tracking.csv's map column.
                'maps': report.tracking.maps if report.tracking else None,
                'resets': report.tracking.resets if report.tracking else None,
                **asdict(report),
            },
            indent=2,
            default=str,
        ),
    )
    return report


def _run_line(report: RunReport, runs: int) -> str:
    """The progress line for a finished run (stderr, on a terminal only)."""
    head = f'run {report.index}/{runs}'
    if not report.ok:
        return f'{head}: failed after {report.wall_s:.0f} s: {report.error}'
    t = report.tracking
    counts = f'{t.tracked_ok}/{t.frames} frames tracked, ' if t else ''
    return f'{head}: done, {counts}{report.wall_s:.0f} s'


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
    counted = [r.tracking for r in session.succeeded if r.tracking]
    ok = [t.ok_fraction for t in counted]
    walls = [r.wall_s for r in session.succeeded]
    spread: dict[str, Any] = {}
    if ok:
        spread = {
            'ok_fraction_median': float(np.median(ok)),
            'ok_fraction_min': min(ok),
            'ok_fraction_max': max(ok),
            'ok_fraction_source': sorted({t.source for t in counted}),
        }
    if walls:
        spread['wall_s_median'] = float(np.median(walls))
    return {
        'session': str(session.session_dir),
        'sequence': session.sequence,
        'backend': session.backend,
        'runs': [asdict(r) for r in session.runs],
        'planned': session.planned,
        'succeeded': len(session.succeeded),
        **spread,
    }
