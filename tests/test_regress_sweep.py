"""``thermbench regress SWEEP``: each cell of a sweep file against a baseline, on Dask.

The slow tests run a tiny sweep (the first 4 s of the simulated bright_line recording,
aligned two ways: 2 cells sharing one convert, 2 repeats each) on a local cluster: once
to record the baseline, and once against a copy with one cell's value tightened (that
cell fails on that metric, the other passes).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from thermbench.cli.main import main
from thermbench.sweep import load_sweep

ROOT = Path(__file__).parents[1]
DATA = ROOT / 'examples' / 'data'
#: A 4 s clip's median of 2 runs moves by a few centimetres between sessions (ORB-SLAM3 is
#: not deterministic): the rule allows up to five times the recorded value, and the
#: tightened baseline (a hundredth of it) fails unless a run came out 20 times better.
SWEEP = f"""[pipeline]
name = "tiny"
[input]
bag = "{DATA / 'bright_line.bag'}"
[convert]
depth = "sensor"
end_s = 4.0
[slam]
backend = "embedded"
[sweep]
"evaluate.align" = ["se3", "sim3"]
repeats = 2
[regress]
rmse_median = {{ better = "lower", relative = 4.0 }}
ok_fraction_median = {{ better = "higher", tolerance = 0.5 }}
"""
SE3 = 'tiny[evaluate.align=se3]'
SIM3 = 'tiny[evaluate.align=sim3]'


def _sweep_file(folder: Path) -> Path:
    path = folder / 'tiny.toml'
    path.write_text(SWEEP)
    return path


def _regress(sweep: Path, baseline: Path, out: Path, *extra: str) -> int:
    return main([
        'regress', str(sweep), '--baseline', str(baseline), '--out', str(out),
        '--workers', '2', *extra,
    ])  # fmt: skip


@pytest.fixture(scope='module')
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """The tiny sweep, its baseline (recorded by ``--update-baseline``) and its results."""
    pytest.importorskip('pyorbslam3', reason='the orbslam3 extra is part of the test install')
    pytest.importorskip('distributed', reason='the sweep extra is part of the test install')
    folder = tmp_path_factory.mktemp('regress_sweep')
    sweep, baseline, out = _sweep_file(folder), folder / 'baseline.json', folder / 'out'
    assert _regress(sweep, baseline, out, '--update-baseline') == 0
    return sweep, baseline, out


def test_a_missing_cell_in_the_baseline_is_one_line_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = _sweep_file(tmp_path)
    assert [f'tiny[{c.label}]' for c in load_sweep(sweep).cells] == [SE3, SIM3]
    baseline = tmp_path / 'baseline.json'
    entry = {'file': 'tiny.toml', 'metrics': {'rmse_median': 0.05, 'ok_fraction_median': 1.0}}
    baseline.write_text(json.dumps({'pipelines': {SE3: entry}}))
    out = tmp_path / 'out'
    assert _regress(sweep, baseline, out) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1
    assert f'holds no results for {SIM3}' in err and '--update-baseline' in err
    assert not out.exists()  # no cluster started, nothing written


@pytest.mark.parametrize(
    ('argv', 'needle'),
    [
        (['{pipe}', '{sweep}'], 'is a sweep file: regress it alone'),
        (['{sweep}', '--set', 'slam.runs=2'], '--set slam.runs=2: not for a sweep file'),
        (['{pipe}', '--workers', '2'], "--workers runs a sweep file's cells"),
        (['{sweep}', '--workers', '0'], '--workers 0: give 1 or more'),
    ],
)
def test_flags_that_do_not_fit_a_sweep_file_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    names = {
        'pipe': str(ROOT / 'pipelines' / 'ci_bright_line.toml'),
        'sweep': str(_sweep_file(tmp_path)),
    }
    args = [a.format(**names) for a in argv]
    code = main(
        ['regress', *args, '--baseline', str(tmp_path / 'b.json'), '--out', str(tmp_path / 'out')]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and needle in err


@pytest.mark.slow
def test_update_baseline_records_every_cell_by_its_swept_values(
    recorded: tuple[Path, Path, Path],
) -> None:
    _, baseline, _ = recorded
    stored = json.loads(baseline.read_text())['pipelines']
    assert set(stored) == {SE3, SIM3}
    for entry in stored.values():
        assert entry['file'].endswith('tiny.toml')
        assert set(entry['metrics']) == {'rmse_median', 'ok_fraction_median'}
        assert 0 < entry['metrics']['rmse_median'] < 1


@pytest.mark.slow
def test_a_sweep_is_measured_anew_and_fails_only_the_tightened_cell(
    recorded: tuple[Path, Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # One sweep shows both: the cell checked against its own recorded values passes, the
    # cell whose baseline was tightened to a hundredth fails on that metric alone.
    sweep, baseline, out = recorded
    stored = json.loads(baseline.read_text())
    stored['pipelines'][SIM3]['metrics']['rmse_median'] /= 100
    tight = tmp_path / 'tight.json'
    tight.write_text(json.dumps(stored))
    junit, summary = tmp_path / 'junit.xml', tmp_path / 'summary.md'
    records = sorted((out / 'tiny' / 'runs').glob('*/r0?/record.json'))
    logs = [json.loads(r.read_text())['log'] for r in records]
    code = _regress(sweep, tight, out, '--junit', str(junit), '--summary', str(summary))
    text = capsys.readouterr().out
    assert code == 1, text
    failed = [line for line in text.splitlines() if line.startswith('FAIL')]
    assert len(failed) == 1 and SIM3 in failed[0] and 'rmse_median' in failed[0], text
    assert text.count('PASS') == 5  # 2 cells x (2 rules + runs_failed), less the one failed
    assert text.rstrip().endswith('REGRESSED')
    assert 'REGRESSED' in summary.read_text()
    root = ET.fromstring(junit.read_text())
    assert sorted(s.get('name') for s in root.findall('testsuite')) == [SE3, SIM3]
    failures = [
        (c.get('classname'), c.get('name'))
        for c in root.iter('testcase')
        if c.find('failure') is not None
    ]
    assert failures == [(SIM3, 'rmse_median')]
    # Measured anew: each run's record now names the log of a session of its own.
    assert len(records) == 4
    again = [json.loads(r.read_text())['log'] for r in records]
    assert all(a is not None and a != b for a, b in zip(again, logs, strict=True))
