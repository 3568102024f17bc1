"""What every ORB-SLAM3 backend takes and gives back, and how a run is judged.

A backend (the embedded wheel, a user's binary) runs ORB-SLAM3 once on a TUM RGB-D
sequence, in a run directory it may fill: it checks what only it can check and says what
to start (a ``Launch``); ``execute`` starts it (``thermbench.slam.process.supervise``) and
``judge`` says what the run left, from its exit and the files on disk, the same way for
every backend:

- a timeout, a crash before a trajectory, or a clean exit without one is a failure
  (``RunError``, a ``SlamError``: exit 1, with the log's last lines); so is a trajectory
  that does not parse;
- a non-zero exit or a signal *after* a trajectory was saved is a success with a warning:
  upstream ORB-SLAM3 often crashes in its destructors at shutdown, after saving;
- in mono mode ORB-SLAM3 saves only ``KeyFrameTrajectory.txt``, which is then the
  trajectory (with a warning: keyframes are sparser than frames);
- thermbench's own child (``thermbench.slam._child``) also says when tracking never
  initialised (``NEVER_INITIALISED``) and what it saved instead of ORB-SLAM3's savers
  (``CHILD_JSON``);
- known set-up failures are named with their remedy: a missing shared library (exit 127)
  is an ``InputError``; no X display for Pangolin is a ``RunError`` with ``setup`` set,
  since every other run would fail the same way;
- a crash while saving keeps what was written: the lines of a trajectory cut short that
  parse are the trajectory, with a warning that says so.

A failure after the start is a ``RunError``, which carries the exit status for
``run.json``.

Choosing settings, vocabulary and the run directory, and repeating runs, are the caller's
(``thermbench.slam.run``); measuring the trajectory is ``thermbench.evaluation``'s.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from thermbench.errors import InputError, SlamError
from thermbench.io.tum import read_trajectory
from thermbench.slam.options import PACES as PACES  # noqa: PLC0414 - re-exported
from thermbench.slam.options import Mode as Mode  # noqa: PLC0414 - re-exported for the backends
from thermbench.slam.options import Pace as Pace  # noqa: PLC0414 - re-exported
from thermbench.slam.process import LOG_HEADER, supervise
from thermbench.slam.runs import (
    CAMERA_TRAJECTORY,
    KEYFRAME_TRAJECTORY,
    LOG,
    TRACKING_CSV,
    MapLog,
)

if TYPE_CHECKING:
    from collections.abc import Mapping

    from thermbench.slam.process import Children, Ended

#: Exit code of thermbench's own child when no frame was tracked (nothing saved: ORB-SLAM3
#: segfaults saving a map without keyframes).
NEVER_INITIALISED = 3
#: What thermbench's own child says happened (``fallback``: why it saved its own poses).
CHILD_JSON = 'child.json'
#: Log lines quoted in an error message.
TAIL_LINES = 5
#: What Pangolin prints when there is no X display to open its viewer on.
NO_DISPLAY = 'Failed to open X display'
#: The exit status of a program the dynamic loader could not start (and of a shell that
#: found no command).
EXIT_NOT_LOADED = 127
_MISSING_LIBRARY = re.compile(
    r'error while loading shared libraries: (\S+?): cannot open shared object file'
)
#: What ORB-SLAM3 prints when a map is initialised and when tracking starts a new map.
_MAP_CREATED = 'New Map created'


class RunError(SlamError):
    """A run that started and failed (exit 1): its message, and how the process ended.

    Attributes:
        returncode: The exit status (negative: the signal); None after a timeout.
        setup: The failure is the machine's set-up (no display), not this run's: every
            other run would fail the same way.

    """

    def __init__(self, msg: str, *, returncode: int | None, setup: bool = False) -> None:
        super().__init__(msg)
        self.returncode = returncode
        self.setup = setup


@dataclass(frozen=True)
class SlamJob:
    """One ORB-SLAM3 run.

    Attributes:
        sequence: The TUM RGB-D sequence directory (``rgb.txt``, ``associations.txt``...).
        settings: The validated ORB-SLAM3 settings file to use.
        vocabulary: The DBoW2 text vocabulary.
        run_dir: An existing, empty directory for everything the run writes.
        mode: ``rgbd`` (associations) or ``mono`` (rgb.txt only).
        timeout_s: Give up after this long (None: no limit).
        pace: ``realtime``: feed frames at the sequence's frame rate; ``none``: as fast
            as ORB-SLAM3 takes them (a binary paces itself, whatever this says).
        children: The registry the child is started through, so that the caller can end
            it (``run-slam`` on Ctrl-C); None: the run's own.
        opencv_threads: The size of OpenCV's thread pool in the child
            (``OPENCV_FOR_THREADS_NUM``, which the embedded ORB-SLAM3's own OpenCV reads
            too); None: OpenCV's default, one thread per core. A value the user set in
            the environment wins.

    """

    sequence: Path
    settings: Path
    vocabulary: Path
    run_dir: Path
    mode: Mode = 'rgbd'
    timeout_s: float | None = None
    pace: Pace = 'none'
    children: Children | None = field(default=None, compare=False, repr=False)
    opencv_threads: int | None = None


#: The environment variable that sizes OpenCV's thread pool when it starts.
OPENCV_THREADS_ENV = 'OPENCV_FOR_THREADS_NUM'


def child_env(job: SlamJob, **extra: str) -> dict[str, str]:
    """The environment ORB-SLAM3 runs in: this process's, ``extra``, and ``job.opencv_threads``."""
    env = {**os.environ, **extra}
    if job.opencv_threads is not None:
        env.setdefault(OPENCV_THREADS_ENV, str(job.opencv_threads))
    return env


@dataclass
class SlamResult:
    """What a run left in its run directory.

    Attributes:
        trajectory: ``CameraTrajectory.txt`` (TUM), None if none was written.
        keyframes: ``KeyFrameTrajectory.txt`` (TUM), None if none was written.
        log: ORB-SLAM3's own output (stdout and stderr, captured at the file descriptors),
            after a first line with the command.
        returncode: The ORB-SLAM3 process's exit status.
        wall_s: Wall time of the run.
        tracking: ``tracking.csv`` (per frame: stamp, state, tracked points, keyframe), when
            the backend can see per-frame state (the embedded one can, a binary cannot).
        warnings: Things that went wrong without spoiling the result (e.g. a crash at
            shutdown after the trajectory was saved).

    """

    trajectory: Path | None
    keyframes: Path | None
    log: Path
    returncode: int
    wall_s: float
    tracking: Path | None = None
    warnings: list[str] = field(default_factory=list)


class Backend(Protocol):
    """Runs ORB-SLAM3 once. Raises ``SlamError`` (exit 1) when the run failed at run
    time (``judge``) and ``InputError`` (exit 2) when it cannot start (missing binary or
    extra)."""

    name: str

    def describe(self, mode: Mode) -> dict[str, Any]:
        """What runs in ``mode``, for ``run.json`` (a binary: path, size, sha256)."""
        ...

    def run(self, job: SlamJob) -> SlamResult:
        """Run ORB-SLAM3 on ``job``."""
        ...


@dataclass(frozen=True)
class Launch:
    """What a backend starts for one job; ``execute`` does the rest.

    Attributes:
        argv: The command.
        name: How messages name what runs: ``ORB-SLAM3``, ``ORB-SLAM3 (rgbd_tum)``.
        cwd: Its working directory (None: this process's).
        env: Its environment (None: this process's).
        guard: A user's executable, run under ``thermbench.slam._guard``.
        remedy: What to do when it cannot be started.
        own_child: It is ``thermbench.slam._child``, which writes ``tracking.csv`` and
            ``CHILD_JSON`` and exits ``NEVER_INITIALISED`` when nothing was tracked.

    """

    argv: list[str]
    name: str = 'ORB-SLAM3'
    cwd: Path | None = None
    env: Mapping[str, str] | None = None
    guard: bool = False
    remedy: str = ''
    own_child: bool = False


def execute(job: SlamJob, launch: Launch) -> SlamResult:
    """Run ``launch`` for ``job`` under supervision and judge what it left.

    Raises:
        Cancelled: ``job.children`` was cancelled.
        InputError: The command cannot be started.
        SlamError: The run failed (``judge``).

    """
    ended = supervise(
        launch.argv,
        log=job.run_dir / LOG,
        timeout_s=job.timeout_s,
        children=job.children,
        cwd=launch.cwd,
        env=launch.env,
        guard=launch.guard,
    )
    return judge(job, launch, ended)


def judge(job: SlamJob, launch: Launch, ended: Ended) -> SlamResult:
    """The result of a run from how it ended and what it left in ``job.run_dir``.

    Raises:
        InputError: The command could not be started, or a shared library is missing.
        RunError: (a ``SlamError``) A timeout; no display (``setup``); tracking never
            initialised; no trajectory (a crash before saving one, or a clean exit without one); a
            trajectory that does not parse. The message ends with the log's last lines
            where they help.

    """
    name, log, code = launch.name, ended.log, ended.returncode
    tail = f'log {log}: {log_tail(log)}'
    if ended.cannot_start is not None:
        remedy = f'; {launch.remedy}' if launch.remedy else ''
        msg = f'cannot start {launch.argv[0]}: {ended.cannot_start}{remedy}'
        raise InputError(msg)
    if code is None:
        msg = (
            f'{name} did not finish within {job.timeout_s:g} s on {job.sequence} and was '
            f'stopped (raise --timeout); {tail}'
        )
        raise RunError(msg, returncode=None)
    _check_setup(launch, log, code)
    tracking = job.run_dir / TRACKING_CSV
    if launch.own_child and code == NEVER_INITIALISED:
        msg = (
            f'ORB-SLAM3 never initialised on {job.sequence}: no frame was tracked with '
            f'map points (per-frame states in {tracking}); the images may be too '
            'dark or flat, try another --refine, or check depth'
        )
        raise RunError(msg, returncode=code)
    camera, keyframes = (job.run_dir / n for n in (CAMERA_TRAJECTORY, KEYFRAME_TRAJECTORY))
    result = SlamResult(
        trajectory=camera if has_poses(camera) else None,
        keyframes=keyframes if has_poses(keyframes) else None,
        log=log,
        returncode=code,
        wall_s=ended.wall_s,
        tracking=tracking if launch.own_child and tracking.is_file() else None,
    )
    if result.trajectory is None and job.mode == 'mono' and result.keyframes is not None:
        result.trajectory = result.keyframes
        result.warnings.append(
            f'{name} saved keyframe poses only ({KEYFRAME_TRAJECTORY}, as ORB-SLAM3 does in '
            'mono mode); the trajectory is the keyframes, sparser than the frames'
        )
    how = describe_exit(code)
    if result.trajectory is None:
        raise RunError(_no_trajectory(job, name, code, tail), returncode=code)
    try:
        read_trajectory(result.trajectory)
    except InputError as err:
        kept = _keep_what_parses(result.trajectory) if code else 0
        if not kept:
            ended_with = f' (it ended with {how})' if code else ''
            msg = f'{name} wrote a trajectory that does not parse{ended_with}: {err}'
            raise RunError(msg, returncode=code) from None
        result.warnings.append(
            f'{name} crashed with {how} while saving {result.trajectory.name}: the '
            f'{kept} pose(s) written before the crash are kept (the line cut short is '
            f'dropped; the original is {result.trajectory.name}{_CUT_SUFFIX}){_said(log)}'
        )
        return result
    if code != 0:
        result.warnings.append(
            f'{name} ended with {how} after saving the trajectory (a known upstream crash '
            f'at shutdown); the trajectory is kept{_said(log)}'
        )
    elif launch.own_child and (fallback := _child_fallback(job.run_dir / CHILD_JSON)):
        result.warnings.append(fallback)
    return result


#: Suffix of a trajectory a crash cut short, kept as written beside the lines that parse.
_CUT_SUFFIX = '.cut'


def _keep_what_parses(path: Path) -> int:
    """Cut a trajectory a crash left half-written to its lines that parse; how many.

    The file as written is kept beside it (``_CUT_SUFFIX``). 0, and nothing changed,
    when the lines before the last do not parse either: that is no crash, but bad output.
    """
    try:
        text = path.read_text(encoding='utf-8', errors='replace')
    except OSError:
        return 0
    lines = text.splitlines(keepends=True)
    whole = ''.join(lines[:-1]) if lines and not text.endswith('\n') else text
    # A crash cuts at most the last line; anything else that does not parse is kept as an
    # error.
    if whole == text or not whole.strip():
        return 0
    trial = path.with_name(path.name + '.whole')
    try:
        trial.write_text(whole, encoding='utf-8')
        n = len(read_trajectory(trial)[0])
        path.replace(path.with_name(path.name + _CUT_SUFFIX))
        trial.replace(path)
    except (InputError, OSError):
        with contextlib.suppress(OSError):
            trial.unlink()
        return 0
    return n


def _story(log: Path) -> str:
    """What ORB-SLAM3's log says of the maps: ``a map was initialised, then ...``, or ''."""
    try:
        text = log.read_text(encoding='utf-8', errors='replace')
    except OSError:
        return ''
    said = []
    if _MAP_CREATED in text:
        said.append('a map was initialised')
    # Not a count of 'Creation of new map': the Atlas prints it at start-up, twice.
    maps = MapLog()
    maps.feed(text + '\n')
    if (lost := maps.resets) > 0:
        said.append(f'tracking was lost ({lost} new map(s) started)')
    return ', then '.join(said)


def _said(log: Path) -> str:
    """``; the log says ...`` (``_story``), or ''."""
    return f'; the log says {story}' if (story := _story(log)) else ''


def _check_setup(launch: Launch, log: Path, code: int) -> None:
    """Name a known set-up failure (no display, a missing library) with its remedy.

    Raises:
        InputError: The dynamic loader could not find a shared library (exit 127).
        RunError: No X display for the viewer (``setup``: every run would fail so).

    """
    if code == 0:
        return
    try:
        text = log.read_text(encoding='utf-8', errors='replace')
    except OSError:
        return
    # No log named: an input error leaves no session behind.
    if code == EXIT_NOT_LOADED and (found := _MISSING_LIBRARY.search(text)):
        where = os.environ.get('LD_LIBRARY_PATH', '')
        msg = (
            f'{launch.name} cannot start: the shared library {found.group(1)} is not found '
            f"(exit code {code}); add the folder holding it (Pangolin's "
            f'build/src or its install lib/, ORB_SLAM3/lib) to LD_LIBRARY_PATH '
            f'(now {where or "unset"}), or run ldconfig after installing it'
        )
        raise InputError(msg)
    if NO_DISPLAY in text:
        line = next(x.strip() for x in text.splitlines() if NO_DISPLAY in x)
        msg = (
            f'{launch.name} has no display for its viewer ({line!r}, then {describe_exit(code)}); '
            f'run it headless under xvfb-run -a: point --orbslam3-bin at a script holding '
            f'#!/bin/sh and exec xvfb-run -a {launch.argv[0]} "$@" (log {log})'
        )
        raise RunError(msg, returncode=code, setup=True)


def _no_trajectory(job: SlamJob, name: str, code: int, tail: str) -> str:
    """Why a run that left no trajectory failed."""
    if code == 0 and job.mode == 'mono' and (story := _story(job.run_dir / LOG)):
        # A map that initialised and was reset (too few keyframes) leaves none either.
        return (
            f'{name} exited cleanly with no keyframe in {job.run_dir / KEYFRAME_TRAJECTORY} '
            f'on {job.sequence}: the log says {story}, and no map was left to save; {tail}'
        )
    if code == 0 and job.mode == 'mono':
        # mono_tum saves keyframes only, and none when the map never initialised.
        return (
            f'{name} exited cleanly without initialising on {job.sequence}: no keyframe in '
            f'{job.run_dir / KEYFRAME_TRAJECTORY} (monocular initialisation needs two '
            'frames with enough parallax and matches: more motion, more texture, or another '
            f'--refine); {tail}'
        )
    if code == 0:
        return (
            f'{name} exited cleanly but wrote no {CAMERA_TRAJECTORY} in {job.run_dir} on '
            f'{job.sequence}; {tail}'
        )
    hint = ''
    if segfaulted(code) and (story := _story(job.run_dir / LOG)):
        hint = f' (the log says {story}: ORB-SLAM3 crashes saving when its active map is empty)'
    elif segfaulted(code):
        hint = ' (ORB-SLAM3 crashes saving a trajectory when tracking never initialised)'

    return (
        f'{name} failed with {describe_exit(code)} before writing a trajectory on '
        f'{job.sequence}{hint}; {tail}'
    )


def _child_fallback(path: Path) -> str | None:
    """What thermbench's child saved instead of ORB-SLAM3's trajectory, if it had to."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        fallback = json.loads(path.read_text(encoding='utf-8')).get('fallback')
        return str(fallback) if fallback else None
    return None


def has_poses(path: Path) -> bool:
    """Whether a trajectory file exists and holds at least one pose line."""
    try:
        with path.open(encoding='utf-8', errors='replace') as f:
            return any(line.strip() and not line.lstrip().startswith('#') for line in f)
    except OSError:
        return False


def maps_created(log: Path) -> int | None:
    """How many maps ORB-SLAM3 says it initialised (``New Map created``); None: no log."""
    try:
        return log.read_text(encoding='utf-8', errors='replace').count(_MAP_CREATED)
    except OSError:
        return None


def log_banner(log: Path) -> str | None:
    """The first line the program printed (ORB-SLAM3's copyright banner), if any."""
    try:
        with log.open(encoding='utf-8', errors='replace') as f:
            for line in f:
                if line.strip() and not line.startswith(LOG_HEADER):
                    return line.strip()[:200]
    except OSError:
        return None
    return None


def log_tail(log: Path, n: int = TAIL_LINES) -> str:
    """The last ``n`` non-empty lines of the log on one line (the CLI prints one line)."""
    try:
        text = log.read_text(encoding='utf-8', errors='replace')
    except OSError:
        return '(no log)'
    lines = [
        line.strip()[:200]
        for line in text.splitlines()
        if line.strip() and not line.startswith(LOG_HEADER)
    ]
    return ' | '.join(lines[-n:]) if lines else '(ORB-SLAM3 printed nothing)'


def describe_exit(returncode: int) -> str:
    """``exit code 1``, ``signal SIGSEGV``, or a shell's 128 + n spelled out."""
    if returncode < 0:
        try:
            return f'signal {signal.Signals(-returncode).name}'
        except ValueError:
            return f'signal {-returncode}'
    text = f'exit code {returncode}'
    if returncode > 128:
        # A wrapper script (xvfb-run, a shell) reports its child's death as 128 + signal.
        with contextlib.suppress(ValueError):
            text += f' (128 + {signal.Signals(returncode - 128).name})'
    return text


def segfaulted(returncode: int) -> bool:
    """Whether the process died of SIGSEGV, itself or under a wrapper (128 + 11)."""
    return signal.SIGSEGV in (-returncode, returncode - 128)
