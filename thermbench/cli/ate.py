"""``thermbench ate GT EST [EST...]``: trajectory error, per axis, with coverage and figures.

Prints one table row per estimate (a session directory gives one row per run and its
median and spread, over "k of n runs"; an unfinished session only with
``--allow-partial``), with the ORB-SLAM3 maps it holds and which one the row measures
(``--map``: the largest alone by default, a row per map, or all as one, flagged);
``--json``, ``--csv`` and ``--plot`` write results, atomically and never over existing
files without ``--force``, and are checked writable before any work. Each file is read in
its own format and stamp unit (``thermbench.evaluation.formats``).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import TYPE_CHECKING, Any

from thermbench.cli.flags import add_flags, examples, from_flags
from thermbench.errors import InputError
from thermbench.evaluation.choices import FORMATS, EvaluateOptions
from thermbench.io.options import arguments, check_fields
from thermbench.io.paths import refuse_existing, write_atomic

if TYPE_CHECKING:
    from collections.abc import Iterator, Sequence

    from thermbench.evaluation.formats import Trajectory
    from thermbench.evaluation.trajectory import AteResult, SessionAte


_EVO_NOTE = (
    "The Euclidean and rotation numbers equal evo_ape's for the same alignment and "
    "--max-dt (evo's --t_max_diff, 0.01 s by default in both); per-axis errors and "
    'coverage are added. Where thermbench reads differently from evo: a line repeating the '
    'previous one exactly (ORB-SLAM3 after a map reset) counts once; stamps out of order are '
    'sorted (evo matches them in file order: the same pairs, so the same APE for se3, sim3 '
    'and none alignment); nanosecond stamps are recognised per file; a CSV without a header '
    'naming its columns is refused rather than read in a guessed quaternion order.'
)


def register(sub: Any) -> None:
    """Add the ``ate`` subcommand."""
    p: argparse.ArgumentParser = sub.add_parser(
        'ate',
        help='absolute trajectory error per axis, with coverage, RPE and paper figures',
        description='Compare estimates (trajectory files, BAG:/topic, run-slam run or session '
        'directories) with a ground truth (a trajectory file, BAG:/topic or a sequence '
        'directory). Files: TUM, EuRoC/ASL CSV (read by its header), rostopic echo -p CSV of a '
        'pose topic, KITTI (--format kitti). '
        'Bags: BAG:/topic (PoseStamped, PoseWithCovarianceStamped, Odometry, '
        'TransformStamped) or BAG:/tf:PARENT.CHILD (sampled at 10 Hz as evo does). ' + _EVO_NOTE,
        epilog=examples(
            'thermbench convert bag examples/data/bright_line.bag bright_line',
            'thermbench run-slam bright_line --runs 1',
            'thermbench ate bright_line/groundtruth.txt runs/bright_line/latest --align se3',
            'thermbench ate bright_line runs/bright_line/latest --plot figures --force',
        ),
    )
    p.add_argument(
        'groundtruth',
        metavar='GT',
        type=Path,
        help='the ground truth: a trajectory file, BAG:/topic, or a sequence directory '
        '(its groundtruth.txt)',
    )
    p.add_argument(
        'estimates',
        metavar='EST',
        type=Path,
        nargs='+',
        help='one or more estimates: trajectory files, BAG:/topic, or run-slam run or session '
        'directories (runs/SEQ/latest: every run, with median and spread)',
    )
    add_flags(p, EvaluateOptions)  # --max-dt, --t-offset, --align, --n-align, --delta...
    files = p.add_argument_group('trajectory files')
    files.add_argument('--format', dest='format_any', choices=(*FORMATS, 'png', 'pdf'),
                       metavar='FMT',
                       help='file format of GT and EST: auto (default: TUM, or the columns a '
                       'header names), tum, euroc (stamp [ns], p xyz, q wxyz), kitti (12 '
                       'numbers per pose, no stamps); png or pdf mean --plot-format')  # fmt: skip
    files.add_argument('--gt-format', choices=FORMATS, help='file format of GT only')
    files.add_argument('--est-format', choices=FORMATS, help='file format of the EST files only')
    files.add_argument('--times', type=Path, metavar='FILE',
                       help='stamps of KITTI poses, one per line (without: poses match by '
                       'index, as evo_ape kitti)')  # fmt: skip
    files.add_argument('--stamp-scale', type=float, metavar='F',
                       help='multiply the stamps of every file by F (1e-9 for nanoseconds; '
                       'default: detect nanoseconds per file)')  # fmt: skip
    files.add_argument('--gt-stamp-scale', type=float, metavar='F', help='the same, GT only')
    files.add_argument('--est-stamp-scale', type=float, metavar='F', help='the same, EST only')
    p.add_argument(
        '--allow-partial',
        action='store_true',
        help='evaluate a .partial or .failed run-slam session (said as k of n runs)',
    )
    p.add_argument('--label', action='append', default=[], metavar='NAME',
                   help='name of each estimate, in order (repeatable)')  # fmt: skip
    p.add_argument('--json', type=Path, metavar='FILE', help='write every number as JSON')
    p.add_argument('--csv', type=Path, metavar='FILE',
                   help='write per-pose errors: label,stamp,ex,ey,ez,e')  # fmt: skip
    p.add_argument('--plot', type=Path, nargs='?', const=Path('ate_figures'), metavar='DIR',
                   help='write figures into DIR (default ate_figures/)')  # fmt: skip
    p.add_argument('--plot-format', dest='fmt', choices=('png', 'pdf'), default=None,
                   help='figure file format (default: both, PNG and PDF)')  # fmt: skip
    p.add_argument('--title', metavar='TEXT',
                   help='the figures\' title (default: sequence | pipeline | alignment, read '
                   'from GT, the estimates\' session.json and --align)')  # fmt: skip
    p.add_argument('--force', action='store_true', help='replace existing output files')
    p.set_defaults(run=run)


def _resolve_flags(args: argparse.Namespace) -> None:
    """Per-file formats and stamp scales from the shared and the per-file flags."""
    shared = args.format_any
    if shared in {'png', 'pdf'}:
        args.fmt = args.fmt or shared
        shared = None
    args.formats = (args.fmt,) if args.fmt else ('png', 'pdf')
    args.gt_format = args.gt_format or shared or 'auto'
    args.est_format = args.est_format or shared or 'auto'
    for flag in ('--stamp-scale', '--gt-stamp-scale', '--est-stamp-scale'):
        value = getattr(args, flag[2:].replace('-', '_'))
        if value is not None and not (math.isfinite(value) and value > 0):
            msg = f'{flag} must be positive, got {value}'
            raise InputError(msg)
    if args.gt_stamp_scale is None:
        args.gt_stamp_scale = args.stamp_scale
    if args.est_stamp_scale is None:
        args.est_stamp_scale = args.stamp_scale


def run(args: argparse.Namespace) -> int:
    """Evaluate every estimate, print the table, write what was asked for."""
    if args.label and len(args.label) != len(args.estimates):
        msg = f'{len(args.label)} --label for {len(args.estimates)} estimates; give one each'
        raise InputError(msg)
    _resolve_flags(args)
    # The flags' checks are EvaluateOptions' rules ([evaluate]'s), before any file is read.
    check_fields(from_flags(args, EvaluateOptions))
    files = [p for p in (args.json, args.csv) if p is not None]
    outputs = list(files)
    if args.plot is not None:
        from thermbench.evaluation.plots import figure_paths

        outputs += figure_paths(args.plot, args.formats)
    refuse_existing(outputs, force=args.force)
    check_writable(files, folders=[args.plot] if args.plot is not None else [])
    with _warnings_after_success():
        gt, rows, sessions = _evaluate(args)
    from thermbench.evaluation.report import ate_table, errors_csv

    print(ate_table(rows, sessions))
    if args.json is not None:
        write_result(args.json, json.dumps(_json(args, rows, sessions), indent=2) + '\n')
    if args.csv is not None:
        write_result(args.csv, errors_csv(rows))
    if args.plot is not None:
        from thermbench.evaluation.plots import write_figures
        from thermbench.evaluation.report import figure_title

        made = not args.plot.exists()
        title = args.title
        if title is None:
            title = figure_title(_sequence_name(args.groundtruth), _made_by(args, sessions), rows)
        try:
            written = write_figures(args.plot, gt, rows, title=title, formats=args.formats)
        except OSError as err:
            # A full disk: a read-only or missing place was refused before the work.
            if made:
                with suppress(OSError):
                    args.plot.rmdir()  # only if nothing is in it
            why = err.strerror or err
            msg = f'{args.plot}: cannot write figures ({why}); free space or choose another --plot'
            raise InputError(msg) from None
        for path in written:
            print(f'wrote {path}')
    return 0


def _sequence_name(groundtruth: Path) -> str:
    """What the figures call the sequence: the bag it was converted from, or its file."""
    from thermbench.evaluation.formats import split_bag_spec

    if spec := split_bag_spec(str(groundtruth)):
        return f'{spec[0].stem} {spec[1]}'
    path = groundtruth.resolve()
    folder = path.parent if path.is_file() and path.name == 'groundtruth.txt' else path
    if bag := _record(folder / 'thermbench.json').get('bag'):
        return Path(str(bag)).stem
    return folder.name if folder == path.parent else path.stem


def _record(path: Path) -> dict[str, Any]:
    """A JSON record that thermbench wrote (empty if missing or unreadable)."""
    with suppress(OSError, ValueError):
        data = json.loads(path.read_text())
        if isinstance(data, dict):
            return data
    return {}


def _made_by(args: argparse.Namespace, sessions: list[tuple[str, SessionAte]]) -> str:
    """What the figures say made the estimates: labels, else ORB-SLAM3's mode per estimate."""
    from thermbench.evaluation.report import slam_name

    runs = {name: len(s.runs) for name, s in sessions}
    names = []
    for i, est in enumerate(args.estimates):
        if args.label:
            names.append(args.label[i])
            continue
        folder = est if est.is_dir() else est.parent
        record = _record(folder / 'session.json') or _record(folder / 'run.json')
        name = est.stem
        if mode := record.get('mode'):
            options = _record(Path(str(record.get('sequence'))) / 'thermbench.json').get('options')
            image = options.get('image') if isinstance(options, dict) else None
            name = slam_name(str(mode), str(image) if image else None)
        count = runs.get(est.name, 0)
        names.append(f'{name}, {count} runs' if count > 1 else name)
    return ', '.join(dict.fromkeys(names))


def _evaluate(
    args: argparse.Namespace,
) -> tuple[Trajectory, list[AteResult], list[tuple[str, SessionAte]]]:
    """The ground truth, one result per estimate (or run), and the sessions."""
    from thermbench.evaluation.trajectory import (
        ate_maps,
        ate_session,
        check_session_state,
        is_session,
        resolve_estimate,
    )

    gt = _read(args.groundtruth, args, 'gt')
    options = _options(args)
    rows: list[AteResult] = []
    sessions: list[tuple[str, SessionAte]] = []
    for i, est in enumerate(args.estimates):
        label = args.label[i] if args.label else None
        if is_session(est):
            s = ate_session(
                groundtruth=gt, session=est, allow_partial=args.allow_partial, **options
            )
            name = label or est.name
            several = len(args.estimates) > 1
            for r in s.runs:
                rows.append(_relabel(r, f'{name}/{r.label}' if several else r.label))
            sessions.append((name, s))
        elif est.is_dir():
            check_session_state(est, allow_partial=args.allow_partial)
            rows += ate_maps(groundtruth=gt, estimate=est, label=label, **options)
        else:
            tracking = resolve_estimate(est)[1] if est.is_file() else None
            traj = _read(est, args, 'est')
            rows += ate_maps(
                groundtruth=gt, estimate=traj, label=label, tracking_csv=tracking, **options
            )
    return gt, rows, sessions


class _Held(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


@contextmanager
def _warnings_after_success() -> Iterator[None]:
    """Hold the readers' warnings until every estimate is evaluated.

    A refusal is then one line; on success each warning (stamps sorted, nanoseconds
    read, repeated stamps kept) is said once the work is done.
    """
    logger = logging.getLogger('thermbench.evaluation')
    held = _Held()
    propagate = logger.propagate
    logger.addHandler(held)
    logger.propagate = False
    try:
        yield
    finally:
        logger.removeHandler(held)
        logger.propagate = propagate
    for record in held.records:
        logger.handle(record)


def _read(path: Path, args: argparse.Namespace, which: str) -> Trajectory:
    """GT or one EST file (or ``BAG:/topic``), with its own format and stamp scale."""
    from thermbench.evaluation.formats import read_trajectory, split_bag_spec
    from thermbench.evaluation.trajectory import resolve_estimate, resolve_groundtruth

    spec = str(path)
    if which == 'gt' and (path.is_dir() or split_bag_spec(spec) is None):
        path = resolve_groundtruth(path)
    if which == 'est' and not path.exists() and split_bag_spec(spec) is None:
        resolve_estimate(path)  # says what an estimate can be
    return read_trajectory(
        path if path.exists() else spec,
        fmt=getattr(args, f'{which}_format'),
        stamp_scale=getattr(args, f'{which}_stamp_scale'),
        times=args.times,
        flag=f'--{which}-stamp-scale',
        format_flag=f'--{which}-format',
    )


def _relabel(r: AteResult, label: str) -> AteResult:
    from dataclasses import replace

    return replace(r, label=label)


def _json(
    args: argparse.Namespace, rows: Sequence[AteResult], sessions: Sequence[tuple[str, SessionAte]]
) -> dict[str, Any]:
    from thermbench.evaluation.report import ate_json

    options = {
        **_options(args),
        'gt_format': args.gt_format,
        'est_format': args.est_format,
        'gt_stamp_scale': args.gt_stamp_scale,
        'times': None if args.times is None else str(args.times),
    }
    return ate_json(args.groundtruth, options, rows, sessions)


def check_writable(outputs: Sequence[Path], *, folders: Sequence[Path] = ()) -> None:
    """Refuse, before any work, outputs that cannot be written where they are to go.

    Each output file's (or output folder's) nearest existing folder must be one a file
    can be created in: probed by creating one, since permission bits say nothing for
    root or on a read-only mount.

    Raises:
        InputError: The first output that cannot be written, and why.

    """
    probed: dict[Path, str | None] = {}
    for path in [*outputs, *folders]:
        folder = path.absolute() if path in folders else path.absolute().parent
        while not folder.exists():
            folder = folder.parent
        if folder not in probed:
            probed[folder] = _probe(folder)
        if (why := probed[folder]) is not None:
            msg = f'{path}: cannot write there ({why}); choose another path'
            raise InputError(msg)


def _probe(folder: Path) -> str | None:
    import tempfile  # here, not at the top: --help need not pay for it (nor for random)

    if not folder.is_dir():
        return f'{folder} is not a directory'
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix='.thermbench-probe-')
    except OSError as err:
        return str(err.strerror or err)
    os.close(fd)
    with suppress(OSError):
        Path(name).unlink()
    return None


def write_result(path: Path, text: str) -> None:
    """Write a result file atomically (its folder made if need be), or say why not.

    Raises:
        InputError: The file cannot be written (a full disk, a read-only folder).

    """
    try:
        if path.parent != Path():
            path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, text)
    except OSError as err:
        msg = f'{path}: cannot write ({err.strerror or err}); free space or choose another path'
        raise InputError(msg) from None


def _options(args: argparse.Namespace) -> dict[str, Any]:
    """The ``ate`` keyword arguments the flags set (also written into ``--json``).

    They are the fields of ``EvaluateOptions`` and ``stamp_scale``, the estimates' (run
    directories and sessions are read by ``ate``); the ground truth is read once, with
    its own.
    """
    return {**arguments(from_flags(args, EvaluateOptions)), 'stamp_scale': args.est_stamp_scale}
