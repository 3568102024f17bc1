"""Declarative experiments: a ``pipelines/*.toml`` file to a run directory with a report.

The whole job, in one screen (``run_pipeline``)::

    bag (recorded, or simulated from [input.simulate])
      -> convert            (reused when bag and [convert] did not change)
      -> run-slam x runs    ([slam])
      -> ate per run        ([evaluate]), median and spread
      -> report.json, report.md, figures

Every table and key is checked against ``SCHEMA`` with a message naming the file, the
line and the key; paths are relative to the pipeline file. ``prepare`` then checks every
stage's options, that the files the pipeline reads exist and which metrics it produces
(``Plan``), so that a bad value is one line before any stage runs and nothing is written.
Stages write into ``OUT/<pipeline name>/``: ``sequence/`` (with ``stage.json``, the hash of
what made it), ``runs/``, ``figures/``, ``report.*`` and ``pipeline.json`` (the resolved
pipeline). A stage that fails leaves the earlier stages' output, so a rerun resumes from
there. ``OUT`` may not be, hold or lie inside anything the pipeline reads, and a simulated
input is only ever written over when this pipeline wrote it.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import platform
import re
import shutil
import time
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from thermbench import __version__
from thermbench.convert import MODEL, ConvertOptions, _check_options, convert_bag
from thermbench.errors import InputError, ThermbenchError, prefixed
from thermbench.evaluation.choices import EvaluateOptions
from thermbench.evaluation.depth import depth_pairs, evaluate_depth
from thermbench.evaluation.plots import write_figures
from thermbench.evaluation.report import (
    PipelineReport,
    figure_title,
    pipeline_json,
    pipeline_markdown,
    slam_name,
    suite_json,
    suite_markdown,
)
from thermbench.evaluation.trajectory import AteResult, SessionAte, ate_session, read_tum
from thermbench.groundtruth import IDENTITY as GT_IDENTITY
from thermbench.io.options import arguments, check_fields, fill_tables, from_table, schema, specs
from thermbench.io.paths import check_output_apart, refuse_existing, write_atomic
from thermbench.progress import status
from thermbench.sim import SCENARIOS, SimOptions, simulate
from thermbench.slam.options import SlamOptions
from thermbench.slam.run import run_slam
from thermbench.thermal.refine import parse_refiner

log = logging.getLogger(__name__)
T = TypeVar('T')


#: The tables that are a stage's options: each key a field (``thermbench.io.options``).
STAGES: dict[str, type] = {
    'convert': ConvertOptions,  # its fields: the flags of thermbench convert bag
    'slam': SlamOptions,  # the arguments of run_slam, the flags of thermbench run-slam
    'evaluate': EvaluateOptions,  # the arguments of ate_session, flags of thermbench ate
}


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
    **{table: schema(options) for table, options in STAGES.items()},
    'regress': {},  # metric -> { better, tolerance, relative }, checked in regress.py
    'suite': {'pipelines': (list,)},  # a file that stands for the pipeline files it lists
}
_PATH_KEYS = {
    ('input', 'bag'),
    *((table, s.key) for table, stage in STAGES.items() for s in specs(stage) if s.kind is Path),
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


def load_pipeline(
    path: Path, overrides: list[str] | None = None, *, extra: tuple[str, ...] = ()
) -> Pipeline:
    """Parse and check a pipeline file; ``overrides`` are ``table.key=value`` (TOML values).

    Top-level tables named in ``extra`` (a sweep's ``[sweep]``) are left out, unchecked:
    they are the caller's to check.

    Raises:
        InputError: Missing file, bad TOML, an unknown table or key, or a wrong type; the
            message names the file, the line and the key. A sweep file (``[sweep]`` not
            in ``extra``) is one line saying which commands take it.

    """
    text = _read_text(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        msg = f'{path}: not valid TOML ({err})'
        raise InputError(msg) from None
    if 'sweep' in data and 'sweep' not in extra:
        msg = (
            f'{path} is a sweep file ([sweep] table), not a pipeline: run it with thermbench '
            f'sweep {path}, or check it against a baseline with thermbench regress {path} '
            '--baseline FILE'
        )
        raise InputError(msg)
    for item in overrides or []:
        _apply_override(data, item)
    tables: dict[str, dict[str, Any]] = {}
    for top, value in data.items():
        if top in extra:
            continue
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
                check_keys(path, text, name, keys)
            tables[name] = keys
    for table, key in _PATH_KEYS:
        if key in tables.get(table, {}):
            tables[table][key] = str((path.parent / tables[table][key]).resolve())
    # gt_extrinsics is a file as the path keys are, unless it says the camera is the body.
    convert = tables.get('convert', {})
    if convert.get('gt_extrinsics', GT_IDENTITY) != GT_IDENTITY:
        convert['gt_extrinsics'] = str((path.parent / convert['gt_extrinsics']).resolve())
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


def _read_text(path: Path) -> str:
    if not path.is_file():
        msg = f'pipeline {path} does not exist'
        raise InputError(msg)
    try:
        return path.read_bytes().decode('utf-8')
    except UnicodeDecodeError as err:
        msg = f'{path}: not UTF-8 text (byte {err.start}); a pipeline file is TOML, saved as UTF-8'
        raise InputError(msg) from None
    except OSError as err:
        msg = f'pipeline {path} cannot be read: {err.strerror or err}'
        raise InputError(msg) from None


def is_suite(path: Path) -> bool:
    """Whether a pipeline file is a suite (``[suite] pipelines = [...]``)."""
    try:
        return 'suite' in tomllib.loads(_read_text(path))
    except (InputError, tomllib.TOMLDecodeError):
        return False  # load_pipeline says what is wrong with it


def is_sweep(path: Path) -> bool:
    """Whether a pipeline file is a sweep file (a ``[sweep]`` table, ``thermbench.sweep``)."""
    try:
        return 'sweep' in tomllib.loads(_read_text(path))
    except (InputError, tomllib.TOMLDecodeError):
        return False  # load_pipeline says what is wrong with it


def expand(paths: list[Path]) -> list[Path]:
    """Pipeline files, with each suite file replaced by the files it lists.

    Raises:
        InputError: A missing or malformed file, a suite entry that is not a list of file
            names, or a suite that lists itself (directly or through another suite).

    """
    return _expand(paths, ())


def _expand(paths: list[Path], within: tuple[Path, ...]) -> list[Path]:
    out: list[Path] = []
    for path in paths:
        real = Path(os.path.realpath(path))
        if real in within:
            chain = ' -> '.join(p.name for p in (*within[within.index(real) :], real))
            msg = f'{path}: a suite that includes itself ({chain}) would never end'
            raise InputError(msg)
        pipe = load_pipeline(path)
        if 'suite' not in pipe.tables:
            out.append(path)
            continue
        listed = [path.parent / p for p in pipe.tables['suite']['pipelines']]
        out.extend(_expand(listed, (*within, real)))
    return out


def check_keys(
    path: Path,
    text: str,
    table: str,
    keys: dict[str, Any],
    allowed: dict[str, tuple[type, ...]] | None = None,
) -> None:
    """Check a table's keys and their types (``allowed``; default: ``SCHEMA[table]``).

    Raises:
        InputError: An unknown key (the known ones listed) or a value of the wrong type
            (``true``/``false`` only where ``bool`` is allowed); one line naming the file
            and the key's line.

    """
    allowed = SCHEMA[table] if allowed is None else allowed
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
    report: PipelineReport | None = None


def content_hash(*parts: object) -> str:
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


#: The per-run ATE numbers (``AteResult.summary``) a pipeline reports, each as
#: ``<number>_median`` and ``<number>_max`` over its runs.
ATE_NUMBERS = (
    'maps',
    'map_share',
    'merged',
    'matched',
    'coverage',
    'longest_gap_s',
    'ok_fraction',
    'rmse_x',
    'rmse_y',
    'rmse_z',
    'rmse',
    'mean',
    'median',
    'max',
    'rot_rmse_deg',
    'rpe_rmse',
    'scale',
)
#: Predicted depth against the sensor's, reported when ``[convert] depth = "model"``.
DEPTH_METRICS = (
    'depth_abs_rel',
    'depth_rmse',
    'depth_a1',
    'depth_a2',
    'depth_a3',
    'depth_temporal',
)
#: The bag [input.simulate] writes into ``OUT/<name>/``, by format.
_SIMULATED = {'ros1': 'input.bag', 'mcap': 'input.mcap', 'ros2': 'input'}


@dataclass(frozen=True)
class Plan:
    """A pipeline whose every stage was checked before any of them runs.

    Attributes:
        pipe: The pipeline file.
        bag: The recorded bag (``[input] bag``); None when the input is simulated.
        simulation: ``[input.simulate]`` as options and a bag format; None for a recording.
        convert: ``[convert]``.
        slam: ``[slam]``.
        evaluate: ``[evaluate]``.
        metrics: Every metric the pipeline reports, the names ``[regress]`` may guard.
        inputs: Every file it reads, which its output may not be, hold or lie inside.

    """

    pipe: Pipeline
    bag: Path | None
    simulation: tuple[SimOptions, str] | None
    convert: ConvertOptions
    slam: SlamOptions
    evaluate: EvaluateOptions
    metrics: frozenset[str]
    inputs: tuple[Path, ...]


def prepare(path: Path, overrides: list[str] | None = None, *, extra: tuple[str, ...] = ()) -> Plan:
    """Load a pipeline file and check every stage's options and input files.

    Nothing is read beyond the files' existence and nothing is written: a bad value is
    found here, not after the stages before it ran.

    Raises:
        InputError: A bad pipeline file (see ``load_pipeline``), a suite, a missing input
            file or a bad option value; the message names the file and the table.

    """
    pipe = load_pipeline(path, overrides, extra=extra)
    if 'suite' in pipe.tables:
        msg = f'{path} is a suite ([suite] pipelines); run its pipelines one by one'
        raise InputError(msg)
    bag, simulation = _check_input(pipe)
    convert = _check_convert(pipe)
    slam = _check_slam(pipe, convert)
    evaluate = _check_table(pipe, 'evaluate', EvaluateOptions)
    metrics = {f'{n}_{s}' for n in ATE_NUMBERS for s in ('median', 'max')} | {'runs_failed'}
    if convert.depth == MODEL:
        metrics |= set(DEPTH_METRICS)
    read = sorted(
        Path(v)
        for t, k in _PATH_KEYS - {('input', 'bag')}
        if (v := pipe.tables.get(t, {}).get(k)) is not None
    )
    return Plan(
        pipe=pipe,
        bag=bag,
        simulation=simulation,
        convert=convert,
        slam=slam,
        evaluate=evaluate,
        metrics=frozenset(metrics),
        inputs=(*([bag] if bag else []), pipe.path, *read),
    )


def _bad(pipe: Pipeline, table: str, what: str) -> InputError:
    return InputError(f'{pipe.path}: [{table}] {what}')


def _positive(value: float) -> bool:
    return math.isfinite(value) and value > 0


def _check_input(pipe: Pipeline) -> tuple[Path | None, tuple[SimOptions, str] | None]:
    inp, sim = pipe.table('input'), pipe.table('input.simulate')
    if 'bag' in inp:
        if sim:
            raise _bad(pipe, 'input', 'has both bag and [input.simulate]; keep one of them')
        bag = Path(inp['bag'])
        if not bag.exists():
            raise _bad(pipe, 'input', f'bag {bag} does not exist')
        return bag, None
    from thermbench.geometry import parse_resolution  # the same WxH rules as the CLI

    scenario = str(sim.get('scenario', 'bright_line'))
    if scenario not in SCENARIOS:
        raise _bad(pipe, 'input.simulate', f'scenario {scenario!r}: one of {", ".join(SCENARIOS)}')
    fmt = str(sim.get('format', 'mcap'))
    if fmt not in _SIMULATED:
        raise _bad(pipe, 'input.simulate', f'format {fmt!r}: one of {", ".join(_SIMULATED)}')
    if 'duration' in sim and not _positive(float(sim['duration'])):
        raise _bad(pipe, 'input.simulate', f'duration must be positive, got {sim["duration"]}')
    try:
        thermal = parse_resolution(str(sim.get('resolution', '320x256')), flag='resolution')
        color = (
            parse_resolution(str(sim['rgb_resolution']), flag='rgb_resolution')
            if 'rgb_resolution' in sim
            else None
        )
    except InputError as err:
        raise _bad(pipe, 'input.simulate', str(err)) from None
    options = SimOptions(
        scenario=scenario,
        duration_s=float(sim['duration']) if 'duration' in sim else None,
        thermal_size=thermal,
        color_size=color,
        seed=int(sim.get('seed', 0)),
    )
    return None, (options, fmt)


def _check_convert(pipe: Pipeline) -> ConvertOptions:
    from thermbench.depth.registry import resolve_model

    conv: dict[str, Any] = pipe.table('convert')
    for key in (s.name for s in specs(ConvertOptions) if s.kind is Path):
        if key in conv:
            conv[key] = Path(conv[key])
            if not conv[key].is_file():
                raise _bad(pipe, 'convert', f'{key} {conv[key]} does not exist')
    gt_link = conv.get('gt_extrinsics', GT_IDENTITY)
    if gt_link != GT_IDENTITY and not Path(gt_link).is_file():
        raise _bad(pipe, 'convert', f'gt_extrinsics {gt_link} does not exist')
    options = ConvertOptions(**conv)
    head, _, after = options.refine.partition('+')
    try:
        _check_options(options)  # convert's own rules, in the words of its flags
        if head != MODEL:
            parse_refiner(options.refine)
        elif after:
            parse_refiner(after)
        if options.depth == MODEL:
            resolve_model(options.model)
        if head == MODEL:
            resolve_model(options.model if options.refine_model is None else options.refine_model)
    except InputError as err:
        raise _bad(pipe, 'convert', str(err)) from None
    return options


def _check_slam(pipe: Pipeline, convert: ConvertOptions) -> SlamOptions:
    from thermbench.slam.binary import resolve_executable
    from thermbench.slam.settings import apply_overrides

    stage = _check_table(pipe, 'slam', SlamOptions)
    for key, file in (('settings', stage.settings), ('vocab', stage.vocabulary)):
        if file is not None and not file.is_file():
            raise _bad(pipe, 'slam', f'{key} {file} does not exist')
    if stage.mode == 'rgbd' and convert.depth == 'none':
        raise _bad(pipe, 'slam', 'mode "rgbd" needs depth; set mode = "mono" or [convert] depth')
    try:
        if not all(isinstance(o, str) for o in stage.overrides):
            msg = f'set must be a list of "KEY=VALUE" strings, got {stage.overrides!r}'
            raise InputError(msg)
        apply_overrides({}, stage.overrides)  # the form and type of each value
        if stage.backend == 'binary':
            resolve_executable(stage.orbslam3_bin)
    except InputError as err:  # a SettingsError stays one
        raise prefixed(err, f'{pipe.path}: [slam] ') from None
    return stage


def _check_table(pipe: Pipeline, table: str, cls: type[T]) -> T:
    """A stage's table as its options, each value checked by its field (in the keys' words)."""
    options = from_table(cls, pipe.table(table))
    try:
        check_fields(options, words='key')
    except InputError as err:
        raise _bad(pipe, table, str(err)) from None
    return options


def check_out(plan: Plan, out_root: Path, *, force: bool = False) -> None:
    """Refuse an ``out_root`` (or its ``<name>/``) that is, holds or lies inside an input.

    Raises:
        InputError: It overlaps an input, a simulated input's place holds a bag this
            pipeline did not write, or (without ``force``) it holds a finished run's report.

    """
    for output in (out_root, out_root / plan.pipe.name):
        check_output_apart(output, plan.inputs, what='--out')
    if not force:
        refuse_report(out_root / plan.pipe.name)
    if plan.simulation is not None:
        bag = out_root / plan.pipe.name / _SIMULATED[plan.simulation[1]]
        if (bag.exists() or bag.is_symlink()) and not _simulated_here(bag):
            msg = (
                f'{bag} exists and is not the bag this pipeline simulated there (no matching '
                f'{bag.parent / "input.json"}); it is kept: move it away or choose another --out'
            )
            raise InputError(msg)


def refuse_report(out: Path) -> None:
    """Refuse to write over a finished run's report (``out/report.md``, ``report.json``).

    A run that failed left no report: it resumes without ``--force``.

    Raises:
        InputError: One of them exists; the message names it and ``--force``.

    """
    refuse_existing([out / name for name in REPORT_FILES], force=False)


#: What a finished pipeline (or suite) writes last: the files ``--force`` guards.
REPORT_FILES = ('report.md', 'report.json')


def run_pipeline(
    path: Path,
    *,
    overrides: list[str] | None = None,
    out_root: Path = Path('out'),
    force: bool = False,
) -> PipelineResult:
    """Check a pipeline file (``prepare``) and run it end to end (``execute``).

    Raises:
        InputError: A bad pipeline, bag, option or file, found before any stage runs.
        ThermbenchError: A stage failed at run time (the message names the stage).

    """
    return execute(prepare(path, overrides), out_root=out_root, force=force)


def execute(plan: Plan, *, out_root: Path = Path('out'), force: bool = False) -> PipelineResult:
    """Run a checked pipeline; see the module docstring.

    Args:
        plan: The checked pipeline.
        out_root: Where ``<name>/`` goes.
        force: Replace a finished run's report (and figures); without it, one is refused
            before any stage runs. The sequence is reused either way when it is the same.

    Raises:
        InputError: ``out_root`` overlaps an input or holds a report and no ``force``
            (``check_out``), or a stage found bad data.
        ThermbenchError: A stage failed at run time (the message names the stage).

    """
    check_out(plan, out_root, force=force)
    pipe = plan.pipe
    out = out_root / pipe.name
    resolved = {'file': str(pipe.path), 'name': pipe.name, 'tables': pipe.tables}
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(
            out / 'pipeline.json', json.dumps({**resolved, 'thermbench': __version__}, indent=2)
        )
    except OSError as err:
        msg = f'--out {out_root}: cannot write {out}: {err.strerror or err}'
        raise InputError(msg) from None
    stages: dict[str, float] = {}

    def stage(name: str) -> _Stage:
        return _Stage(name, stages, pipeline=pipe.name)

    with stage('input'):
        bag = plan.bag if plan.simulation is None else _simulate(*plan.simulation, out)
    assert bag is not None
    seq = out / 'sequence'
    with stage('convert'):
        reused = convert_cached(bag, seq, plan.convert)
    with stage('slam'):
        session = run_slam(seq, out_root=out / 'runs', **arguments(plan.slam))
    with stage('evaluate'):
        result = ate_session(
            groundtruth=seq / 'groundtruth.txt',
            session=session.session_dir,
            **arguments(plan.evaluate),
        )
        metrics = _ate_metrics(result)
        figures = out / 'figures'
        if figures.exists():
            shutil.rmtree(figures)
        figures.mkdir()
        image, _ = _image_seen(out, plan)
        runs = f'{len(result.runs)} run' + ('s' if len(result.runs) != 1 else '')
        made_by = f'{pipe.name}: {slam_name(plan.slam.mode, image)}, {runs}'
        title = figure_title(_sequence_name(plan, bag), made_by, result.runs)
        groundtruth = read_tum(seq / 'groundtruth.txt')
        figure_files = write_figures(figures, groundtruth, result.runs, title=title)
    if (seq / 'depth_gt').is_dir():
        with stage('depth'):
            metrics.update(_depth_metrics(seq, plan.convert.depth_factor))
    stamps = groundtruth.stamps_s
    report = _pipeline_report(
        plan,
        out,
        bag,
        result,
        metrics,
        figures=figure_files,
        title=title,
        stages=stages,
        reused=reused,
        groundtruth_s=(float(stamps[0]), float(stamps[-1])) if len(stamps) else None,
    )
    report_md = _write_report(out, report, reused=reused)
    return PipelineResult(
        out_dir=out,
        metrics=metrics,
        report_md=report_md,
        reused_sequence=reused,
        stage_s=stages,
        ate=result,
        groundtruth=seq / 'groundtruth.txt',
        report=report,
    )


def convert_fingerprint(bag: Path, options: ConvertOptions) -> str:
    """The hash of what makes a sequence: the bag's content, ``[convert]`` and the version."""
    return content_hash('convert', bag, asdict(options), __version__)


def convert_cached(bag: Path, seq: Path, options: ConvertOptions) -> bool:
    """Convert ``bag`` into ``seq`` unless ``seq/stage.json`` holds the same fingerprint.

    Returns:
        Whether the sequence there was reused.

    """
    fingerprint = convert_fingerprint(bag, options)
    marker = seq / 'stage.json'
    if marker.is_file() and json.loads(marker.read_text()).get('hash') == fingerprint:
        return True
    convert_bag(bag, seq, options, force=True)
    write_atomic(marker, json.dumps({'hash': fingerprint, 'bag': str(bag)}))
    return False


def _ate_metrics(result: SessionAte) -> dict[str, float | None]:
    """Median and max over the runs of each ATE number, and how many runs failed."""
    spread = result.summary
    metrics: dict[str, float | None] = {
        f'{n}_median': spread[n].median if n in spread else None for n in ATE_NUMBERS
    }
    metrics.update({f'{n}_max': spread[n].max if n in spread else None for n in ATE_NUMBERS})
    metrics['runs_failed'] = float(len(result.failed))
    return metrics


def _bag_files(bag: Path) -> list[list[Any]]:
    """Name, size and modification time of each file of a bag (a file or a ROS2 folder)."""
    files = sorted(f for f in bag.rglob('*') if f.is_file()) if bag.is_dir() else [bag]
    return [[str(f.relative_to(bag.parent)), f.stat().st_size, f.stat().st_mtime_ns] for f in files]


def _simulation_record(out: Path) -> dict[str, Any]:
    try:
        record = json.loads((out / 'input.json').read_text())
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def _simulated_here(bag: Path) -> bool:
    """Whether ``bag`` is what this pipeline's ``[input.simulate]`` wrote (or was writing)."""
    if bag.is_symlink():
        return False
    record = _simulation_record(bag.parent)
    if record.get('bag') != bag.name:
        return False
    return bool(record.get('writing')) or record.get('files') == _bag_files(bag)


def _simulate(options: SimOptions, fmt: str, out: Path) -> Path:
    """The bag ``[input.simulate]`` asks for, simulated into ``out`` unless it is there.

    ``out/input.json`` records what was simulated and the files written, so that a bag
    this pipeline did not write is never replaced (``check_out`` refuses it first).
    """
    bag = out / _SIMULATED[fmt]
    stamp = content_hash('simulate', asdict(options), fmt, __version__)
    record = _simulation_record(out)
    if bag.exists() and record.get('hash') == stamp and _simulated_here(bag):
        return bag
    if bag.exists() and not _simulated_here(bag):  # checked before; the folder is shared
        msg = f'{bag} exists and is not the bag this pipeline simulated there; it is kept'
        raise InputError(msg)
    marker = out / 'input.json'
    write_atomic(marker, json.dumps({'bag': bag.name, 'writing': True}))
    simulate(bag, options, fmt=fmt, force=True)  # type: ignore[arg-type]
    write_atomic(marker, json.dumps({'bag': bag.name, 'hash': stamp, 'files': _bag_files(bag)}))
    return bag


@dataclass
class SuiteResult:
    """A suite run: each member pipeline's result and the comparison report."""

    out_dir: Path
    members: list[PipelineResult]
    report_md: Path


def prepare_all(paths: list[Path], overrides: list[str] | None = None) -> list[Plan]:
    """``prepare`` for each pipeline file, suites expanded; their names must differ.

    Raises:
        InputError: As ``expand`` and ``prepare``, or two pipelines with one name (their
            results would share ``OUT/<name>/``).

    """
    plans = [prepare(p, overrides) for p in expand(paths)]
    seen: dict[str, Path] = {}
    for plan in plans:
        name = plan.pipe.name
        if name in seen:
            msg = (
                f'{seen[name]} and {plan.pipe.path} are both named {name!r}; their results '
                'would share one folder: give each its own [pipeline] name'
            )
            raise InputError(msg)
        seen[name] = plan.pipe.path
    return plans


def run_suite(
    path: Path,
    *,
    overrides: list[str] | None = None,
    out_root: Path = Path('out'),
    force: bool = False,
) -> SuiteResult:
    """Run every pipeline a suite file lists and write a report comparing them.

    The comparison (``OUT/<suite>/report.md``) has one column per pipeline and figures with
    each pipeline's median run (by RMSE) against the first pipeline's ground truth, all
    aligned as their pipelines say. The paper's bright scenario, RGB-D against thermal, is
    ``pipelines/compare_bright.toml``. Every member is checked before the first runs.

    Raises:
        InputError: A bad suite or member pipeline, or (without ``force``) a report of the
            suite or of a member already there.
        ThermbenchError: A member failed (the message names it and the stage).

    """
    suite = load_pipeline(path, overrides)
    if 'suite' not in suite.tables:
        msg = f'{path}: not a suite (no [suite] pipelines = [...])'
        raise InputError(msg)
    plans = prepare_all([path], overrides)
    if clash := next((p for p in plans if p.pipe.name == suite.name), None):
        msg = (
            f'{path} and its member {clash.pipe.path} are both named {suite.name!r}; their '
            'reports would share one folder: give each its own [pipeline] name'
        )
        raise InputError(msg)
    out = out_root / suite.name
    check_output_apart(out, [path, *(f for plan in plans for f in plan.inputs)], what='--out')
    if not force:
        refuse_report(out)
    for plan in plans:
        check_out(plan, out_root, force=force)
    members: list[PipelineResult] = []
    for plan in plans:
        try:
            members.append(execute(plan, out_root=out_root, force=force))
        except ThermbenchError as err:
            raise prefixed(err, f'{plan.pipe.path.name}: ') from err
    out.mkdir(parents=True, exist_ok=True)
    report_md = _write_comparison(out, suite, members)
    return SuiteResult(out_dir=out, members=members, report_md=report_md)


def _median_run(result: SessionAte) -> AteResult:
    ranked = sorted(result.runs, key=lambda r: r.translation.rmse)
    return ranked[(len(ranked) - 1) // 2]


def _write_comparison(out: Path, suite: Pipeline, members: list[PipelineResult]) -> Path:
    reports = [m.report or PipelineReport(m.out_dir.name, metrics=m.metrics) for m in members]
    measured = [
        (m, r) for m, r in zip(members, reports, strict=True) if m.ate is not None and m.ate.runs
    ]
    # One ground truth is drawn: only the members recorded on its sequence go on it.
    sequence = measured[0][1].sequence if measured else ''
    shown = [(m, m.ate) for m, r in measured if r.sequence == sequence and m.ate is not None]
    elsewhere = [m.out_dir.name for m, r in measured if r.sequence != sequence]
    figures: list[Path] = []
    title = ''
    if shown and shown[0][0].groundtruth is not None:
        folder = out / 'figures'
        if folder.exists():
            shutil.rmtree(folder)
        medians = [_median_run(ate) for _, ate in shown]
        title = figure_title(sequence, f'{suite.name}: median run of each pipeline', medians)
        figures = write_figures(
            folder,
            read_tum(shown[0][0].groundtruth),
            medians,
            labels=[m.out_dir.name for m, _ in shown],
            title=title,
        )
    shown_figures = [str(f.relative_to(out)) for f in figures]
    data = suite_json(
        suite.name,
        reports,
        shown_figures,
        title,
        reports={m.out_dir.name: str(m.report_md) for m in members},
        thermbench=__version__,
    )
    write_atomic(out / 'report.json', json.dumps(data, indent=2) + '\n')
    drawn = (
        f' Figures: the median run of each pipeline on {sequence or "its sequence"}; ground '
        f'truth of {shown[0][0].out_dir.name}.'
        if figures
        else ''
    )
    if elsewhere:
        drawn += f' Not drawn (recorded on other sequences): {", ".join(elsewhere)}.'
    md = suite_markdown(
        suite.name,
        description=suite.table('pipeline').get('description', ''),
        source=f'Suite: `{suite.path}`; thermbench {__version__}.{drawn}',
        members=reports,
        links=[(m.out_dir.name, str(m.report_md.relative_to(out.parent))) for m in members],
        figures=[f for f in shown_figures if f.endswith('.png')],
        title=title,
    )
    path = out / 'report.md'
    write_atomic(path, md)
    return path


def _depth_metrics(seq: Path, factor: float) -> dict[str, float | None]:
    """Predicted depth (``depth/``) against the sensor's (``depth_gt/``), as depth-eval."""
    m = evaluate_depth(depth_pairs(seq, seq, factor=factor))  # one pair at a time
    values = (m.abs_rel, m.rmse, m.a1, m.a2, m.a3, m.temporal)
    return dict(zip(DEPTH_METRICS, values, strict=True))


class _Stage:
    """Times a stage, says on a terminal which one runs, and names it in its errors."""

    def __init__(self, name: str, times: dict[str, float], *, pipeline: str) -> None:
        self.name, self.times, self.pipeline = name, times, pipeline

    def __enter__(self) -> None:
        status(f'{self.pipeline}: stage {self.name} ...')
        self.start = time.perf_counter()

    def __exit__(self, exc_type: object, exc: BaseException | None, tb: object) -> None:
        self.times[self.name] = time.perf_counter() - self.start
        if exc is None:
            status(f'{self.pipeline}: stage {self.name} done, {self.times[self.name]:.1f} s')
        if isinstance(exc, ThermbenchError) and not str(exc).startswith('stage '):
            raise prefixed(exc, f'stage {self.name} failed: ') from exc


def _pipeline_report(
    plan: Plan,
    out: Path,
    bag: Path,
    result: SessionAte,
    metrics: dict[str, float | None],
    *,
    figures: list[Path],
    title: str,
    stages: dict[str, float],
    reused: bool,
    groundtruth_s: tuple[float, float] | None,
) -> PipelineReport:
    """What the report says of a run: its setup in words, versions, the ATE of each run."""
    meta = _read_json(out / 'sequence' / 'thermbench.json')
    image, size = _image_seen(out, plan)
    ffc = int((meta.get('dropped') or {}).get('ffc_frozen') or 0)
    frames = f', {meta["frames_written"]} frames' if 'frames_written' in meta else ''
    fps = f' at {meta["fps"]:g} fps' if meta.get('fps') else ''
    dropped = f' ({ffc} dropped, frozen by flat-field corrections)' if ffc else ''
    if plan.simulation is None:
        source = str(bag)
    else:
        sim, fmt = plan.simulation
        source = f'{bag} (simulated by [input.simulate]: {sim.scenario}, {fmt}, seed {sim.seed})'
    c, slam = plan.convert, plan.slam
    setup = [
        ('bag', source),
        ('pipeline', str(plan.pipe.path)),
        ('image', f'{image} px{fps}{frames}{dropped}'),
        ('refiner', str(c.refine) + (f' (model {c.refine_model})' if c.refine_model else '')),
        ('depth source', str(c.depth) + (f' (model {c.model})' if c.model else '')),
        (
            'SLAM',
            f'ORB-SLAM3, {slam.backend} backend, {slam.mode}, {slam.runs} runs '
            f'({slam.jobs} at a time)'
            + (f', set {", ".join(slam.overrides)}' if slam.overrides else ''),
        ),
        (
            'session',
            str(result.session.relative_to(out))
            if result.session.is_relative_to(out)
            else str(result.session),
        ),
        ('sequence', 'reused (bag and [convert] unchanged)' if reused else 'converted'),
    ]
    versions = {'thermbench': __version__}
    for run in result.runs:
        if run.estimate is not None:
            recorded = _read_json(run.estimate.parent / 'run.json').get('versions') or {}
            versions.update({k: str(v) for k, v in recorded.items()})
            break
    versions['python'] = platform.python_version()
    return PipelineReport(
        plan.pipe.name,
        description=str(plan.pipe.table('pipeline').get('description', '')),
        setup=setup,
        versions=versions,
        evaluate={k: v for k, v in asdict(plan.evaluate).items() if v is not None},
        session=result,
        metrics=metrics,
        figures=[str(f.relative_to(out)) for f in figures],
        stages_s=stages,
        groundtruth_s=groundtruth_s,
        image=image,
        image_px=size,
        ffc_dropped=ffc,
        sequence=_sequence_name(plan, bag),
        title=title,
    )


def _image_seen(out: Path, plan: Plan) -> tuple[str, tuple[int, int] | None]:
    """The image ORB-SLAM3 saw in words (``thermal 160x128``) and its size, as converted."""
    meta = _read_json(out / 'sequence' / 'thermbench.json')
    camera = meta.get('image_camera') or {}
    width, height = camera.get('width'), camera.get('height')
    kind = (meta.get('topics') or {}).get('image') or plan.convert.image
    if width and height:
        return f'{kind} {width}x{height}', (int(width), int(height))
    return str(kind), None


def _sequence_name(plan: Plan, bag: Path) -> str:
    """The recording's name: the bag's stem, or what ``[input.simulate]`` simulated."""
    if plan.simulation is None:
        return bag.stem
    sim, _ = plan.simulation
    return f'{sim.scenario} seed {sim.seed} (simulated)'


def _read_json(path: Path) -> dict[str, Any]:
    """A JSON object from a file thermbench wrote, or ``{}`` where there is none."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _write_report(out: Path, report: PipelineReport, *, reused: bool) -> Path:
    """``report.json`` and ``report.md``, each written whole (``write_atomic``)."""
    data = pipeline_json(report, reused_sequence=reused, thermbench=__version__)
    write_atomic(out / 'report.json', json.dumps(data, indent=2) + '\n')
    path = out / 'report.md'
    write_atomic(path, pipeline_markdown(report))
    return path


if __name__ == '__main__':
    # python -m thermbench.pipeline docs/pipelines.md: the page's key tables made afresh
    # from STAGES (tests/test_stage_schema.py checks that they are).
    import sys

    for page in map(Path, sys.argv[1:]):
        page.write_text(fill_tables(page.read_text(encoding='utf-8'), STAGES), encoding='utf-8')
