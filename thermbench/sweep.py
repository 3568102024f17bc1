"""Benchmark matrices: a pipeline file with a ``[sweep]`` table, run as tasks on Dask.

A sweep file is a pipeline file (``thermbench.pipeline``) plus::

    [sweep]
    "input.bag" = ["a.bag", "b.bag"]          # dotted pipeline keys, in quotes, and values
    "convert.refine" = ["temporal", "clahe"]
    repeats = 3                               # ORB-SLAM3 runs per cell
    exclude = [{ "input.bag" = "b.bag", "convert.refine" = "clahe" }]
    compare = "convert.refine"                # paired tests between its values
    retries = 2                               # resubmissions of a task whose worker died
    seed = 0                                  # of the bootstrap

Each combination of values (a *cell*) is checked as its own pipeline (``pipeline.prepare``)
before anything runs. The job, as Dask tasks (``run_sweep``)::

    convert (one per distinct sequence: ``pipeline.convert_cached``, by content hash)
      -> run-slam, one run each (repeats per cell)
      -> ate of that run, written to its ``record.json``
    -> results.csv (one row per run), report.json, report.md, figures

under ``OUT/<name>/``: ``sequences/<hash>/``, ``runs/<cell>/rNN/`` (the run-slam session and
``record.json``), ``sweep.json`` (the resolved cells). A run is keyed by its cell's content
hash (sequence fingerprint, ``[slam]`` and ``[evaluate]``, settings files' contents) and
its repeat index: a rerun skips every run whose record says ``ok`` and fills in the rest.

Failures are told apart: ORB-SLAM3 losing the sequence, or a trajectory that cannot be
evaluated, is a *measurement* (recorded as a failed run, never retried: retrying would
hide how often it fails). A task whose worker died, or that raised anything else, is
resubmitted up to ``retries`` times (counted in the report) and then recorded as failed
with its log. A bad input found by a task (an ``InputError``: a bag without its topics, an
output root a worker cannot see) stops the sweep with one line.

Deliberately not here: the pipeline's own stages (``pipeline``), the statistics of one
trajectory (``evaluation``), and any copying of images through the client: tasks pass
paths, so every worker must see ``OUT`` at the same path (a shared filesystem).
"""

from __future__ import annotations

import csv
import importlib.util
import io
import itertools
import json
import logging
import math
import os
import re
import socket
import time
import tomllib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from thermbench import __version__
from thermbench.errors import InputError, SlamError
from thermbench.evaluation.report import figures_markdown
from thermbench.io.options import arguments
from thermbench.io.paths import check_output_apart, write_atomic
from thermbench.pipeline import (
    SCHEMA,
    Plan,
    check_keys,
    content_hash,
    convert_cached,
    convert_fingerprint,
    prepare,
)

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    from thermbench.convert import ConvertOptions
    from thermbench.evaluation.choices import EvaluateOptions
    from thermbench.slam.options import SlamOptions

log = logging.getLogger(__name__)

#: The ``[sweep]`` keys that are not dotted pipeline keys, and their types.
SWEEP_KEYS: dict[str, tuple[type, ...]] = {
    'repeats': (int,),
    'exclude': (list,),
    'compare': (str,),
    'retries': (int,),
    'seed': (int,),
}
#: ``[cluster]``: a dask-jobqueue ``SLURMCluster`` (``--cluster slurm``) and its scaling.
CLUSTER_KEYS: dict[str, tuple[type, ...]] = {
    'queue': (str,),
    'account': (str,),
    'cores': (int,),
    'memory': (str,),
    'walltime': (str,),
    'adapt_min': (int,),
    'adapt_max': (int,),
}
#: Tables a sweep may vary: the input and the stages (``[slam] runs``/``jobs`` are the
#: sweep's ``repeats`` and the cluster's business).
_SWEPT_TABLES = ('input', 'input.simulate', 'convert', 'slam', 'evaluate')
_NOT_SWEPT = {'slam.runs', 'slam.jobs'}
#: The per-run numbers results.csv holds (``AteResult.summary``'s, plus tracking).
NUMBERS = ('rmse', 'mean', 'median', 'max', 'ok_fraction', 'coverage', 'rot_rmse_deg')
#: A cell's metrics (``cell_metrics``), named as a pipeline names its own, so that one
#: ``[regress]`` table reads the same in a pipeline file and in a sweep file.
METRICS = frozenset({f'{n}_{s}' for n in NUMBERS for s in ('median', 'max')} | {'runs_failed'})
BOOTSTRAP = 2000


@dataclass(frozen=True)
class Cell:
    """One combination of swept values, checked as a pipeline.

    Attributes:
        values: The swept dotted keys and this cell's value of each.
        plan: The cell's pipeline, every stage checked.
        bag: The recording it converts.
        sequence: The convert fingerprint (``pipeline.convert_fingerprint``).
        key: The cell's content hash (sequence, ``[slam]``, ``[evaluate]``, settings).

    """

    values: dict[str, Any]
    plan: Plan
    bag: Path
    sequence: str
    key: str

    @property
    def label(self) -> str:
        """``key=value, ...`` with paths shortened to their names."""
        return ', '.join(f'{k}={_short(v)}' for k, v in self.values.items())


@dataclass(frozen=True)
class Sweep:
    """A parsed, checked sweep file."""

    path: Path
    name: str
    axes: dict[str, list[Any]]
    cells: list[Cell]
    repeats: int = 3
    retries: int = 2
    seed: int = 0
    compare: str | None = None
    cluster: dict[str, Any] = field(default_factory=dict)

    @property
    def tasks(self) -> int:
        """Dask tasks of a fresh sweep: converts, and a run and an ate per repeat."""
        return len({c.sequence for c in self.cells}) + 2 * self.repeats * len(self.cells)


def _short(value: Any) -> str:
    if isinstance(value, str) and os.sep in value:
        return Path(value).name
    return str(value)


def _toml(value: Any) -> str:
    """A TOML literal for a value read from TOML (what ``--set`` parses back)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, list):
        return '[' + ', '.join(_toml(v) for v in value) + ']'
    return repr(value)


def _line(text: str, key: str) -> int:
    pattern = re.compile(rf'\s*["\']?{re.escape(key)}["\']?\s*=')
    for number, line in enumerate(text.splitlines(), start=1):
        if pattern.match(line):
            return number
    return 1


def load_sweep(path: Path) -> Sweep:
    """Parse a sweep file, check its ``[sweep]`` table and every cell as a pipeline.

    Raises:
        InputError: A bad pipeline part (as ``pipeline.prepare``), an unknown or mistyped
            ``[sweep]`` key or value, an exclusion naming no swept value, or a cell whose
            options are bad; one line naming the file, the line and the key.

    """
    try:
        text = path.read_text(encoding='utf-8')
        data = tomllib.loads(text)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        prepare(path)  # its one line for a missing, unreadable or malformed file
        raise
    table = data.get('sweep')
    if not isinstance(table, dict):
        msg = f'{path}: no [sweep] table; a sweep file is a pipeline plus [sweep] (see README)'
        raise InputError(msg)
    axes: dict[str, list[Any]] = {}
    options: dict[str, Any] = {}
    for key, value in table.items():
        where = f'{path}:{_line(text, key)}: [sweep]'
        if key in SWEEP_KEYS:
            kinds = SWEEP_KEYS[key]
            if isinstance(value, bool) or not isinstance(value, kinds):
                names = ' or '.join(k.__name__ for k in kinds)
                msg = f'{where} {key} must be {names}, got {value!r}'
                raise InputError(msg)
            options[key] = value
            continue
        axes[key] = _check_axis(where, key, value)
    if not axes:
        msg = f'{path}: [sweep] varies nothing; add a key like "convert.refine" = ["a", "b"]'
        raise InputError(msg)
    repeats, retries = options.get('repeats', 3), options.get('retries', 2)
    if repeats < 1 or retries < 0:
        msg = f'{path}: [sweep] repeats must be 1 or more and retries 0 or more'
        raise InputError(msg)
    compare = options.get('compare')
    if compare is not None and compare not in axes:
        msg = f'{path}: [sweep] compare = {compare!r} is not swept; one of {", ".join(axes)}'
        raise InputError(msg)
    excluded = [_check_exclusion(path, e, axes) for e in options.get('exclude', [])]
    cluster = _check_cluster(path, text, data.get('cluster', {}))
    cells = []
    for combo in itertools.product(*axes.values()):
        values = dict(zip(axes, combo, strict=True))
        if any(all(values[k] == v for k, v in e.items()) for e in excluded):
            continue
        cells.append(_cell(path, values))
    if not cells:
        msg = f'{path}: [sweep] exclude leaves no cell to run'
        raise InputError(msg)
    name = cells[0].plan.pipe.name
    return Sweep(
        path=path,
        name=name,
        axes=axes,
        cells=cells,
        repeats=repeats,
        retries=retries,
        seed=options.get('seed', 0),
        compare=compare,
        cluster=cluster,
    )


def _check_cluster(path: Path, text: str, table: Any) -> dict[str, Any]:
    if not isinstance(table, dict):
        msg = f'{path}: cluster must be a table like [cluster]'
        raise InputError(msg)
    check_keys(path, text, 'cluster', table, CLUSTER_KEYS)
    return dict(table)


def _check_axis(where: str, key: str, value: Any) -> list[Any]:
    table, _, leaf = key.rpartition('.')
    if isinstance(value, dict):
        msg = f'{where} {key} is a table: write a swept key in quotes, "{key}.KEY" = [...]'
        raise InputError(msg)
    if table not in _SWEPT_TABLES or leaf not in SCHEMA[table] or key in _NOT_SWEPT:
        known = ', '.join(sorted(SWEEP_KEYS))
        msg = (
            f'{where} unknown key {key!r}: a swept key is "TABLE.KEY" of [input], '
            f'[convert], [slam] or [evaluate] (not slam.runs/jobs: use repeats), or {known}'
        )
        raise InputError(msg)
    if not isinstance(value, list) or not value:
        msg = f'{where} {key} must be a list of values, got {value!r}'
        raise InputError(msg)
    kinds = SCHEMA[table][leaf]
    for item in value:
        if (isinstance(item, bool) and bool not in kinds) or not isinstance(item, kinds):
            names = ' or '.join(k.__name__ for k in kinds)
            msg = f'{where} {key}: each value must be {names}, got {item!r}'
            raise InputError(msg)
    if len({json.dumps(v) for v in value}) != len(value):
        msg = f'{where} {key} lists a value twice: {value!r}'
        raise InputError(msg)
    return list(value)


def _check_exclusion(path: Path, entry: Any, axes: dict[str, list[Any]]) -> dict[str, Any]:
    if not isinstance(entry, dict) or not entry:
        msg = f'{path}: [sweep] exclude must be a list of tables like {{ "convert.refine" = "x" }}'
        raise InputError(msg)
    for key, value in entry.items():
        if key not in axes or value not in axes[key]:
            msg = f'{path}: [sweep] exclude {key} = {value!r} is not a swept value'
            raise InputError(msg)
    return entry


def _cell(path: Path, values: dict[str, Any]) -> Cell:
    overrides = [f'{k}={_toml(v)}' for k, v in values.items()]
    try:
        plan = prepare(path, overrides, extra=('sweep', 'cluster'))
    except InputError as err:
        label = ', '.join(f'{k}={v!r}' for k, v in values.items())
        raise type(err)(f'cell {label}: {err}') from None
    if plan.bag is None:
        msg = f'{path}: a sweep converts recordings: give [input] bag, not [input.simulate]'
        raise InputError(msg)
    sequence = convert_fingerprint(plan.bag, plan.convert)
    slam = asdict(replace(plan.slam, runs=1, jobs=1))
    files = [f for f in (plan.slam.settings, plan.slam.vocabulary) if f is not None]
    key = content_hash('cell', sequence, slam, asdict(plan.evaluate), *files)
    resolved = {k: _resolved(plan, k, v) for k, v in values.items()}
    return Cell(values=resolved, plan=plan, bag=plan.bag, sequence=sequence, key=key)


def _resolved(plan: Plan, key: str, value: Any) -> Any:
    table, _, leaf = key.rpartition('.')
    return plan.pipe.tables.get(table, {}).get(leaf, value)  # paths made absolute


# -- tasks (run on the workers) -----------------------------------------------------------


def convert_task(bag: str, seq: str, options: ConvertOptions, root: str) -> str:
    """Convert a bag once (reused by content hash); returns the sequence folder.

    Raises:
        InputError: This worker cannot see the sweep's output root, or the bag is bad.

    """
    if not Path(root).is_dir():
        msg = (
            f'worker on {socket.gethostname()} cannot see the output root {root}: every worker '
            'must share the filesystem of --out (the same path on each node)'
        )
        raise InputError(msg)
    convert_cached(Path(bag), Path(seq), options)
    return seq


def slam_task(seq: str, run_root: str, options: SlamOptions) -> dict[str, Any]:
    """One ORB-SLAM3 run into ``run_root``; a lost sequence is a result, not an error."""
    from thermbench.slam.run import run_slam

    start = time.perf_counter()
    try:
        session = run_slam(Path(seq), out_root=Path(run_root), **arguments(options))
    except SlamError as err:
        return {'session': None, 'error': f'ORB-SLAM3: {err}', 'slam_s': _since(start)}
    return {'session': str(session.session_dir), 'error': None, 'slam_s': _since(start)}


def ate_task(
    slam: dict[str, Any], seq: str, options: EvaluateOptions, record: str, row: dict[str, Any]
) -> dict[str, Any]:
    """ATE of one run, written to ``record`` (atomically) and returned as a results row."""
    from thermbench.evaluation.trajectory import ate_session

    row = {**row, 'slam_s': slam['slam_s'], 'error': slam['error']}
    if slam['session'] is not None:
        try:
            result = ate_session(
                groundtruth=Path(seq) / 'groundtruth.txt',
                session=Path(slam['session']),
                **arguments(options),
            )
        except InputError as err:
            row['error'] = f'ate: {err}'
        else:
            if result.runs:
                summary = result.runs[0].summary()
                row.update({n: summary.get(n) for n in NUMBERS})
            else:
                row['error'] = f'ate: {result.failed[0][1]}'
    row['status'] = 'ok' if row['error'] is None else 'failed'
    row['log'] = _log_of(Path(record).parent)
    write_atomic(Path(record), json.dumps(row, indent=2))
    return row


def _since(start: float) -> float:
    return round(time.perf_counter() - start, 3)


def _log_of(run_root: Path) -> str | None:
    logs = sorted(run_root.glob('*/*/run_*/orbslam3.log'), key=lambda p: p.stat().st_mtime)
    return str(logs[-1]) if logs else None


# -- the client -------------------------------------------------------------------------


@dataclass(eq=False)
class _Task:
    """A task as the client resubmits it: the function, its arguments, its upstream."""

    name: str
    fn: Callable[..., Any]
    args: tuple[Any, ...]
    upstream: _Task | None = None
    attempts: int = 0
    future: Any = None
    used: Any = None  # the upstream future this submission depends on
    gave_up: str | None = None
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass
class SweepResult:
    """Where a sweep left its results and what they were."""

    out_dir: Path
    rows: list[dict[str, Any]]
    skipped: int
    retried_tasks: int
    retries: int
    report_md: Path
    wall_s: float
    tasks: int


def plan_runs(sweep: Sweep, out: Path) -> tuple[list[dict[str, Any]], list[tuple[Cell, int]]]:
    """The rows already finished (``ok`` records) and the (cell, repeat) still to run."""
    done, todo = [], []
    for cell in sweep.cells:
        for repeat in range(1, sweep.repeats + 1):
            record = _run_root(out, cell, repeat) / 'record.json'
            row = _read_record(record)
            if row is not None and row.get('status') == 'ok' and row.get('cell') == cell.key:
                done.append(row)
            else:
                todo.append((cell, repeat))
    return done, todo


def _read_record(path: Path) -> dict[str, Any] | None:
    try:
        row = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return row if isinstance(row, dict) else None


def _run_root(out: Path, cell: Cell, repeat: int) -> Path:
    return out / 'runs' / cell.key[:16] / f'r{repeat:02d}'


def _sequence_dir(out: Path, cell: Cell) -> Path:
    return out / 'sequences' / cell.sequence[:16]


def check_out(sweep: Sweep, out_root: Path) -> Path:
    """``OUT/<name>/``, refused when it overlaps an input or holds what is not a sweep's.

    Raises:
        InputError: It is, holds or lies inside an input, or it is not empty and holds no
            ``sweep.json`` (a pipeline's results, say).

    """
    out = out_root / sweep.name
    inputs = {f for cell in sweep.cells for f in cell.plan.inputs}
    for output in (out_root, out):
        check_output_apart(output, sorted(inputs), what='--out')
    if out.is_dir() and any(out.iterdir()) and not (out / 'sweep.json').is_file():
        msg = (
            f"{out} holds results that are not a sweep's (no sweep.json); they are kept: "
            'choose another --out or another [pipeline] name'
        )
        raise InputError(msg)
    return out


def run_sweep(
    sweep: Sweep,
    client: Any,
    *,
    out_root: Path = Path('out'),
    on_row: Callable[[dict[str, Any]], None] | None = None,
    resume: bool = True,
) -> SweepResult:
    """Run every unfinished run of ``sweep`` on ``client`` and write the reports.

    Args:
        sweep: The checked sweep (``load_sweep``).
        client: A Dask client (``open_client``).
        out_root: Results go to ``out_root/<name>/``.
        on_row: Called with each run's results row as it comes.
        resume: Skip the runs an earlier sweep finished; False runs every one anew (a
            regression check measures the code as it is now). Earlier sessions are kept
            either way; a rerun's record replaces the earlier one.

    Raises:
        InputError: ``out_root`` is unusable (``check_out``) or a task found bad input.
        KeyboardInterrupt: Interrupted; the futures are cancelled, finished runs are kept.

    """
    start = time.perf_counter()
    out = check_out(sweep, out_root)
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(out / 'sweep.json', json.dumps(_describe(sweep), indent=2, default=str))
    except OSError as err:
        msg = f'--out {out_root}: cannot write {out}: {err.strerror or err}'
        raise InputError(msg) from None
    done, todo = plan_runs(sweep, out)
    if not resume:
        done, todo = [], [(c, k) for c in sweep.cells for k in range(1, sweep.repeats + 1)]
    tasks = _graph(sweep, out, todo)
    rows = list(done)
    try:
        rows += _execute(client, tasks, sweep.retries, on_row)
    except BaseException:
        client.cancel([t.future for t in tasks if t.future is not None], force=True)
        raise
    retried = [t for t in tasks if t.attempts > 1]
    result = SweepResult(
        out_dir=out,
        rows=sorted(rows, key=lambda r: (r['cell_index'], r['repeat'])),
        skipped=len(done),
        retried_tasks=len(retried),
        retries=sum(t.attempts - 1 for t in retried),
        report_md=out / 'report.md',
        wall_s=time.perf_counter() - start,
        tasks=len(tasks),
    )
    write_reports(sweep, result)
    return result


def _describe(sweep: Sweep) -> dict[str, Any]:
    return {
        'file': str(sweep.path),
        'name': sweep.name,
        'thermbench': __version__,
        'repeats': sweep.repeats,
        'cells': [{'key': c.key, 'values': c.values, 'sequence': c.sequence} for c in sweep.cells],
    }


def _graph(sweep: Sweep, out: Path, todo: list[tuple[Cell, int]]) -> list[_Task]:
    """The convert, slam and ate tasks of the runs still to do (converts shared)."""
    converts: dict[str, _Task] = {}
    tasks: list[_Task] = []
    index = {c.key: i for i, c in enumerate(sweep.cells)}
    for cell, repeat in todo:
        seq = str(_sequence_dir(out, cell))
        if cell.sequence not in converts:
            converts[cell.sequence] = _Task(
                f'convert-{cell.sequence[:12]}',
                convert_task,
                (str(cell.bag), seq, cell.plan.convert, str(out)),
            )
            tasks.append(converts[cell.sequence])
        run_root = _run_root(out, cell, repeat)
        slam = _Task(
            f'slam-{cell.key[:12]}-{repeat}',
            slam_task,
            (None, str(run_root), replace(cell.plan.slam, runs=1, jobs=1)),
            upstream=converts[cell.sequence],
        )
        row = {
            'cell': cell.key,
            'cell_index': index[cell.key],
            'repeat': repeat,
            'sequence': cell.sequence,
            **{k: cell.values[k] for k in sweep.axes},
        }
        ate = _Task(
            f'ate-{cell.key[:12]}-{repeat}',
            ate_task,
            (None, seq, cell.plan.evaluate, str(run_root / 'record.json'), row),
            upstream=slam,
            meta={'row': row, 'record': run_root / 'record.json'},
        )
        tasks += [slam, ate]
    return tasks


def _submit(client: Any, task: _Task) -> Any:
    task.attempts += 1
    args = task.args
    if task.upstream is not None:
        task.used = task.upstream.future
        args = (task.used, *args[1:])
    task.future = client.submit(
        task.fn, *args, key=f'{task.name}-{task.attempts}-{os.urandom(3).hex()}', pure=False
    )
    return task.future


def _execute(
    client: Any,
    tasks: list[_Task],
    retries: int,
    on_row: Callable[[dict[str, Any]], None] | None,
) -> list[dict[str, Any]]:
    """Submit every task and resubmit those lost, until each ate task has its row."""
    from distributed import as_completed

    by_key: dict[str, _Task] = {}
    for task in tasks:
        by_key[_submit(client, task).key] = task
    rows: list[dict[str, Any]] = []
    pending = as_completed([t.future for t in tasks])  # type: ignore[no-untyped-call]
    for future in pending:
        task = by_key.pop(future.key)
        if task.future is not future:
            continue  # an attempt already replaced
        if future.status == 'finished':
            if task.fn is ate_task:
                row = {**future.result(), 'attempts': _chain_attempts(task)}
                rows.append(_amend(task, row))
                if on_row is not None:
                    on_row(row)
            continue
        for again in _handle_error(task, future.exception(), retries, rows, on_row):
            by_key[_submit(client, again).key] = again
            pending.add(again.future)  # type: ignore[no-untyped-call]
    return rows


def _chain_attempts(task: _Task) -> int:
    """Submissions of this run's slam and ate tasks beyond the first of each, plus one."""
    return task.attempts + (task.upstream.attempts if task.upstream else 1) - 1


def _amend(task: _Task, row: dict[str, Any]) -> dict[str, Any]:
    write_atomic(task.meta['record'], json.dumps(row, indent=2))
    return row


def _handle_error(
    task: _Task,
    error: BaseException,
    retries: int,
    rows: list[dict[str, Any]],
    on_row: Callable[[dict[str, Any]], None] | None,
) -> list[_Task]:
    """What to resubmit after ``task``'s future failed (its upstream first, if it failed)."""
    up = task.upstream
    if up is not None and (task.used is not up.future or up.future.status == 'error'):
        # Failed because its upstream did: resubmit that (once), then this one after it.
        if up.gave_up is None and task.used is up.future:
            again = _handle_error(up, up.future.exception(), retries, rows, on_row)
            if up.gave_up is None:
                task.attempts -= 1  # this attempt never ran
                return [*again, task]
        elif up.gave_up is None:
            task.attempts -= 1
            return [task]
        return _give_up(task, up.gave_up, rows, on_row)
    if isinstance(error, InputError):
        raise error
    log.warning('%s failed on attempt %d: %s', task.name, task.attempts, _what(error))
    if task.attempts <= retries:
        return [task]
    return _give_up(task, f'{task.name} failed {task.attempts} times: {_what(error)}', rows, on_row)


def _give_up(
    task: _Task,
    why: str,
    rows: list[dict[str, Any]],
    on_row: Callable[[dict[str, Any]], None] | None,
) -> list[_Task]:
    task.gave_up = why
    if task.fn is ate_task:
        record = task.meta['record']
        row = {
            **task.meta['row'],
            'status': 'failed',
            'error': why,
            'attempts': _chain_attempts(task),
            'log': _log_of(record.parent),
        }
        rows.append(_amend(task, row))
        if on_row is not None:
            on_row(row)
    return []


def _what(error: BaseException) -> str:
    return f'{type(error).__name__}: {error}'.strip().rstrip(':')


# -- statistics ---------------------------------------------------------------------------


@dataclass(frozen=True)
class CellStats:
    """One cell's runs: ATE RMSE spread, a bootstrap interval of its median, tracking."""

    runs: int
    ok: int
    failed: int
    median: float | None
    q1: float | None
    q3: float | None
    min: float | None
    max: float | None
    ci_low: float | None
    ci_high: float | None
    tracked_median: float | None


def cell_stats(
    values: Iterable[float], tracked: Iterable[float | None], *, runs: int, seed: int
) -> CellStats:
    """Median, IQR, range and a seeded percentile-bootstrap 95 % CI of the median."""
    ate = np.asarray(list(values), dtype=float)
    share = np.asarray([t for t in tracked if t is not None], dtype=float)
    tracked_median = float(np.median(share)) if share.size else None
    if not ate.size:
        return CellStats(
            runs=runs,
            ok=0,
            failed=runs,
            median=None,
            q1=None,
            q3=None,
            min=None,
            max=None,
            ci_low=None,
            ci_high=None,
            tracked_median=tracked_median,
        )
    rng = np.random.default_rng(seed)
    medians = np.median(rng.choice(ate, size=(BOOTSTRAP, ate.size), replace=True), axis=1)
    q1, q3 = np.percentile(ate, [25, 75])
    low, high = np.percentile(medians, [2.5, 97.5])
    return CellStats(
        runs=runs,
        ok=int(ate.size),
        failed=runs - int(ate.size),
        median=float(np.median(ate)),
        q1=float(q1),
        q3=float(q3),
        min=float(ate.min()),
        max=float(ate.max()),
        ci_low=float(low),
        ci_high=float(high),
        tracked_median=tracked_median,
    )


def cell_metrics(sweep: Sweep, rows: Iterable[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Each cell's ``METRICS``: median and max over its ``ok`` runs, and the runs not ``ok``.

    Returns:
        Cell key to metric name to value (None where no run measured that number).

    """
    rows = list(rows)
    out: dict[str, dict[str, Any]] = {}
    for cell in sweep.cells:
        mine = [r for r in rows if r['cell'] == cell.key]
        ok = [r for r in mine if r.get('status') == 'ok']
        metrics: dict[str, float | None] = {}
        for n in NUMBERS:
            values = [float(r[n]) for r in ok if r.get(n) is not None]
            metrics[f'{n}_median'] = float(np.median(values)) if values else None
            metrics[f'{n}_max'] = max(values) if values else None
        metrics['runs_failed'] = float(sweep.repeats - len(ok))  # a missing run failed too
        out[cell.key] = metrics
    return out


@dataclass(frozen=True)
class Comparison:
    """Two values of the compared key, paired over the other keys' cells."""

    a: str
    b: str
    pairs: int
    median_difference: float | None
    p: float | None
    p_holm: float | None
    significant: bool


def holm(p_values: list[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (step-down, monotone, capped at 1)."""
    order = sorted(range(len(p_values)), key=lambda i: p_values[i])
    adjusted = [1.0] * len(p_values)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p_values) - rank) * p_values[i]))
        adjusted[i] = running
    return adjusted


def compare(
    sweep: Sweep, medians: dict[str, float | None], *, alpha: float = 0.05
) -> list[Comparison]:
    """Paired Wilcoxon signed-rank tests between each two values of ``sweep.compare``.

    A pair is two cells that differ only in the compared key, both with a median; the test
    is over the differences of their median ATE RMSE, then Holm-corrected.
    """
    from scipy.stats import wilcoxon

    key = sweep.compare
    if key is None:
        return []
    others = [k for k in sweep.axes if k != key]
    by_rest: dict[str, dict[str, float]] = {}
    for cell in sweep.cells:
        median = medians.get(cell.key)
        if median is not None:
            rest = json.dumps([cell.values[k] for k in others])
            by_rest.setdefault(rest, {})[json.dumps(cell.values[key])] = median
    found: list[tuple[str, str, list[float], float | None]] = []
    for a, b in itertools.combinations([json.dumps(v) for v in sweep.axes[key]], 2):
        diffs = [m[b] - m[a] for m in by_rest.values() if a in m and b in m]
        p = None
        if diffs and any(d != 0 for d in diffs):
            p = float(wilcoxon(diffs).pvalue)
        found.append((a, b, diffs, p))
    tested = [p for *_, p in found if p is not None]
    adjusted = iter(holm(tested))
    out = []
    for a, b, diffs, p in found:
        p_holm = next(adjusted) if p is not None else None
        out.append(
            Comparison(
                a=_short(json.loads(a)),
                b=_short(json.loads(b)),
                pairs=len(diffs),
                median_difference=float(np.median(diffs)) if diffs else None,
                p=p,
                p_holm=p_holm,
                significant=p_holm is not None and p_holm < alpha,
            )
        )
    return out


# -- reports ----------------------------------------------------------------------------


def write_reports(sweep: Sweep, result: SweepResult) -> None:
    """``results.csv`` (one row per run), ``report.json``, ``report.md`` and the figures."""
    out = result.out_dir
    columns = [
        'cell',
        'repeat',
        *sweep.axes,
        'status',
        *NUMBERS,
        'slam_s',
        'attempts',
        'sequence',
        'error',
        'log',
    ]
    text = io.StringIO()
    writer = csv.DictWriter(text, columns, extrasaction='ignore', lineterminator='\n')
    writer.writeheader()
    for row in result.rows:
        writer.writerow({**row, **{k: _short(row.get(k)) for k in sweep.axes}})
    write_atomic(out / 'results.csv', text.getvalue())
    stats = {}
    for index, cell in enumerate(sweep.cells):
        mine = [r for r in result.rows if r['cell'] == cell.key and r.get('status') == 'ok']
        stats[cell.key] = cell_stats(
            [r['rmse'] for r in mine if r.get('rmse') is not None],
            [r.get('ok_fraction') for r in mine],
            runs=sum(1 for r in result.rows if r['cell'] == cell.key),
            seed=sweep.seed + index,
        )
    comparisons = compare(sweep, {k: s.median for k, s in stats.items()})
    figures = _figures(out, sweep, result.rows)
    report = {
        'sweep': sweep.name,
        'file': str(sweep.path),
        'thermbench': __version__,
        'repeats': sweep.repeats,
        'runs': len(result.rows),
        'skipped_finished': result.skipped,
        'retried_tasks': result.retried_tasks,
        'retries': result.retries,
        'wall_s': round(result.wall_s, 1),
        'cells': [{'key': c.key, 'values': c.values, **asdict(stats[c.key])} for c in sweep.cells],
        'compare': sweep.compare,
        'comparisons': [asdict(c) for c in comparisons],
        'figures': [str(f.relative_to(out)) for f in figures],
    }
    write_atomic(out / 'report.json', json.dumps(report, indent=2, default=str))
    write_atomic(out / 'report.md', _markdown(sweep, result, stats, comparisons, figures))


def _number(value: float | None, digits: int = 3) -> str:
    return '-' if value is None or not math.isfinite(value) else f'{value:.{digits}f}'


def _markdown(
    sweep: Sweep,
    result: SweepResult,
    stats: dict[str, CellStats],
    comparisons: list[Comparison],
    figures: list[Path],
) -> str:
    lines = [
        f'# Sweep {sweep.name}',
        '',
        f'Sweep file: `{sweep.path}`; thermbench {__version__}. {len(sweep.cells)} cells x '
        f'{sweep.repeats} repeats = {len(result.rows)} runs ({result.skipped} finished before '
        f'and kept); {result.retried_tasks} tasks retried ({result.retries} retries) after a '
        f'lost worker or an unexpected error; {_number(result.wall_s, 1)} s.',
        '',
        'ATE RMSE (m) per cell over its runs: median, interquartile range, min..max and a '
        f'percentile-bootstrap 95 % confidence interval of the median ({BOOTSTRAP} resamples, '
        f'seed {sweep.seed} + cell index). Failed runs (ORB-SLAM3 lost the sequence, or it '
        'could not be evaluated) are counted, not left out silently.',
        '',
        '| cell | runs | failed | median | IQR | min..max | 95 % CI | tracked |',
        '|---|---|---|---|---|---|---|---|',
    ]
    for cell in sweep.cells:
        s = stats[cell.key]
        lines.append(
            f'| {cell.label} | {s.runs} | {s.failed} | {_number(s.median)} | '
            f'{_number(s.q1)}..{_number(s.q3)} | {_number(s.min)}..{_number(s.max)} | '
            f'{_number(s.ci_low)}..{_number(s.ci_high)} | '
            f'{"-" if s.tracked_median is None else f"{s.tracked_median:.0%}"} |'
        )
    if sweep.compare is not None:
        lines += [
            '',
            f'## {sweep.compare}: paired differences',
            '',
            'Each pair: two cells that differ only in this key; the difference is of their '
            'median ATE RMSE (second minus first). Wilcoxon signed-rank test over the pairs, '
            'Holm-corrected over the comparisons; significant at 0.05 after correction.',
            '',
            '| first | second | pairs | median difference (m) | p | p (Holm) | verdict |',
            '|---|---|---|---|---|---|---|',
        ]
        for c in comparisons:
            verdict = 'significant' if c.significant else 'not significant (noise at this n)'
            if c.p is None:
                verdict = 'not tested (no non-zero paired difference)'
            lines.append(
                f'| {c.a} | {c.b} | {c.pairs} | {_number(c.median_difference)} | '
                f'{_number(c.p)} | {_number(c.p_holm)} | {verdict} |'
            )
    failed = [r for r in result.rows if r.get('status') != 'ok']
    if failed:
        lines += ['', '## Failed runs', '']
        lines += [
            f'- {r["cell"][:12]} r{r["repeat"]:02d}: {r["error"]} (log: {r["log"]})' for r in failed
        ]
    if figures:
        shown = [str(f.relative_to(result.out_dir)) for f in figures]
        lines += ['', '## Figures', '', figures_markdown(shown, 'each cell', f'Sweep {sweep.name}')]
    return '\n'.join(lines) + '\n'


def _figures(out: Path, sweep: Sweep, rows: list[dict[str, Any]]) -> list[Path]:
    """Box plots of ATE RMSE per cell and a bar chart of the tracked share per cell."""
    from matplotlib.figure import Figure  # no pyplot: no backend, no global state

    folder = out / 'figures'
    folder.mkdir(exist_ok=True)
    labels = [c.label for c in sweep.cells]
    ok = [[r for r in rows if r['cell'] == c.key and r.get('status') == 'ok'] for c in sweep.cells]
    paths = []
    width = 2.0 + 1.2 * len(labels)
    fig = Figure(figsize=(width, 4.5))
    ax = fig.add_subplot()
    ax.boxplot([[r['rmse'] for r in o if r.get('rmse') is not None] for o in ok])
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7, rotation=20, ha='right')
    ax.set_ylabel('ATE RMSE (m)')
    fig.tight_layout()
    paths.append(folder / 'ate_per_cell.png')
    fig.savefig(paths[-1], dpi=100)
    fig = Figure(figsize=(width, 4.5))
    ax = fig.add_subplot()
    shares = [
        float(np.median([r['ok_fraction'] for r in o if r.get('ok_fraction') is not None] or [0]))
        for o in ok
    ]
    ax.bar(range(1, len(labels) + 1), shares)
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7, rotation=20, ha='right')
    ax.set_ylim(0, 1)
    ax.set_ylabel('tracked share (median over runs)')
    fig.tight_layout()
    paths.append(folder / 'tracked_per_cell.png')
    fig.savefig(paths[-1], dpi=100)
    return paths


# -- clusters ---------------------------------------------------------------------------


def open_client(
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    slurm: dict[str, Any] | None = None,
) -> tuple[Any, Any]:
    """A Dask client: on ``scheduler``, on SLURM (``slurm``: ``[cluster]``), else local.

    On SLURM, dask-jobqueue submits jobs of ``cores`` single-threaded workers each and
    scales between ``adapt_min`` and ``adapt_max`` jobs (default 1 to 1).

    The local cluster has ``workers`` single-threaded worker processes (default: one per
    core) and lets the scheduler give up on a task at its first lost worker, so that the
    client's own retries (counted in the report) are the only ones.

    An existing scheduler keeps its own ``allowed-failures`` (Dask's default: 3), so a
    worker lost there may be retried by the scheduler before the client sees it.

    Returns:
        (client, cluster); the cluster is None on an existing scheduler.

    Raises:
        InputError: ``distributed`` is not installed, or the scheduler cannot be reached.

    """
    # Dask's INFO lines (every worker's start and stop) drown the sweep's own; the workers
    # inherit the setting through the environment.
    os.environ.setdefault('DASK_LOGGING__DISTRIBUTED', 'warning')
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        msg = "thermbench sweep needs Dask distributed: pip install 'thermbench[sweep]'"
        raise InputError(msg) from None
    if scheduler:
        try:
            return Client(scheduler, timeout='10s'), None  # type: ignore[no-untyped-call]
        except (OSError, TimeoutError) as err:
            msg = f'--scheduler {scheduler}: cannot connect ({err}); is the scheduler running?'
            raise InputError(msg) from None
    if slurm is not None:
        return _slurm(slurm)
    # The dashboard needs bokeh; a free port, since several sweeps may share a machine.
    dashboard = '127.0.0.1:0' if importlib.util.find_spec('bokeh') else None
    with dask.config.set({'distributed.scheduler.allowed-failures': 0}):
        cluster = LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=workers or os.cpu_count() or 1,
            threads_per_worker=1,
            processes=True,
            host='127.0.0.1',
            dashboard_address=dashboard,
            worker_dashboard_address=None,
        )
    return Client(cluster), cluster  # type: ignore[no-untyped-call]


def _slurm(table: dict[str, Any]) -> tuple[Any, Any]:
    try:
        from dask_jobqueue import SLURMCluster
        from distributed import Client
    except ImportError:
        msg = "--cluster slurm needs dask-jobqueue: pip install 'thermbench[sweep,slurm]'"
        raise InputError(msg) from None
    cores = int(table.get('cores', 1))
    options = {k: table[k] for k in ('queue', 'account', 'memory', 'walltime') if k in table}
    options.setdefault('memory', f'{2 * cores}GB')
    cluster = SLURMCluster(cores=cores, processes=cores, **options)
    cluster.adapt(
        minimum_jobs=int(table.get('adapt_min', 1)), maximum_jobs=int(table.get('adapt_max', 1))
    )
    return Client(cluster), cluster  # type: ignore[no-untyped-call]
