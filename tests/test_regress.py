"""``thermbench regress``: metrics against a baseline, JUnit XML, a failing change caught."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from thermbench.cli.main import main
from thermbench.pipeline import expand
from thermbench.regress import Check, RegressReport, _check, junit_xml, summary_markdown

pytest.importorskip('pyorbslam3', reason='the orbslam3 extra is part of the test install')

ROOT = Path(__file__).parents[1]
BASELINE = ROOT / 'tests' / 'baselines' / 'ci.json'


def test_the_ci_suite_expands_to_one_pipeline_per_recorded_sequence() -> None:
    files = expand([ROOT / 'pipelines' / 'ci.toml'])
    assert [f.name for f in files] == [
        'ci_bright_line.toml',
        'ci_dark_circle.toml',
        'ci_uav_corridor.toml',
        'ci_dark_circle_model.toml',  # thermal only: the bundled model's depth and image
        'ci_street_walk.toml',  # outdoors: far street and sky without sensor depth
    ]
    stored = json.loads(BASELINE.read_text())['pipelines']
    assert set(stored) == {f.stem for f in files}


@pytest.mark.parametrize(
    ('value', 'better', 'passed'),
    [
        (0.10, 'lower', True),
        (0.15, 'lower', True),
        (0.16, 'lower', False),
        (0.95, 'higher', True),
        (0.77, 'higher', True),
        (0.75, 'higher', False),
    ],
)
def test_a_metric_regresses_only_beyond_its_tolerance(
    value: float, better: str, passed: bool
) -> None:
    baseline = 0.10 if better == 'lower' else 0.95
    rule = {'better': better, 'tolerance': 0.05, 'relative': 0.2}
    assert _check('p', 'm', value, baseline, rule).passed is passed


def test_junit_and_summary_name_the_failing_metric() -> None:
    report = RegressReport(
        checks=[
            Check('ci_a', 'rmse_median', 0.5, 0.1, 0.05, 'lower', False, 'rmse_median 0.5 vs 0.1'),
            Check('ci_a', 'ok_fraction_median', 1.0, 1.0, 0.05, 'higher', True, 'ok'),
        ],
        errors={'ci_b': 'stage slam failed: boom'},
    )
    root = ET.fromstring(junit_xml(report))
    failures = [c.get('name') for c in root.iter('testcase') if c.find('failure') is not None]
    errors = [c.get('classname') for c in root.iter('testcase') if c.find('error') is not None]
    assert failures == ['rmse_median'] and errors == ['ci_b']
    md = summary_markdown(report)
    assert 'REGRESSED' in md and '**FAIL**' in md and 'boom' in md


def test_a_deliberately_worse_setting_fails_and_junit_says_which_metric(tmp_path: Path) -> None:
    junit = tmp_path / 'junit.xml'
    code = main(
        [
            'regress',
            str(ROOT / 'pipelines' / 'ci_dark_circle.toml'),
            '--baseline',
            str(BASELINE),
            '--set',
            'evaluate.align=none',
            '--set',
            'slam.runs=1',
            '--out',
            str(tmp_path / 'out'),
            '--junit',
            str(junit),
        ]
    )
    assert code == 1
    root = ET.fromstring(junit.read_text())
    failed = {c.get('name') for c in root.iter('testcase') if c.find('failure') is not None}
    assert 'rmse_median' in failed


def test_a_baseline_of_other_pipelines_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = tmp_path / 'other.json'
    other.write_text(json.dumps({'pipelines': {'something_else': {'metrics': {}}}}))
    assert (
        main(
            [
                'regress',
                str(ROOT / 'pipelines' / 'ci_dark_circle.toml'),
                '--baseline',
                str(other),
                '--out',
                str(tmp_path / 'out'),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert 'ci_dark_circle' in err and '--update-baseline' in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize('existing', ['junit', 'report'])
def test_what_regress_would_write_over_is_refused_before_any_run_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], existing: str
) -> None:
    # Before: --junit and --summary were written over silently, and so was each report.
    junit, out = tmp_path / 'junit.xml', tmp_path / 'out'
    there = junit if existing == 'junit' else out / 'ci_dark_circle' / 'report.md'
    there.parent.mkdir(parents=True, exist_ok=True)
    there.write_text('kept')
    pipeline = str(ROOT / 'pipelines' / 'ci_dark_circle.toml')
    argv = ['regress', pipeline, '--baseline', str(BASELINE), '--out', str(out)]
    assert main([*argv, '--junit', str(junit)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f'thermbench regress: error: {there} exists; pass --force to replace it']
    assert there.read_text() == 'kept'
    assert not (out / 'ci_dark_circle' / 'runs').exists()
