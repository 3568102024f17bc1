"""``run-slam`` as a library: settings, vocabulary, run directories, repeats, honest counts.

One call runs ORB-SLAM3 ``runs`` times on a TUM sequence (ORB-SLAM3 is not deterministic,
so one run proves little) and leaves, KISS-ICP style::

    OUT/<sequence>/<timestamp>/          the session (``OUT/<sequence>/latest`` points here)
        settings.yaml                    the settings used (overrides applied)
        summary.json                     every run's counts and their spread
        run_01/ ...                      one directory per run: CameraTrajectory.txt,
                                         KeyFrameTrajectory.txt, tracking.csv, orbslam3.log,
                                         run.json

A session is written as ``<timestamp>.partial`` and renamed when done; one whose runs all
failed is renamed ``<timestamp>.failed`` and kept, logs and all, for a look.

Tracking is counted honestly: a frame is tracked only if ORB-SLAM3 says OK *and* it has
map points behind it (it says OK on frames with none), RECENTLY_LOST frames are counted
apart (their poses are in the trajectory), and lost segments and new maps are listed.
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
import shutil
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import suppress
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np

from thermbench import __version__
from thermbench.errors import InputError, ThermbenchError
from thermbench.slam.backend import (
    KEYFRAME_TRAJECTORY,
    Backend,
    Mode,
    SlamJob,
    SlamResult,
)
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

    Raises:
        InputError: Not a directory, no rgb.txt / associations.txt, no readable image.

    """
    if not sequence.is_dir():
        msg = f'{sequence} is not a directory; run-slam takes a TUM RGB-D sequence directory'
        raise InputError(msg)
    listing = 'associations.txt' if mode == 'rgbd' else 'rgb.txt'
    if not (sequence / listing).is_file():
        hint = (
            'convert it with thermbench convert bag'
            if not (sequence / 'rgb.txt').is_file()
            else 'it has no depth: use --mode mono, or convert with --depth sensor'
        )
        msg = f'{sequence} is not a TUM RGB-D sequence (no {listing}); {hint}'
        raise InputError(msg)
    first = next(
        (
            line.split()
            for line in (sequence / listing).read_text().splitlines()
            if line.strip() and not line.startswith('#')
        ),
        None,
    )
    image = cv2.imread(str(sequence / first[1]), cv2.IMREAD_UNCHANGED) if first else None
    if image is None:
        msg = f'{sequence}/{listing} lists no readable image'
        raise InputError(msg)
    return int(image.shape[1]), int(image.shape[0])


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
    text = apply_overrides(path.read_text(), overrides)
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


def make_backend(name: BackendName, *, orbslam3_bin: Path | None = None) -> Backend:
    """The backend called ``name``.

    Raises:
        InputError: Unknown name, the extra or the binary missing.

    """
    if name == 'embedded':
        from thermbench.slam.embedded import EmbeddedBackend

        return EmbeddedBackend()
    if name == 'binary':
        from thermbench.slam.binary import BinaryBackend

        return BinaryBackend(orbslam3_bin)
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
        InputError: Bad sequence, settings, vocabulary, options or backend.
        ThermbenchError: Every run failed (the first failure's message, and where the
            session's logs are).

    """
    if runs < 1 or jobs < 1:
        msg = f'--runs and --jobs must be 1 or more, got {runs} and {jobs}'
        raise InputError(msg)
    if mode not in ('rgbd', 'mono'):
        msg = f'--mode {mode!r}: choose rgbd or mono'
        raise InputError(msg)
    size = check_sequence(sequence, mode)
    text = resolve_settings(sequence, settings, overrides or [], image_size=size, mode=mode)
    vocab = resolve_vocabulary(vocabulary)
    impl = make_backend(backend, orbslam3_bin=orbslam3_bin)

    name = sequence.resolve().name
    stamp = time.strftime('%Y%m%d-%H%M%S')
    parent = out_root / name
    final = parent / stamp
    suffix = 1
    while final.exists() or final.with_name(final.name + '.partial').exists():
        suffix += 1
        final = parent / f'{stamp}-{suffix}'
    partial = final.with_name(final.name + '.partial')
    partial.mkdir(parents=True)
    settings_path = partial / 'settings.yaml'
    settings_path.write_text(text)

    def one(index: int) -> RunReport:
        run_dir = partial / f'run_{index:02d}'
        run_dir.mkdir()
        job = SlamJob(
            sequence=sequence,
            settings=settings_path,
            vocabulary=vocab,
            run_dir=run_dir,
            mode=mode,
            timeout_s=timeout_s,
        )
        report = RunReport(index=index, run_dir=str(final / run_dir.name), ok=False)
        started = time.perf_counter()
        result: SlamResult | None = None
        try:
            result = impl.run(job)
            report.ok = True
            report.warnings = result.warnings
        except ThermbenchError as err:
            report.error = str(err).replace(str(partial), str(final))
        report.wall_s = time.perf_counter() - started
        report.tracking = tally_tracking(run_dir)
        (run_dir / 'run.json').write_text(
            json.dumps(
                {
                    'backend': impl.name,
                    'versions': _versions(impl.name),
                    'sequence': str(sequence),
                    'mode': mode,
                    'vocabulary': str(vocab),
                    'vocabulary_sha256': _sha256(vocab),
                    'returncode': result.returncode if result else None,
                    **asdict(report),
                },
                indent=2,
                default=str,
            )
        )
        return report

    with ThreadPoolExecutor(min(jobs, runs)) as pool:
        reports = list(pool.map(one, range(1, runs + 1)))
    session = SessionReport(
        session_dir=final, sequence=str(sequence), backend=impl.name, runs=reports
    )
    (partial / 'summary.json').write_text(json.dumps(_summary(session), indent=2, default=str))
    if not session.succeeded:
        failed = final.with_name(final.name + '.failed')
        partial.rename(failed)
        first = reports[0].error or 'unknown failure'
        msg = f'{first.replace(str(final), str(failed))} (all {runs} run(s) failed; see {failed})'
        raise ThermbenchError(msg)
    partial.rename(final)
    _point_latest(parent, final)
    return session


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
        link.with_suffix('.txt').write_text(final.name + '\n')
