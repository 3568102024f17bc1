"""``thermbench regress`` cannot pass a regression: failed runs, bad baselines, bad rules.

The failed run comes from a real ``thermbench regress`` with the binary backend and a
stand-in ``rgbd_tum``: a script that writes the sequence's ground truth with a few
millimetres of noise as its trajectory, and fails (as ORB-SLAM3 does when it crashes) on
the first invocation of those sharing its folder while a file ``fail_once`` is there.
"""

from __future__ import annotations

import json
import math
import stat
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from thermbench.cli.main import main
from thermbench.pipeline import expand
from thermbench.sim import SimOptions, simulate

ROOT = Path(__file__).parents[1]
BASELINE = ROOT / 'tests' / 'baselines' / 'ci.json'
CI_DARK = ROOT / 'pipelines' / 'ci_dark_circle.toml'

STAND_IN = f"""#!{sys.executable}
import os, random, sys
from pathlib import Path
vocabulary, settings, sequence, associations = sys.argv[1:5]
here = Path(__file__).parent
if (here / 'fail_once').exists():
    try:
        os.close(os.open(here / 'failed', os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        print('Segmentation fault (stand-in)', flush=True)
        sys.exit(139)
    except FileExistsError:
        pass
rng = random.Random(7)
lines = []
for line in Path(sequence, 'groundtruth.txt').read_text().splitlines():
    if line.strip() and not line.startswith('#'):
        t, *xyz, qx, qy, qz, qw = line.split()
        noisy = [f'{{float(v) + rng.gauss(0.0, 0.004):.6f}}' for v in xyz]
        lines.append(' '.join([t, *noisy, qx, qy, qz, qw]))
Path('CameraTrajectory.txt').write_text('\\n'.join(lines) + '\\n')
"""


@pytest.fixture(scope='module')
def gate(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with a small bag, the stand-in and a five-run pipeline that uses them."""
    root = tmp_path_factory.mktemp('gate')
    simulate(
        root / 'line.mcap',
        SimOptions('bright_line', duration_s=2.0, thermal_size=(160, 128), seed=3),
        fmt='mcap',
    )
    exe = root / 'bin' / 'rgbd_tum'
    exe.parent.mkdir()
    exe.write_text(STAND_IN)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    (root / 'gate.toml').write_text(
        '[pipeline]\nname = "gate"\n[input]\nbag = "line.mcap"\n'
        f'[slam]\nbackend = "binary"\norbslam3_bin = "{exe}"\nruns = 5\njobs = 2\n'
        'timeout = 120\n'
        '[regress]\nrmse_median = { better = "lower", tolerance = 0.01 }\n'
        'coverage_median = { better = "higher", tolerance = 0.05 }\n'
    )
    return root


def _fail_one_run(gate: Path, fail: bool) -> None:
    (gate / 'bin' / 'failed').unlink(missing_ok=True)
    flag = gate / 'bin' / 'fail_once'
    if fail:
        flag.touch()
    else:
        flag.unlink(missing_ok=True)


def _regress(gate: Path, baseline: Path, *extra: str) -> int:
    argv = ['regress', str(gate / 'gate.toml'), '--baseline', str(baseline)]
    return main([*argv, '--out', str(gate / 'out'), '--force', *extra])


def test_one_failed_run_of_five_fails_the_gate_unless_the_pipeline_allows_it(
    gate: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    baseline = tmp_path / 'baseline.json'
    _fail_one_run(gate, fail=False)
    assert _regress(gate, baseline, '--update-baseline') == 0
    capsys.readouterr()
    _fail_one_run(gate, fail=True)
    junit = tmp_path / 'junit.xml'
    # The four runs left agree with the baseline: only the failed run can fail the gate.
    assert _regress(gate, baseline, '--junit', str(junit)) == 1
    assert (gate / 'bin' / 'failed').exists()
    out = capsys.readouterr().out
    assert 'FAIL  gate' in out and 'runs_failed 1 vs baseline 0' in out
    passed = [line for line in out.splitlines() if line.startswith('PASS')]
    assert any('rmse_median' in line for line in passed)
    failed = {
        c.get('name')
        for c in ET.fromstring(junit.read_text()).iter('testcase')
        if c.find('failure') is not None
    }
    assert failed == {'runs_failed'}
    # A pipeline that says one failed run is acceptable passes.
    pipeline = gate / 'gate.toml'
    allowing = gate / 'allowing.toml'
    allowing.write_text(
        pipeline.read_text() + 'runs_failed = { better = "lower", tolerance = 1 }\n'
    )
    stored = json.loads(baseline.read_text())
    stored['pipelines']['gate']['metrics']['runs_failed'] = 0.0
    baseline.write_text(json.dumps(stored))
    _fail_one_run(gate, fail=True)
    argv = ['regress', str(allowing), '--baseline', str(baseline), '--out', str(gate / 'out')]
    argv.append('--force')  # the pipeline's report from the run before
    assert main(argv) == 0
    assert 'runs_failed 1 vs baseline 0' in capsys.readouterr().out


def test_update_baseline_rounds_by_one_rule_and_reproduces_its_file(
    gate: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _fail_one_run(gate, fail=False)
    first, second = tmp_path / 'first.json', tmp_path / 'second.json'
    assert _regress(gate, first, '--update-baseline') == 0
    assert _regress(gate, second, '--update-baseline') == 0
    assert first.read_text() == second.read_text()
    metrics = json.loads(first.read_text())['pipelines']['gate']['metrics']
    assert set(metrics) == {'rmse_median', 'coverage_median'}
    for value in metrics.values():
        assert value == float(f'{value:.4g}')
    assert 0 < metrics['rmse_median'] < 0.02
    assert 'RECORD gate' in capsys.readouterr().out
    # And the file checks against itself.
    assert _regress(gate, first) == 0


def test_update_baseline_records_nothing_when_a_run_failed(
    gate: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    baseline = tmp_path / 'baseline.json'
    baseline.write_text('{"pipelines": {}}\n')
    _fail_one_run(gate, fail=True)
    assert _regress(gate, baseline, '--update-baseline') == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'not updating the baseline' in err
    assert '1 of 5 ORB-SLAM3 runs failed' in err
    assert baseline.read_text() == '{"pipelines": {}}\n'


GOOD = {'rmse_median': 0.05, 'ok_fraction_median': 1.0, 'coverage_median': 0.95}


@pytest.mark.parametrize(
    ('content', 'needle'),
    [
        (b'[1, 2, 3]', 'has no "pipelines" table'),
        (b'{"pipelines": {"ci_dark_circle": "x"}}', 'pipelines.ci_dark_circle must be an object'),
        (
            b'{"pipelines": {"ci_dark_circle": {"metrics": null}}}',
            'pipelines.ci_dark_circle must be an object',
        ),
        (
            json.dumps(
                {'pipelines': {'ci_dark_circle': {'metrics': {**GOOD, 'rmse_median': 'abc'}}}}
            ).encode(),
            'ci_dark_circle rmse_median is "abc", not a number',
        ),
        (
            json.dumps(
                {'pipelines': {'ci_dark_circle': {'metrics': {**GOOD, 'rmse_median': math.nan}}}}
            ).encode(),
            'ci_dark_circle rmse_median is NaN, not a number',
        ),
        (
            json.dumps(
                {'pipelines': {'ci_dark_circle': {'metrics': {**GOOD, 'rmse_median': None}}}}
            ).encode(),
            'ci_dark_circle rmse_median is null, not a number',
        ),
        (
            json.dumps(
                {'pipelines': {'ci_dark_circle': {'metrics': {**GOOD, 'rmse_median': True}}}}
            ).encode(),
            'ci_dark_circle rmse_median is true, not a number',
        ),
        (
            json.dumps(
                {'pipelines': {'ci_dark_circle': {'metrics': {'rmse_median': 0.05}}}}
            ).encode(),
            'has no value for ci_dark_circle',
        ),
        (bytes(range(256)) * 4, 'is not text (not UTF-8)'),
        (b'{"pipelines": ', 'is not JSON'),
    ],
)
def test_a_baseline_of_the_wrong_form_is_one_line_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes, needle: str
) -> None:
    baseline = tmp_path / 'baseline.json'
    baseline.write_bytes(content)
    out = tmp_path / 'out'
    argv = ['regress', str(CI_DARK), '--baseline', str(baseline), '--out', str(out)]
    assert main([*argv, '--set', 'slam.runs=1']) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'Traceback' not in err
    assert needle in err and str(baseline) in err
    assert not out.exists()  # refused before the pipeline ran


def test_a_baseline_that_is_a_folder_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ['regress', str(CI_DARK), '--baseline', str(tmp_path), '--out', str(tmp_path / 'o')]
    for extra in ([], ['--update-baseline']):
        assert main([*argv, *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and 'is a directory' in err
    assert not (tmp_path / 'o').exists()


@pytest.mark.parametrize('update', [False, True])
def test_a_misspelt_metric_is_refused_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], update: bool
) -> None:
    pipeline = tmp_path / 'typo.toml'
    pipeline.write_text(
        CI_DARK.read_text()
        .replace('[regress]\nrmse_median', '[regress]\nrmse_mediam')
        .replace('../examples', str(ROOT / 'examples'))
    )
    baseline = tmp_path / 'baseline.json'
    argv = ['regress', str(pipeline), '--baseline', str(baseline), '--out', str(tmp_path / 'o')]
    assert main([*argv, *(['--update-baseline'] if update else [])]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert '[regress] rmse_mediam is not a metric this pipeline reports' in err
    assert 'did you mean rmse_median?' in err
    assert not baseline.exists() and not (tmp_path / 'o').exists()


@pytest.mark.parametrize(
    ('rule', 'needle'),
    [
        ('depth_abs_rel = { better = "lower", tolerance = 0.01 }', 'only with [convert] depth'),
        ('rmse_max = { better = "lower", tolerance = "abc" }', 'tolerance must be a number'),
        ('rmse_max = { better = "lower", relative = -1 }', 'relative must be a number'),
        ('rmse_max = { better = "less" }', 'must be a table like'),
    ],
)
def test_bad_regress_rules_are_refused_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], rule: str, needle: str
) -> None:
    pipeline = tmp_path / 'rule.toml'
    pipeline.write_text(
        f'[input]\nbag = "{ROOT / "examples" / "data" / "dark_circle.bag"}"\n[regress]\n{rule}\n'
    )
    argv = ['regress', str(pipeline), '--baseline', str(tmp_path / 'b.json'), '--out']
    assert main([*argv, str(tmp_path / 'o'), '--update-baseline']) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert not (tmp_path / 'o').exists()


def test_every_ci_pipeline_guards_failed_runs_and_the_worst_run() -> None:
    files = [f for f in sorted((ROOT / 'pipelines').glob('ci*.toml')) if f.name != 'ci.toml']
    assert {f.name for f in files} == {f.name for f in expand([ROOT / 'pipelines' / 'ci.toml'])}
    stored = json.loads(BASELINE.read_text())['pipelines']
    for path in files:
        rules = tomllib.loads(path.read_text())['regress']
        assert rules['runs_failed'] == {'better': 'lower', 'tolerance': 0}, path.name
        assert rules['rmse_max']['better'] == 'lower', path.name
        assert set(stored[path.stem]['metrics']) == set(rules), path.name
        assert stored[path.stem]['metrics']['runs_failed'] == 0


def test_the_committed_baseline_is_what_update_baseline_writes() -> None:
    text = BASELINE.read_text()
    stored = json.loads(text)
    for entry in stored['pipelines'].values():
        for value in entry['metrics'].values():
            assert value == float(f'{value:.4g}')
    assert text == json.dumps(stored, indent=2, sort_keys=True) + '\n'
