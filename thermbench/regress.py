"""Regression checks: run pipelines, compare every metric with a baseline, report.

``thermbench regress pipelines/ci.toml --baseline tests/baselines/ci.json`` runs each
pipeline (a file with ``[suite] pipelines = [...]`` stands for the files it lists), compares
the metrics named in each pipeline's ``[regress]`` table with the baseline, and writes a
table, JUnit XML (what CI systems display) and a Markdown summary. A metric regressed when
it moved the wrong way by more than its tolerance::

    [regress]
    rmse_median = { better = "lower", tolerance = 0.03, relative = 0.5 }
    ok_fraction_median = { better = "higher", tolerance = 0.05 }

(allowed change: the larger of ``tolerance`` and ``relative`` times the baseline value).
ORB-SLAM3's spread between runs is absorbed by repeats and medians ([slam] runs), not by
loose tolerances.

A failed ORB-SLAM3 run is left out of every median, so it is a failure of its own: every
pipeline checks ``runs_failed`` against 0, unless its ``[regress]`` has a ``runs_failed``
rule of its own (``tolerance = 1`` lets one run fail). Everything is checked before the
first pipeline runs: each ``[regress]`` metric is one the pipeline reports, and the
baseline is an object whose ``"pipelines"`` each hold ``"metrics"``, finite numbers for
every metric checked. ``--update-baseline`` records each value to ``BASELINE_DIGITS``
significant digits, so that the file it writes is the committed file, and records nothing
from a pipeline whose runs failed or whose metric could not be measured.

A sweep file (``thermbench.sweep``) is guarded the same way (``regress_sweep``): its
``[regress]`` applies to each cell, a cell is one entry of ``"pipelines"`` named by its
swept values (``sweep_ci[input.bag=bright_line.bag, convert.refine=clahe]``), and its
metrics are a pipeline's names over the cell's repeats (``sweep.cell_metrics``).

Deliberately not here: running the stages (``pipeline``, ``sweep``) and the statistics of
a trajectory (``evaluation``).
"""

from __future__ import annotations

import difflib
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from thermbench import __version__
from thermbench.errors import InputError, ThermbenchError
from thermbench.evaluation.report import markdown_table, number, unit_of
from thermbench.io.paths import write_atomic
from thermbench.pipeline import DEPTH_METRICS, check_out, execute, prepare_all
from thermbench.progress import status
from thermbench.sweep import METRICS, cell_metrics, load_sweep, open_client, run_sweep
from thermbench.sweep import check_out as check_sweep_out

#: Significant digits of a recorded baseline value (ORB-SLAM3 varies in the third).
BASELINE_DIGITS = 4
#: ``runs_failed`` where a pipeline's ``[regress]`` says nothing of it: no run may fail.
FAILED_RUNS_RULE: dict[str, Any] = {'better': 'lower', 'tolerance': 0.0}
_RULE_KEYS = ('better', 'tolerance', 'relative')


@dataclass(frozen=True)
class Check:
    """One metric of one pipeline against its baseline."""

    pipeline: str
    metric: str
    value: float | None
    baseline: float | None
    allowed: float
    better: str
    passed: bool
    message: str


@dataclass
class RegressReport:
    """Every check, and the pipelines that failed to run at all."""

    checks: list[Check] = field(default_factory=list)
    errors: dict[str, str] = field(default_factory=dict)
    metrics: dict[str, dict[str, float | None]] = field(default_factory=dict)
    #: Each pipeline's report.md (what was run, each run, the spread), where it ran.
    reports: dict[str, Path] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """No metric regressed and every pipeline ran."""
        return not self.errors and all(c.passed for c in self.checks)


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _rules(
    path: Path, rules: dict[str, Any], reported: frozenset[str], *, sweep: bool = False
) -> dict[str, dict[str, Any]]:
    """``[regress]``, checked against the metrics a pipeline (or each cell of a sweep) reports."""
    what = 'a sweep reports per cell' if sweep else 'this pipeline reports'
    for metric, rule in rules.items():
        if metric not in reported:
            if metric in DEPTH_METRICS:
                hint = (
                    'a sweep does not measure depth: guard it with a pipeline'
                    if sweep
                    else 'it is measured only with [convert] depth = "model"'
                )
            elif close := difflib.get_close_matches(metric, sorted(reported), n=1):
                hint = f'did you mean {close[0]}?'
            else:
                hint = f'it reports {", ".join(sorted(reported))}'
            msg = f'{path}: [regress] {metric} is not a metric {what}; {hint}'
            raise InputError(msg)
        if not isinstance(rule, dict) or rule.get('better') not in ('lower', 'higher'):
            msg = (
                f'{path}: [regress] {metric} must be a table like {{ better = "lower", '
                'tolerance = 0.03 }'
            )
            raise InputError(msg)
        for key, value in rule.items():
            if key not in _RULE_KEYS:
                msg = (
                    f'{path}: [regress] {metric}: unknown key {key!r} (better, tolerance, relative)'
                )
                raise InputError(msg)
            if key != 'better' and not (_is_number(value) and math.isfinite(value) and value >= 0):
                msg = (
                    f'{path}: [regress] {metric}: {key} must be a number, 0 or more, got {value!r}'
                )
                raise InputError(msg)
    return rules


def _check(
    pipeline: str, metric: str, value: float | None, baseline: float | None, rule: dict[str, Any]
) -> Check:
    better = str(rule['better'])
    if baseline is None or not math.isfinite(baseline):
        return Check(
            pipeline,
            metric,
            value,
            None,
            0.0,
            better,
            False,
            'no baseline value; run with --update-baseline after checking the result',
        )
    allowed = max(
        float(rule.get('tolerance', 0.0)), float(rule.get('relative', 0.0)) * abs(baseline)
    )
    if value is None or not math.isfinite(value):
        return Check(
            pipeline,
            metric,
            value,
            baseline,
            allowed,
            better,
            False,
            f'{metric} could not be measured (baseline {baseline:.4g})',
        )
    change = value - baseline
    worse = change > allowed if better == 'lower' else -change > allowed
    text = (
        f'{metric} {value:.4g} vs baseline {baseline:.4g} ({change:+.4g}; allowed '
        f'{"+" if better == "lower" else "-"}{allowed:.4g})'
    )
    return Check(pipeline, metric, value, baseline, allowed, better, not worse, text)


def read_baseline(path: Path, *, rerecorded: frozenset[str] = frozenset()) -> dict[str, Any]:
    """A baseline file's ``"pipelines"``, after checking its form.

    Args:
        path: The file; one that does not exist reads as no pipelines.
        rerecorded: Pipelines whose values are about to be replaced: only their form is
            checked, not their numbers.

    Returns:
        Pipeline name to its entry (``{"file": ..., "metrics": {name: number}}``).

    Raises:
        InputError: Not a file, not UTF-8 JSON, not an object of that form, or a metric
            that is not a finite number (null, NaN, text); one line naming the entry.

    """
    if not path.exists():
        return {}
    fix = 'fix it, or delete it and record a new one with --update-baseline'
    try:
        text = path.read_bytes().decode('utf-8')
        stored = json.loads(text)
    except IsADirectoryError:
        msg = f'baseline {path} is a directory, not a baseline file'
        raise InputError(msg) from None
    except OSError as err:
        msg = f'baseline {path} cannot be read: {err.strerror or err}'
        raise InputError(msg) from None
    except UnicodeDecodeError:
        msg = f'baseline {path} is not text (not UTF-8); is it a thermbench baseline?'
        raise InputError(msg) from None
    except json.JSONDecodeError as err:
        msg = f'baseline {path} is not JSON ({err})'
        raise InputError(msg) from None
    if not isinstance(stored, dict) or not isinstance(stored.get('pipelines'), dict):
        msg = f'baseline {path} has no "pipelines" table; is it a thermbench baseline?'
        raise InputError(msg)
    pipelines: dict[str, Any] = stored['pipelines']
    for name, entry in pipelines.items():
        metrics = entry.get('metrics') if isinstance(entry, dict) else None
        if not isinstance(metrics, dict):
            msg = (
                f'baseline {path}: pipelines.{name} must be an object with "metrics": '
                f'{{"NAME": number, ...}}, got {json.dumps(entry)[:60]}; {fix}'
            )
            raise InputError(msg)
        if name in rerecorded:
            continue
        for metric, value in metrics.items():
            if not (_is_number(value) and math.isfinite(value)):
                msg = (
                    f'baseline {path}: {name} {metric} is {json.dumps(value)[:40]}, not a '
                    f'number; {fix}'
                )
                raise InputError(msg)
    return pipelines


def _stored(baseline: Path, rules: dict[str, dict[str, Any]], *, update: bool) -> dict[str, Any]:
    """The baseline's entries, checked to cover every name in ``rules`` unless ``update``."""
    if not update and not baseline.exists():
        msg = f'baseline {baseline} does not exist; create it with --update-baseline'
        raise InputError(msg)
    stored = read_baseline(baseline, rerecorded=frozenset(rules) if update else frozenset())
    if not update:
        _check_covers(baseline, stored, rules)
    return stored


def _check_covers(path: Path, stored: dict[str, Any], rules: dict[str, dict[str, Any]]) -> None:
    foreign = [n for n in rules if n not in stored]
    if foreign:
        msg = (
            f'baseline {path} holds no results for {", ".join(foreign)} (it has '
            f'{", ".join(stored) or "none"}); pass --update-baseline to record them'
        )
        raise InputError(msg)
    for name, metrics in rules.items():
        if missing := [m for m in metrics if m not in stored[name]['metrics']]:
            msg = (
                f'baseline {path} has no value for {name} {", ".join(missing)}; pass '
                '--update-baseline to record it after checking the result'
            )
            raise InputError(msg)


def regress(
    paths: list[Path],
    *,
    baseline: Path,
    overrides: list[str] | None = None,
    out_root: Path = Path('out/regress'),
    update: bool = False,
    force: bool = False,
) -> RegressReport:
    """Run the pipelines and compare them with ``baseline`` (or rewrite it with ``update``).

    Every pipeline, its ``[regress]`` table, the baseline and ``out_root`` are checked
    before the first pipeline runs; a pipeline's report already in ``out_root`` is replaced
    only with ``force``, as ``thermbench run`` does.

    Raises:
        InputError: Bad pipelines or rules, a baseline that is not one, one from other
            pipelines or without a value a rule needs, an ``out_root`` that overlaps an
            input, or (without ``force``) one that holds a pipeline's report.
        ThermbenchError: ``update`` with a pipeline that failed, a run that failed or a
            metric that could not be measured (the baseline is left as it was).

    """
    plans = prepare_all(paths, overrides)
    rules = {
        plan.pipe.name: _rules(plan.pipe.path, plan.pipe.table('regress'), plan.metrics)
        for plan in plans
    }
    stored = _stored(baseline, rules, update=update)
    for plan in plans:
        check_out(plan, out_root, force=force)
    report = RegressReport()
    for position, plan in enumerate(plans, 1):
        name = plan.pipe.name
        status(f'regress: pipeline {position}/{len(plans)} {name}')
        try:
            result = execute(plan, out_root=out_root, force=force)
        except ThermbenchError as err:
            report.errors[name] = str(err)
            status(f'regress: {name} failed')
            continue
        _record(
            report,
            name,
            result.metrics,
            rules[name],
            {} if update else stored[name]['metrics'],
            update=update,
            runs=plan.slam.runs,
            runs_dir=result.out_dir / 'runs',
        )
        report.reports[name] = result.report_md
    if update:
        _write_baseline(baseline, stored, {p.pipe.name: p.pipe.path for p in plans}, report)
    return report


def regress_sweep(
    path: Path,
    *,
    baseline: Path,
    out_root: Path = Path('out/regress'),
    update: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
) -> RegressReport:
    """Run a sweep file and compare each cell with ``baseline`` (or rewrite it with ``update``).

    The sweep file's ``[regress]`` applies to every cell, to the metrics ``cell_metrics``
    names as a pipeline names its own; a cell is ``NAME[KEY=VALUE, ...]`` (its swept
    values, paths by their names) in the baseline, the table and the JUnit XML. Every run
    is measured anew (``run_sweep(resume=False)``): an earlier sweep's records say nothing
    of the code as it is now. The sweep, its ``[regress]``, the baseline and ``out_root``
    are checked before the cluster starts.

    Args:
        path: The sweep file.
        baseline: The recorded results (as ``regress``).
        out_root: The sweep writes ``out_root/<name>/``.
        update: Record the results as the baseline instead of checking them.
        workers: Local cluster worker processes (``open_client``).
        scheduler: An existing Dask scheduler's address.

    Raises:
        InputError: As ``regress``; a bad sweep file (``load_sweep``), two cells that read
            the same, or a task that found bad input.
        ThermbenchError: ``update`` with a cell whose runs failed or whose metric could not
            be measured (the baseline is left as it was).

    """
    sweep = load_sweep(path)
    table = _rules(path, sweep.cells[0].plan.pipe.table('regress'), METRICS, sweep=True)
    names: dict[str, str] = {}
    for cell in sweep.cells:
        name = f'{sweep.name}[{cell.label}]'
        if name in names.values():
            msg = (
                f'{path}: two cells read {name} (paths are named by their file names): give '
                'the swept files different names'
            )
            raise InputError(msg)
        names[cell.key] = name
    rules = dict.fromkeys(names.values(), table)
    stored = _stored(baseline, rules, update=update)
    out = check_sweep_out(sweep, out_root)
    status(f'regress: sweep {sweep.name}, {len(sweep.cells)} cells x {sweep.repeats} repeats')
    report = RegressReport()
    client, cluster = open_client(workers=workers, scheduler=scheduler)
    try:
        result = run_sweep(sweep, client, out_root=out_root, resume=False)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    measured = cell_metrics(sweep, result.rows)
    for cell in sweep.cells:
        name = names[cell.key]
        _record(
            report,
            name,
            measured[cell.key],
            table,
            {} if update else stored[name]['metrics'],
            update=update,
            runs=sweep.repeats,
            runs_dir=out / 'runs' / cell.key[:16],
        )
    if update:
        _write_baseline(baseline, stored, dict.fromkeys(rules, path), report)
    return report


def _record(
    report: RegressReport,
    name: str,
    measured: dict[str, float | None],
    rules: dict[str, dict[str, Any]],
    base: dict[str, float],
    *,
    update: bool,
    runs: int,
    runs_dir: Path,
) -> None:
    """Check one pipeline's (or sweep cell's) metrics against ``base`` into ``report``."""
    report.metrics[name] = {k: measured.get(k) for k in rules}
    for metric, rule in rules.items():
        report.checks.append(_check(name, metric, measured.get(metric), base.get(metric), rule))
    if update or 'runs_failed' not in rules:
        # In an update, the pipeline's own rule decides whether a run may have failed.
        rule = rules.get('runs_failed', FAILED_RUNS_RULE) if update else FAILED_RUNS_RULE
        runs_failed = measured.get('runs_failed') or 0.0
        failed = _check(name, 'runs_failed', runs_failed, 0.0, rule)
        if update and not failed.passed:
            report.errors[name] = (
                f'{runs_failed:.0f} of {runs} ORB-SLAM3 runs failed ({failed.message}); a '
                f'baseline is measured on runs that succeed; see {runs_dir}'
            )
        elif not update:
            report.checks.append(failed)


def _recorded(value: float) -> float:
    """A baseline value: rounded to ``BASELINE_DIGITS`` significant digits."""
    return float(f'{value:.{BASELINE_DIGITS}g}')


def _display(path: Path) -> str:
    """A pipeline file as the baseline names it: relative to here when below here."""
    real, here = path.resolve(), Path.cwd().resolve()
    return str(real.relative_to(here)) if real.is_relative_to(here) else str(real)


def _write_baseline(
    baseline: Path, stored: dict[str, Any], files: dict[str, Path], report: RegressReport
) -> None:
    problems = [f'{n}: {e}' for n, e in report.errors.items()]
    for name, metrics in report.metrics.items():
        problems += [
            f'{name}: {k} could not be measured'
            for k, v in metrics.items()
            if v is None or not math.isfinite(v)
        ]
    if problems:
        msg = 'not updating the baseline: ' + '; '.join(problems)
        raise ThermbenchError(msg)
    pipelines = dict(stored)
    for name, metrics in report.metrics.items():
        recorded = {k: _recorded(v) for k, v in metrics.items() if v is not None}
        report.metrics[name] = dict(recorded)
        pipelines[name] = {'file': _display(files[name]), 'metrics': recorded}
    text = json.dumps(
        {'thermbench': __version__, 'pipelines': pipelines},
        indent=2,
        sort_keys=True,
        allow_nan=False,
    )
    try:
        baseline.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(baseline, text + '\n')
    except OSError as err:
        msg = f'cannot write the baseline {baseline}: {err.strerror or err}'
        raise InputError(msg) from None


def junit_xml(report: RegressReport) -> str:
    """The report as JUnit XML: a test suite per pipeline, a test case per metric."""
    suites = ET.Element('testsuites', name='thermbench regress')
    by_pipeline: dict[str, list[Check]] = {}
    for check in report.checks:
        by_pipeline.setdefault(check.pipeline, []).append(check)
    for name in sorted({*by_pipeline, *report.errors}):
        checks = by_pipeline.get(name, [])
        suite = ET.SubElement(
            suites,
            'testsuite',
            name=name,
            tests=str(max(len(checks), 1)),
            failures=str(sum(not c.passed for c in checks)),
            errors=str(int(name in report.errors)),
        )
        if name in report.errors:
            case = ET.SubElement(suite, 'testcase', classname=name, name='run')
            ET.SubElement(case, 'error', message=report.errors[name])
        for c in checks:
            case = ET.SubElement(suite, 'testcase', classname=name, name=c.metric)
            if not c.passed:
                ET.SubElement(case, 'failure', message=c.message)
    return ET.tostring(suites, encoding='unicode', xml_declaration=True) + '\n'


def summary_markdown(report: RegressReport) -> str:
    """The report as a Markdown table, units and each pipeline's own report named."""
    rows = [
        [
            c.pipeline,
            c.metric,
            unit_of(c.metric) or '-',
            number(c.value, '{:.4g}'),
            number(c.baseline, '{:.4g}'),
            'pass' if c.passed else '**FAIL**',
            c.message,
        ]
        for c in report.checks
    ]
    rows += [[n, '(run)', '-', '-', '-', '**ERROR**', e] for n, e in report.errors.items()]
    verdict = 'passed' if report.passed else 'REGRESSED'
    head = ['pipeline', 'metric', 'unit', 'value', 'baseline', 'result', 'detail']
    table = markdown_table(head, rows)
    said = (
        "Each value is the median (`_median`) or the largest (`_max`) over the pipeline's "
        'ORB-SLAM3 runs; ORB-SLAM3 is not deterministic, so a value moves between runs within '
        'its tolerance. What was run, each run and the spread: '
        + ', '.join(f'`{p}`' for p in report.reports.values())
        + '.\n'
        if report.reports
        else ''
    )
    # An empty table ends in a blank line, as it always has.
    return (
        f'# thermbench regress: {verdict}\n\n{table}\n'
        + ('' if rows else '\n')
        + (f'\n{said}' if said else '')
    )
