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
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from thermbench import __version__
from thermbench.errors import InputError, ThermbenchError
from thermbench.pipeline import Pipeline, expand, load_pipeline, run_pipeline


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

    @property
    def passed(self) -> bool:
        """No metric regressed and every pipeline ran."""
        return not self.errors and all(c.passed for c in self.checks)


def _rules(pipe: Pipeline) -> dict[str, dict[str, Any]]:
    path = pipe.path
    rules = pipe.table('regress')
    for metric, rule in rules.items():
        if not isinstance(rule, dict) or rule.get('better') not in ('lower', 'higher'):
            msg = (
                f'{path}: [regress] {metric} must be a table like {{ better = "lower", '
                'tolerance = 0.03 }'
            )
            raise InputError(msg)
        for key in rule:
            if key not in ('better', 'tolerance', 'relative'):
                msg = (
                    f'{path}: [regress] {metric}: unknown key {key!r} (better, tolerance, relative)'
                )
                raise InputError(msg)
    return rules


def _check(
    pipeline: str, metric: str, value: float | None, baseline: float | None, rule: dict[str, Any]
) -> Check:
    better = str(rule['better'])
    if baseline is None:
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


def regress(
    paths: list[Path],
    *,
    baseline: Path,
    overrides: list[str] | None = None,
    out_root: Path = Path('out/regress'),
    update: bool = False,
) -> RegressReport:
    """Run the pipelines and compare them with ``baseline`` (or rewrite it with ``update``).

    Raises:
        InputError: Bad pipelines, a baseline that is not one, or one from other pipelines.

    """
    pipes = {pipe.name: pipe for pipe in (load_pipeline(p) for p in expand(paths))}
    stored: dict[str, Any] = {}
    if baseline.is_file():
        try:
            stored = json.loads(baseline.read_text())
        except json.JSONDecodeError as err:
            msg = f'baseline {baseline} is not JSON ({err})'
            raise InputError(msg) from None
        if not isinstance(stored.get('pipelines'), dict):
            msg = f'baseline {baseline} has no "pipelines" table; is it a thermbench baseline?'
            raise InputError(msg)
        foreign = [n for n in pipes if n not in stored['pipelines']]
        if foreign and not update:
            msg = (
                f'baseline {baseline} holds no results for {", ".join(foreign)} (it has '
                f'{", ".join(stored["pipelines"]) or "none"}); pass --update-baseline to '
                'record them'
            )
            raise InputError(msg)
    elif not update:
        msg = f'baseline {baseline} does not exist; create it with --update-baseline'
        raise InputError(msg)
    report = RegressReport()
    for name, pipe in pipes.items():
        rules = _rules(pipe)
        try:
            result = run_pipeline(pipe.path, overrides=overrides, out_root=out_root)
        except ThermbenchError as err:
            report.errors[name] = str(err)
            continue
        report.metrics[name] = {k: result.metrics.get(k) for k in rules}
        base = stored.get('pipelines', {}).get(name, {}).get('metrics', {})
        for metric, rule in rules.items():
            report.checks.append(
                _check(name, metric, result.metrics.get(metric), base.get(metric), rule)
            )
    if update:
        if report.errors:
            msg = 'not updating the baseline: ' + '; '.join(
                f'{n}: {e}' for n, e in report.errors.items()
            )
            raise ThermbenchError(msg)
        pipelines = dict(stored.get('pipelines', {}))
        for name, metrics in report.metrics.items():
            pipelines[name] = {'file': str(pipes[name].path), 'metrics': metrics}
        tmp = baseline.with_name(f'.{baseline.name}.tmp')
        baseline.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(
            json.dumps(
                {'thermbench': __version__, 'pipelines': pipelines}, indent=2, sort_keys=True
            )
            + '\n'
        )
        tmp.replace(baseline)
    return report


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
    """The report as a Markdown table."""
    rows = [
        f'| {c.pipeline} | {c.metric} | {_num(c.value)} | {_num(c.baseline)} | '
        f'{"pass" if c.passed else "**FAIL**"} | {c.message} |'
        for c in report.checks
    ]
    rows += [f'| {n} | (run) | - | - | **ERROR** | {e} |' for n, e in report.errors.items()]
    verdict = 'passed' if report.passed else 'REGRESSED'
    return (
        '# thermbench regress: ' + verdict + '\n\n| pipeline | metric | value | baseline '
        '| result | detail |\n|---|---|---|---|---|---|\n' + '\n'.join(rows) + '\n'
    )


def _num(value: float | None) -> str:
    return '-' if value is None else f'{value:.4g}'
