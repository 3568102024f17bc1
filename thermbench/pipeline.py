"""Declarative experiments: a ``pipelines/*.toml`` file to a run directory with a report.

The whole job, in one screen (``run_pipeline``)::

    bag (recorded, or simulated from [input.simulate])
      -> convert            (reused when bag and [convert] did not change)
      -> run-slam x runs    ([slam])
      -> ate per run        ([evaluate]), median and spread
      -> report.json, report.md, figures

Every table and key is checked against ``SCHEMA`` with a message naming the file, the
line and the key; paths are relative to the pipeline file. Stages write into
``OUT/<pipeline name>/``: ``sequence/`` (with ``stage.json``, the hash of what made it),
``runs/``, ``figures/``, ``report.*`` and ``pipeline.json`` (the resolved pipeline). A
stage that fails leaves the earlier stages' output, so a rerun resumes from there.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
import shutil
import time
import tomllib
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from thermbench import __version__
from thermbench.convert import ConvertOptions, convert_bag
from thermbench.errors import InputError, ThermbenchError
from thermbench.evaluation.depth import depth_metrics, load_pair
from thermbench.evaluation.plots import write_figures
from thermbench.evaluation.trajectory import AteResult, SessionAte, ate_session, read_tum
from thermbench.sim import SimOptions, simulate
from thermbench.slam.run import run_slam

log = logging.getLogger(__name__)

_CONVERT_KEYS = {f.name: f.type for f in fields(ConvertOptions)}

#: Every table, its keys and their types (``str`` paths are resolved against the file).
SCHEMA: dict[str, dict[str, tuple[type, ...]]] = {
    'pipeline': {'name': (str,), 'description': (str,)},
    'input': {'bag': (str,)},
    'input.simulate': {
        'scenario': (str,),
        'duration': (int, float),
        'resolution': (str,),
        'rgb_resolution': (str,),
        'seed': (int,),
        'format': (str,),
    },
    'convert': {
        'image': (str,),
        'thermal_topic': (str,),
        'rgb_topic': (str,),
        'depth_topic': (str,),
        'gt_topic': (str,),
        'gt_frame': (str,),
        'stamp': (str,),
        'start_s': (int, float),
        'end_s': (int, float),
        'every': (int,),
        'max_dt': (int, float),
        'refine': (str,),
        'colormap': (str,),
        'depth': (str,),
        'model': (str,),
        'refine_model': (str,),
        'model_provider': (str,),
        'model_threads': (int,),
        'model_reset_gap_s': (int, float),
        'depth_factor': (int, float),
        'intrinsics': (str,),
        'extrinsics': (str,),
        'keep_raw': (bool,),
        'workers': (int,),
    },
    'slam': {
        'backend': (str,),
        'mode': (str,),
        'runs': (int,),
        'jobs': (int,),
        'set': (list,),
        'settings': (str,),
        'vocab': (str,),
        'timeout': (int, float),
        'orbslam3_bin': (str,),
    },
    'evaluate': {
        'align': (str,),
        'max_dt': (int, float),
        'delta': (int, float),
        'delta_unit': (str,),
    },
    'regress': {},  # metric -> { better, tolerance, relative }, checked in regress.py
    'suite': {'pipelines': (list,)},  # a file that stands for the pipeline files it lists
}
_PATH_KEYS = {
    ('input', 'bag'),
    ('convert', 'intrinsics'),
    ('convert', 'extrinsics'),
    ('slam', 'settings'),
    ('slam', 'vocab'),
    ('slam', 'orbslam3_bin'),
}


@dataclass
class Pipeline:
    """A parsed, checked pipeline file.

    Attributes:
        path: The TOML file.
        name: ``[pipeline] name`` (default: the file's stem).
        tables: The checked tables, paths made absolute.

    """

    path: Path
    name: str
    tables: dict[str, dict[str, Any]] = field(default_factory=dict)

    def table(self, name: str) -> dict[str, Any]:
        """A table's keys (empty when the file has none)."""
        return dict(self.tables.get(name, {}))


def _line_of(text: str, key: str) -> int:
    for number, line in enumerate(text.splitlines(), start=1):
        if re.match(rf'\s*{re.escape(key)}\s*=', line):
            return number
    return 1


def load_pipeline(path: Path, overrides: list[str] | None = None) -> Pipeline:
    """Parse and check a pipeline file; ``overrides`` are ``table.key=value`` (TOML values).

    Raises:
        InputError: Missing file, bad TOML, an unknown table or key, or a wrong type; the
            message names the file, the line and the key.

    """
    if not path.is_file():
        msg = f'pipeline {path} does not exist'
        raise InputError(msg)
    text = path.read_text(encoding='utf-8')
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        msg = f'{path}: not valid TOML ({err})'
        raise InputError(msg) from None
    for item in overrides or []:
        _apply_override(data, item)
    tables: dict[str, dict[str, Any]] = {}
    for top, value in data.items():
        if not isinstance(value, dict):
            msg = f'{path}:{_line_of(text, top)}: {top!r} must be a table like [{top}]'
            raise InputError(msg)
        # [regress] holds one inline table per metric, not sub-tables.
        split = top != 'regress'
        nested = {f'{top}.{k}': v for k, v in value.items() if split and isinstance(v, dict)}
        flat = {k: v for k, v in value.items() if not (split and isinstance(v, dict))}
        for name, keys in ((top, flat), *nested.items()):
            if name not in SCHEMA:
                known = ', '.join(f'[{t}]' for t in SCHEMA)
                line = _line_of(text, name.split('.')[-1])
                msg = f'{path}:{line}: unknown table [{name}]; tables: {known}'
                raise InputError(msg)
            if name != 'regress':
                _check_keys(path, text, name, keys)
            tables[name] = keys
    for table, key in _PATH_KEYS:
        if key in tables.get(table, {}):
            tables[table][key] = str((path.parent / tables[table][key]).resolve())
    name = str(tables.get('pipeline', {}).get('name', path.stem))
    if 'suite' in tables:
        listed = tables['suite'].get('pipelines')
        if not listed or not all(isinstance(p, str) for p in listed):
            msg = f'{path}: [suite] pipelines must be a list of pipeline file names'
            raise InputError(msg)
        return Pipeline(path=path, name=name, tables=tables)
    if 'bag' not in tables.get('input', {}) and 'input.simulate' not in tables:
        msg = f'{path}: [input] needs bag = "FILE" or an [input.simulate] table'
        raise InputError(msg)
    return Pipeline(path=path, name=name, tables=tables)


def is_suite(path: Path) -> bool:
    """Whether a pipeline file is a suite (``[suite] pipelines = [...]``)."""
    try:
        return 'suite' in tomllib.loads(path.read_text(encoding='utf-8'))
    except (OSError, tomllib.TOMLDecodeError):
        return False  # load_pipeline says what is wrong with it


def expand(paths: list[Path]) -> list[Path]:
    """Pipeline files, with each suite file replaced by the files it lists.

    Raises:
        InputError: A missing or malformed file, or a suite entry that is not a list of
            file names.

    """
    out: list[Path] = []
    for path in paths:
        pipe = load_pipeline(path)
        if 'suite' not in pipe.tables:
            out.append(path)
            continue
        out.extend(expand([path.parent / p for p in pipe.tables['suite']['pipelines']]))
    return out


def _check_keys(path: Path, text: str, table: str, keys: dict[str, Any]) -> None:
    allowed = SCHEMA[table]
    for key, value in keys.items():
        where = f'{path}:{_line_of(text, key)}'
        if key not in allowed:
            msg = f'{where}: unknown key {key!r} in [{table}]; known: {", ".join(sorted(allowed))}'
            raise InputError(msg)
        kinds = allowed[key]
        if (isinstance(value, bool) and bool not in kinds) or not isinstance(value, kinds):
            names = ' or '.join(k.__name__ for k in kinds)
            msg = f'{where}: [{table}] {key} must be {names}, got {value!r}'
            raise InputError(msg)


def _apply_override(data: dict[str, Any], item: str) -> None:
    key, sep, raw = item.partition('=')
    if not sep or '.' not in key:
        msg = f'--set {item!r}: expected TABLE.KEY=VALUE, e.g. slam.runs=5'
        raise InputError(msg)
    *tables, leaf = key.strip().split('.')
    try:
        value = tomllib.loads(f'v = {raw.strip()}')['v']
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word: a string
    node = data
    for t in tables:
        node = node.setdefault(t, {})
        if not isinstance(node, dict):
            msg = f'--set {item!r}: {t} is not a table'
            raise InputError(msg)
    node[leaf] = value


# -- the job ----------------------------------------------------------------------------


@dataclass
class PipelineResult:
    """Where a pipeline run left its results and what they were."""

    out_dir: Path
    metrics: dict[str, float | None]
    report_md: Path
    reused_sequence: bool
    stage_s: dict[str, float]
    ate: SessionAte | None = None
    groundtruth: Path | None = None


def _hash(*parts: object) -> str:
    """SHA-256 of values (as JSON) and of files or folders (their contents, streamed)."""
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, Path):
            files = sorted(f for f in part.rglob('*') if f.is_file()) if part.is_dir() else [part]
            for f in files:
                h.update(f.name.encode())
                with f.open('rb') as stream:
                    # Chunked: a recorded bag can be many gigabytes.
                    while chunk := stream.read(1 << 20):
                        h.update(chunk)
        else:
            h.update(json.dumps(part, sort_keys=True, default=str).encode())
    return h.hexdigest()


def _bag(pipe: Pipeline, out: Path) -> Path:
    inp = pipe.table('input')
    if 'bag' in inp:
        return Path(inp['bag'])
    sim = pipe.table('input.simulate')
    from thermbench.cli.simulate import parse_resolution  # the same WxH rules as the CLI

    fmt = str(sim.get('format', 'mcap'))
    bag = out / ('input.bag' if fmt == 'ros1' else 'input.mcap' if fmt == 'mcap' else 'input')
    options = SimOptions(
        scenario=str(sim.get('scenario', 'bright_line')),
        duration_s=float(sim['duration']) if 'duration' in sim else None,
        thermal_size=parse_resolution(
            str(sim.get('resolution', '320x256')), flag='[input.simulate] resolution'
        ),
        color_size=(
            parse_resolution(str(sim['rgb_resolution']), flag='[input.simulate] rgb_resolution')
            if 'rgb_resolution' in sim
            else None
        ),
        seed=int(sim.get('seed', 0)),
    )
    stamp = _hash('simulate', asdict(options), fmt, __version__)
    marker = out / 'input.json'
    if bag.exists() and marker.is_file() and json.loads(marker.read_text()).get('hash') == stamp:
        return bag
    simulate(bag, options, fmt=fmt, force=True)  # type: ignore[arg-type]
    marker.write_text(json.dumps({'hash': stamp}))
    return bag


def run_pipeline(
    path: Path, *, overrides: list[str] | None = None, out_root: Path = Path('out')
) -> PipelineResult:
    """Run a pipeline file end to end; see the module docstring.

    Raises:
        InputError: A bad pipeline, bag, option or file.
        ThermbenchError: A stage failed at run time (the message names the stage).

    """
    pipe = load_pipeline(path, overrides)
    out = out_root / pipe.name
    out.mkdir(parents=True, exist_ok=True)
    (out / 'pipeline.json').write_text(
        json.dumps(
            {
                'file': str(path),
                'name': pipe.name,
                'tables': pipe.tables,
                'thermbench': __version__,
            },
            indent=2,
        )
    )
    stages: dict[str, float] = {}

    def stage(name: str) -> _Stage:
        return _Stage(name, stages)

    with stage('input'):
        bag = _bag(pipe, out)
    conv = pipe.table('convert')
    for key in ('intrinsics', 'extrinsics'):
        if key in conv:
            conv[key] = Path(conv[key])
    options = ConvertOptions(**conv)
    seq = out / 'sequence'
    fingerprint = _hash('convert', bag, asdict(options), __version__)
    marker = seq / 'stage.json'
    reused = marker.is_file() and json.loads(marker.read_text()).get('hash') == fingerprint
    with stage('convert'):
        if not reused:
            convert_bag(bag, seq, options, force=True)
            marker.write_text(json.dumps({'hash': fingerprint, 'bag': str(bag)}))
    slam = pipe.table('slam')
    with stage('slam'):
        session = run_slam(
            seq,
            backend=slam.get('backend', 'embedded'),
            out_root=out / 'runs',
            settings=Path(slam['settings']) if 'settings' in slam else None,
            overrides=[str(s) for s in slam.get('set', [])],
            vocabulary=Path(slam['vocab']) if 'vocab' in slam else None,
            mode=slam.get('mode', 'rgbd'),
            runs=int(slam.get('runs', 3)),
            jobs=int(slam.get('jobs', 2)),
            timeout_s=float(slam.get('timeout', 600)),
            orbslam3_bin=Path(slam['orbslam3_bin']) if 'orbslam3_bin' in slam else None,
        )
    ev = pipe.table('evaluate')
    with stage('evaluate'):
        result = ate_session(
            groundtruth=seq / 'groundtruth.txt',
            session=session.session_dir,
            align=ev.get('align', 'se3'),
            max_dt=float(ev.get('max_dt', 0.02)),
            delta=float(ev.get('delta', 1.0)),
            delta_unit=ev.get('delta_unit', 'm'),
        )
        metrics: dict[str, float | None] = {
            f'{k}_median': v.median for k, v in result.summary.items()
        }
        metrics.update({f'{k}_max': v.max for k, v in result.summary.items()})
        metrics['runs_failed'] = float(len(result.failed))
        figures = out / 'figures'
        if figures.exists():
            shutil.rmtree(figures)
        figures.mkdir()
        figure_files = write_figures(figures, read_tum(seq / 'groundtruth.txt'), result.runs)
    if (seq / 'depth_gt').is_dir():
        with stage('depth'):
            metrics.update(_depth_metrics(seq, float(conv.get('depth_factor', 5000.0))))
    report_md = _write_report(out, pipe, metrics, figure_files, reused, stages)
    return PipelineResult(
        out_dir=out,
        metrics=metrics,
        report_md=report_md,
        reused_sequence=reused,
        stage_s=stages,
        ate=result,
        groundtruth=seq / 'groundtruth.txt',
    )


@dataclass
class SuiteResult:
    """A suite run: each member pipeline's result and the comparison report."""

    out_dir: Path
    members: list[PipelineResult]
    report_md: Path


def run_suite(
    path: Path, *, overrides: list[str] | None = None, out_root: Path = Path('out')
) -> SuiteResult:
    """Run every pipeline a suite file lists and write a report comparing them.

    The comparison (``OUT/<suite>/report.md``) has one column per pipeline and figures with
    each pipeline's median run (by RMSE) against the first pipeline's ground truth, all
    aligned as their pipelines say. The paper's bright scenario, RGB-D against thermal, is
    ``pipelines/compare_bright.toml``.

    Raises:
        InputError: A bad suite or member pipeline.
        ThermbenchError: A member failed (the message names it and the stage).

    """
    suite = load_pipeline(path, overrides)
    if 'suite' not in suite.tables:
        msg = f'{path}: not a suite (no [suite] pipelines = [...])'
        raise InputError(msg)
    members: list[PipelineResult] = []
    for member in expand([path]):
        try:
            members.append(run_pipeline(member, overrides=overrides, out_root=out_root))
        except ThermbenchError as err:
            err.args = (f'{member.name}: {err}',)
            raise
    out = out_root / suite.name
    out.mkdir(parents=True, exist_ok=True)
    report_md = _write_comparison(out, suite, members)
    return SuiteResult(out_dir=out, members=members, report_md=report_md)


def _median_run(result: SessionAte) -> AteResult:
    ranked = sorted(result.runs, key=lambda r: r.translation.rmse)
    return ranked[(len(ranked) - 1) // 2]


def _write_comparison(out: Path, suite: Pipeline, members: list[PipelineResult]) -> Path:
    names = [m.out_dir.name for m in members]
    figures: list[Path] = []
    shown = [(m, m.ate) for m in members if m.ate is not None and m.ate.runs]
    if shown and shown[0][0].groundtruth is not None:
        folder = out / 'figures'
        if folder.exists():
            shutil.rmtree(folder)
        figures = write_figures(
            folder,
            read_tum(shown[0][0].groundtruth),
            [_median_run(ate) for _, ate in shown],
            labels=[m.out_dir.name for m, _ in shown],
        )
    (out / 'report.json').write_text(
        json.dumps(
            {
                'suite': suite.name,
                'pipelines': {m.out_dir.name: m.metrics for m in members},
                'reports': {m.out_dir.name: str(m.report_md) for m in members},
                'figures': [str(f.relative_to(out)) for f in figures],
            },
            indent=2,
        )
    )
    head = '| metric (median over runs) | ' + ' | '.join(names) + ' |'
    rule = '|---|' + '---|' * len(names)
    rows = [
        f'| {label} | ' + ' | '.join(_fmt(m.metrics.get(key)) for m in members) + ' |'
        for key, label in _rows(*(m.metrics for m in members))
    ]
    links = '\n'.join(
        f'- {m.out_dir.name}: [{m.report_md.relative_to(out.parent)}]'
        f'(../{m.report_md.relative_to(out.parent)})'
        for m in members
    )
    pictures = '\n'.join(f'![{f.stem}]({f.relative_to(out)})' for f in figures)
    md = (
        f'# {suite.name}\n\n{suite.table("pipeline").get("description", "")}\n\n'
        f'Suite: `{suite.path}`; thermbench {__version__}. Figures: the median run of each '
        f'pipeline; ground truth of {names[0]}.\n\n'
        f'{head}\n{rule}\n' + '\n'.join(rows) + f'\n\nPer-pipeline reports:\n{links}\n\n'
        f'{pictures}\n'
    )
    path = out / 'report.md'
    path.write_text(md)
    return path


def _depth_metrics(seq: Path, factor: float) -> dict[str, float | None]:
    """Predicted depth (``depth/``) against the sensor's (``depth_gt/``), as depth-eval."""
    pred, gt, _ = load_pair(seq, seq, factor=factor)
    m = depth_metrics(pred=pred, gt=gt)
    return {
        'depth_abs_rel': m.abs_rel,
        'depth_rmse': m.rmse,
        'depth_a1': m.a1,
        'depth_a2': m.a2,
        'depth_a3': m.a3,
        'depth_temporal': m.temporal,
    }


class _Stage:
    """Times a stage and names it in the error when it fails."""

    def __init__(self, name: str, times: dict[str, float]) -> None:
        self.name, self.times = name, times

    def __enter__(self) -> None:
        self.start = time.perf_counter()

    def __exit__(self, exc_type: object, exc: BaseException | None, tb: object) -> None:
        self.times[self.name] = time.perf_counter() - self.start
        if isinstance(exc, ThermbenchError) and not str(exc).startswith('stage '):
            exc.args = (f'stage {self.name} failed: {exc}',)


def _write_report(  # noqa: PLR0917 - private, one caller
    out: Path,
    pipe: Pipeline,
    metrics: dict[str, float | None],
    figures: list[Path],
    reused: bool,
    stages: dict[str, float],
) -> Path:
    (out / 'report.json').write_text(
        json.dumps(
            {
                'pipeline': pipe.name,
                'metrics': metrics,
                'stages_s': stages,
                'reused_sequence': reused,
                'figures': [str(f.relative_to(out)) for f in figures],
            },
            indent=2,
        )
    )
    rows = '\n'.join(f'| {label} | {_fmt(metrics.get(key))} |' for key, label in _rows(metrics))
    pictures = '\n'.join(f'![{f.stem}]({f.relative_to(out)})' for f in figures)
    md = (
        f'# {pipe.name}\n\n{pipe.table("pipeline").get("description", "")}\n\n'
        f'Pipeline: `{pipe.path}`; thermbench {__version__}; sequence '
        f'{"reused" if reused else "converted"}.\n\n'
        f'| metric (median over runs) | value |\n|---|---|\n{rows}\n\n'
        f'Stage times: {", ".join(f"{k} {v:.1f} s" for k, v in stages.items())}.\n\n'
        f'{pictures}\n'
    )
    path = out / 'report.md'
    path.write_text(md)
    return path


_AXIS_ROWS = [
    ('rmse_x_median', 'X RMSE'),
    ('rmse_y_median', 'Y RMSE'),
    ('rmse_z_median', 'Z RMSE'),
    ('rmse_median', 'Euclidean RMSE'),
    ('mean_median', 'Euclidean mean'),
    ('max_median', 'Euclidean max'),
    ('rot_rmse_deg_median', 'rotation RMSE (deg)'),
    ('coverage_median', 'coverage'),
    ('ok_fraction_median', 'frames tracked OK'),
]
_DEPTH_ROWS = [
    ('depth_abs_rel', 'predicted depth AbsRel'),
    ('depth_rmse', 'predicted depth RMSE (m)'),
    ('depth_a1', 'predicted depth a1'),
]


def _rows(*metrics: dict[str, float | None]) -> list[tuple[str, str]]:
    """The report's metric rows: the depth ones only where depth was predicted."""
    depth = any(m.get('depth_abs_rel') is not None for m in metrics)
    return _AXIS_ROWS + (_DEPTH_ROWS if depth else [])


def _fmt(value: float | None) -> str:
    return '-' if value is None else f'{value:.4f}'
