"""``thermbench run PIPELINE``: checked pipeline files, the whole job, reuse of stages."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from thermbench.cli.main import main
from thermbench.errors import InputError
from thermbench.pipeline import load_pipeline, prepare

pytest.importorskip('pyorbslam3', reason='the orbslam3 extra is part of the test install')

ROOT = Path(__file__).parents[1]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / 'p.toml'
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ('text', 'needle'),
    [
        ('[input]\nbag = "x.bag"\n[slam]\nrunz = 3\n', "p.toml:4: unknown key 'runz' in [slam]"),
        ('[input]\nbag = "x.bag"\n[slam]\nruns = "three"\n', 'p.toml:4: [slam] runs must be int'),
        ('[input]\nbag = "x.bag"\n[slam]\nruns = true\n', 'p.toml:4: [slam] runs must be int'),
        ('[input]\nbag = "x.bag"\n[slma]\nruns = 3\n', 'unknown table [slma]'),
        ('[convert]\nrefine = "minmax"\n', 'needs bag'),
        ('[input\nbag = 1\n', 'not valid TOML'),
    ],
)
def test_bad_pipeline_files_name_the_file_line_and_key(
    tmp_path: Path, text: str, needle: str
) -> None:
    with pytest.raises(InputError) as err:
        load_pipeline(_write(tmp_path, text))
    assert needle in str(err.value)


def test_set_overrides_a_value_with_its_toml_type(tmp_path: Path) -> None:
    pipe = load_pipeline(
        _write(tmp_path, '[input]\nbag = "x.bag"\n[slam]\nruns = 3\n'),
        ['slam.runs=5', 'convert.refine=minmax'],
    )
    assert pipe.table('slam')['runs'] == 5
    assert pipe.table('convert')['refine'] == 'minmax'
    assert pipe.table('input')['bag'] == str((tmp_path / 'x.bag').resolve())
    with pytest.raises(InputError, match=r'TABLE\.KEY=VALUE'):
        load_pipeline(_write(tmp_path, '[input]\nbag = "x.bag"\n'), ['runs=5'])


def test_gt_extrinsics_is_a_file_beside_the_pipeline_or_identity(tmp_path: Path) -> None:
    text = '[input]\nbag = "x.bag"\n[convert]\ngt_extrinsics = "{}"\n'
    pipe = load_pipeline(_write(tmp_path, text.format('calib/link.yaml')))
    assert pipe.table('convert')['gt_extrinsics'] == str((tmp_path / 'calib/link.yaml').resolve())
    assert load_pipeline(_write(tmp_path, text.format('identity'))).table('convert') == {
        'gt_extrinsics': 'identity'
    }
    (tmp_path / 'x.bag').write_bytes(b'')
    with pytest.raises(InputError, match=r'\[convert\] gt_extrinsics .*link.yaml does not exist'):
        prepare(_write(tmp_path, text.format('calib/link.yaml')))


def test_the_shipped_pipelines_are_valid() -> None:
    from thermbench.sweep import load_sweep

    for path in sorted((ROOT / 'pipelines').glob('*.toml')):
        # A sweep file is a pipeline plus [sweep]; load_sweep checks every cell as one.
        load_sweep(path) if path.name.startswith('sweep_') else load_pipeline(path)


def test_demo_pipeline_runs_end_to_end_and_reuses_its_sequence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        'run',
        str(ROOT / 'pipelines' / 'demo.toml'),
        '--out',
        str(tmp_path),
        '--set',
        'slam.runs=2',
    ]
    assert main(argv) == 0
    first = capsys.readouterr().out
    assert 'sequence converted' in first
    out = tmp_path / 'demo'
    report = json.loads((out / 'report.json').read_text())
    # Every metric the plan promises ([regress] is checked against it) is measured.
    assert set(report['metrics']) == prepare(ROOT / 'pipelines' / 'demo.toml').metrics
    assert all(v is not None for v in report['metrics'].values())
    assert report['metrics']['ok_fraction_median'] > 0.9
    assert report['metrics']['rmse_median'] < 0.3
    md = (out / 'report.md').read_text()
    # The demo's report stands on its own: runs, spread, units, alignment, captions.
    rmse = report['summary']['rmse']
    assert rmse['n'] == 2 and report['runs_evaluated'] == 2 and len(report['runs']) == 2
    assert f'| Euclidean RMSE | m | {rmse["median"]:.4f} | {rmse["min"]:.4f}..' in md
    assert '| X RMSE | m |' in md and '| rotation RMSE | deg |' in md
    assert '| alignment | se3: rotation and translation fitted' in md
    assert '| image | thermal 160x128 px' in md and 'pyorbslam3' in md
    assert '| run_01 |' in md and '| run_02 |' in md
    assert 'not deterministic' in md and 'Coverage is the share' in md
    assert {Path(f['path']).suffix for f in report['figures']} == {'.png', '.pdf'}
    for fig in report['figures']:
        assert (out / fig['path']).stat().st_size > 10_000
        assert (f'({fig["path"]})' in md) == fig['path'].endswith('.png')  # no PDF in Markdown
    pngs = [f for f in report['figures'] if f['path'].endswith('.png')]
    # Each caption begins with the figure's own title, word for word (before: 'demo,
    # thermal 160x128, se3 alignment' under 'bright_line | ... | SE(3)-aligned').
    title = 'bright_line | demo: ORB-SLAM3 RGB-D on thermal 160x128, 2 runs | SE(3)-aligned'
    assert report['figure_title'] == title and report['sequence'] == 'bright_line'
    for n, fig in enumerate(pngs, 1):
        assert f'({fig["path"]})\n\n*Figure {n}. {title}: ' in md
    assert '\n\n\n' not in md
    assert json.loads((out / 'pipeline.json').read_text())['name'] == 'demo'
    mtime = (out / 'sequence' / 'rgb.txt').stat().st_mtime
    # A finished run's report is not replaced without --force (before: silently).
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [
        f'thermbench run: error: {out / "report.md"} exists (and 1 more of its outputs); pass '
        '--force to replace it'
    ]
    assert (out / 'report.md').read_text() == md
    assert main([*argv, '--force']) == 0
    assert 'sequence reused' in capsys.readouterr().out
    assert (out / 'sequence' / 'rgb.txt').stat().st_mtime == mtime
    # A changed [convert] converts again.
    assert main([*argv, '--force', '--set', 'convert.every=2']) == 0
    assert 'sequence converted' in capsys.readouterr().out


def test_a_failing_stage_is_named_and_earlier_stages_are_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pipeline = _write(
        tmp_path,
        f'[pipeline]\nname = "broken"\n[input]\nbag = '
        f'"{ROOT / "examples" / "data" / "dark_circle.bag"}"\n'
        '[slam]\nruns = 1\nset = ["Camera.width=999"]\n',
    )
    assert main(['run', str(pipeline), '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err
    assert 'Camera.width' in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / 'out' / 'broken' / 'sequence' / 'stage.json').is_file()


def test_compare_bright_suite_reports_rgbd_and_thermal_side_by_side(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ['run', str(ROOT / 'pipelines' / 'compare_bright.toml'), '--out', str(tmp_path)]
    assert main([*argv, '--set', 'slam.runs=1']) == 0
    printed = capsys.readouterr().out
    assert 'bright_rgbd:' in printed and 'bright_thermal:' in printed
    report = json.loads((tmp_path / 'compare_bright' / 'report.json').read_text())
    rgbd, thermal = report['pipelines']['bright_rgbd'], report['pipelines']['bright_thermal']
    for metrics in (rgbd, thermal):
        assert metrics['ok_fraction_median'] > 0.9
        assert metrics['rmse_median'] < 0.3
    # Each side ran on its own camera: the sequences differ in size and rate.
    cams = {
        name: json.loads((tmp_path / name / 'sequence' / 'thermbench.json').read_text())
        for name in ('bright_rgbd', 'bright_thermal')
    }
    assert cams['bright_rgbd']['image_camera']['width'] == 128
    assert cams['bright_thermal']['image_camera']['width'] == 160
    md = (tmp_path / 'compare_bright' / 'report.md').read_text()
    assert '| metric | unit | bright_rgbd: median (min..max) | bright_thermal: median' in md
    assert (
        f'| Euclidean RMSE | m | {rgbd["rmse_median"]:.4f} | {thermal["rmse_median"]:.4f} |' in md
    )
    assert '| item | bright_rgbd | bright_thermal |' in md and '| runs | 1 of 1 runs |' in md
    assert {Path(f['path']).suffix for f in report['figures']} == {'.png', '.pdf'}
    for fig in report['figures']:
        assert (tmp_path / 'compare_bright' / fig['path']).stat().st_size > 10_000
    pngs = [f for f in report['figures'] if f['path'].endswith('.png')]  # Markdown shows these
    # The figures name the sequence both members recorded (before: none), and their
    # captions begin with that title.
    title = 'bright_line | compare_bright: median run of each pipeline | SE(3)-aligned'
    assert report['figure_title'] == title
    for n, _ in enumerate(pngs, 1):
        assert f'*Figure {n}. {title}: ' in md
    assert f'*Figure {len(pngs) + 1}.' not in md
    assert report['members']['bright_thermal']['runs_evaluated'] == 1


def test_a_suite_draws_only_the_members_of_the_sequence_its_ground_truth_is_of(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: dark_circle's median run was drawn over bright_line's ground truth, under a
    # title naming no sequence.
    for name in ('bright_line', 'dark_circle'):
        (tmp_path / f'{name}.toml').write_text(
            f'[pipeline]\nname = "{name}_4s"\n[input]\nbag = '
            f'"{ROOT / "examples" / "data" / f"{name}.bag"}"\n'
            '[convert]\nend_s = 4.0\n[slam]\nruns = 1\n'
        )
    suite = tmp_path / 'two.toml'
    suite.write_text('[suite]\npipelines = ["bright_line.toml", "dark_circle.toml"]\n')
    assert main(['run', str(suite), '--out', str(tmp_path / 'out')]) == 0
    capsys.readouterr()
    report = json.loads((tmp_path / 'out' / 'two' / 'report.json').read_text())
    assert report['figure_title'].startswith('bright_line | two: median run of each pipeline | ')
    member = report['members']['bright_line_4s']['figure_title']
    assert member.startswith(
        'bright_line | bright_line_4s: ORB-SLAM3 RGB-D on thermal 160x128, 1 run |'
    )
    md = (tmp_path / 'out' / 'two' / 'report.md').read_text()
    assert 'Not drawn (recorded on other sequences): dark_circle_4s.' in md
    assert 'median run of each pipeline on bright_line; ground truth of bright_line_4s.' in md
    assert report['members']['dark_circle_4s']['sequence'] == 'dark_circle'


def test_a_suite_with_a_missing_member_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    suite = _write(tmp_path, '[suite]\npipelines = ["nothere.toml"]\n')
    assert main(['run', str(suite), '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'nothere.toml does not exist' in err


def test_a_model_depth_pipeline_reports_depth_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip('onnx', reason='the dev extra builds the fixture models with onnx')
    import onnx_fixtures as fx

    model = fx.affine(tmp_path / 'affine.onnx', width=80, height=64, gain=3.0, offset=1.0)
    pipeline = _write(
        tmp_path,
        f'[pipeline]\nname = "modeldepth"\n[input]\nbag = '
        f'"{ROOT / "examples" / "data" / "bright_line.bag"}"\n'
        f'[convert]\ndepth = "model"\nmodel = "{model}"\n[slam]\nruns = 1\n',
    )
    assert main(['run', str(pipeline), '--out', str(tmp_path / 'out')]) == 0
    out = tmp_path / 'out' / 'modeldepth'
    metrics = json.loads((out / 'report.json').read_text())['metrics']
    # The fixture's depth (3 x + 1 m of the normalised frame) is not the scene's.
    assert metrics['depth_abs_rel'] > 0.2 and 0 <= metrics['depth_a1'] <= 1
    md = (out / 'report.md').read_text()
    assert f'| predicted depth AbsRel | ratio | {metrics["depth_abs_rel"]:.4f} | - |' in md
    assert f'| depth source | model (model {model}) |' in md
    assert 'depth' in json.loads((out / 'report.json').read_text())['stages_s']
