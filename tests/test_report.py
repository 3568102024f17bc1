"""evaluation/report.py: the one home of result tables, number cells and ATE JSON/CSV."""

from __future__ import annotations

import ast
import json
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np

from thermbench.evaluation import report
from thermbench.evaluation.plots import FIGURES
from thermbench.evaluation.trajectory import SessionAte, Trajectory, ate, summarise
from thermbench.regress import Check, RegressReport, summary_markdown

PACKAGE = Path(report.__file__).resolve().parents[1]


def test_markdown_table_has_head_rule_and_one_line_per_row() -> None:
    table = report.markdown_table(['a', 'b'], [['1', '2'], ['3', '-']])
    assert table == '| a | b |\n|---|---|\n| 1 | 2 |\n| 3 | - |'


def test_number_says_missing_as_a_dash_and_formats_the_rest() -> None:
    assert report.number(None) == '-'
    assert report.number(0.123456) == '0.1235'
    assert report.number(1234567.0, '{:.4g}') == '1.235e+06'
    assert report.seconds(12.345) == '12.3 s'


def _session(noise_m: tuple[float, ...] = (0.01, 0.03, 0.02), gap: bool = False) -> SessionAte:
    """Real ``ate`` results of noisy copies of one trajectory, as a session of runs."""
    n = 200
    s = np.arange(n) * 0.05
    xyz = np.c_[np.sin(0.6 * s), 0.5 * np.cos(0.4 * s), 0.2 * np.sin(1.1 * s) + 1.0]
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    gt = Trajectory(1.7e9 + s, xyz, quat, 'gt')
    keep = np.r_[0:90, 100:n] if gap else np.arange(n)
    runs = []
    for i, sigma in enumerate(noise_m, 1):
        noisy = xyz + np.random.default_rng(i).normal(0, sigma, xyz.shape)
        est = Trajectory(gt.stamps_s[keep], noisy[keep], quat[keep], f'run_{i:02d}')
        runs.append(ate(groundtruth=gt, estimate=est, align='se3', label=f'run_{i:02d}'))
    return SessionAte(
        Path('runs/sequence/s'),
        runs,
        [],
        summarise(runs),
        runs_total=len(runs),
        headline=runs,
    )


def _demo_like(session: SessionAte, **extra: object) -> report.PipelineReport:
    first, last = 1.7e9, 1.7e9 + 199 * 0.05
    fields: dict[str, object] = {
        'setup': [('bag', 'x.bag'), ('refiner', 'temporal'), ('depth source', 'sensor')],
        'versions': {'thermbench': '0', 'pyorbslam3': '1'},
        'evaluate': {'align': 'se3', 'map': 'largest', 'max_dt': 0.01},
        'session': session,
        'metrics': {'rmse_median': session.summary['rmse'].median, 'maps_max': 1.0},
        'figures': [f'figures/{name}.png' for name in FIGURES],
        'groundtruth_s': (first, last),
        'image': 'thermal 160x128',
        'image_px': (160, 128),
        'sequence': 'bright_line',
        **extra,
    }
    return report.PipelineReport('demo', **fields)  # type: ignore[arg-type]


def test_a_pipeline_report_says_runs_spread_units_alignment_and_captions() -> None:
    # Before: the median alone, units on rotation only, no alignment, no captions.
    session = _session()
    md = report.pipeline_markdown(_demo_like(session))
    rmse = session.summary['rmse']
    assert 'median over 3 of 3 runs' in md
    assert f'| Euclidean RMSE | m | {rmse.median:.4f} | {rmse.min:.4f}..{rmse.max:.4f} |' in md
    for label, unit in (('X RMSE', 'm'), ('Euclidean max', 'm'), ('rotation RMSE', 'deg'),
                        ('coverage', '%'), ('frames tracked OK', '%')):  # fmt: skip
        assert f'| {label} | {unit} |' in md
    assert 'se3: rotation and translation fitted' in md
    # One row per run, with units in the head.
    assert '| run | poses matched (count) | coverage (%) |' in md
    assert all(f'| run_0{i} | 200 |' in md for i in (1, 2, 3))
    # A caption under every figure, naming the sequence, the pipeline and the alignment.
    for n, name in enumerate(FIGURES, 1):
        assert f'![{name}](figures/{name}.png)\n\n*Figure {n}. bright_line | demo | SE(3)-al' in md
    assert 'not deterministic' in md and 'slam.runs' in md and '160x128 pixels' in md
    # No description: no empty paragraph.
    assert '\n\n\n' not in md


def test_a_caption_begins_with_the_title_its_figure_carries_word_for_word() -> None:
    # Before: the title read 'bright_line | demo: ORB-SLAM3 RGB-D on thermal, 3 runs |
    # SE(3)-aligned' and its caption 'demo, thermal 160x128, se3 alignment'.
    session = _session()
    made_by = f'demo: {report.slam_name("rgbd", "thermal 160x128")}, 3 runs'
    title = report.figure_title('bright_line', made_by, session.runs)
    assert title == 'bright_line | demo: ORB-SLAM3 RGB-D on thermal 160x128, 3 runs | SE(3)-aligned'
    titled = _demo_like(session, title=title)
    md = report.pipeline_markdown(titled)
    for n, name in enumerate(FIGURES, 1):
        assert f'(figures/{name}.png)\n\n*Figure {n}. {title}: ' in md
    data = report.pipeline_json(titled)
    assert data['figure_title'] == title and data['sequence'] == 'bright_line'
    assert all(f['caption'].startswith(f'{title}: ') for f in data['figures'])
    # A suite's captions begin with its comparison figures' title too.
    suite_title = report.figure_title('bright_line', 's: median run of each pipeline', session.runs)
    figures = ['figures/trajectory_top.png']
    md = report.suite_markdown('s', description='', source='src', members=[titled],
                               links=[('demo', 'demo/report.md')], figures=figures,
                               title=suite_title)  # fmt: skip
    assert f'*Figure 1. {suite_title}: Top view' in md
    caption = report.suite_json('s', [titled], figures, suite_title)['figures'][0]['caption']
    assert caption.startswith(f'{suite_title}: Top view')


def test_every_figure_the_plots_write_has_its_own_caption() -> None:
    assert set(FIGURES) <= set(report.CAPTIONS)


def test_coverage_below_tracked_is_explained_by_the_time_without_poses() -> None:
    md = report.pipeline_markdown(_demo_like(_session(gap=True)))
    # 10 poses missing in the middle: 0.55 s between two poses, 11 periods.
    assert "of the ground truth's 9.95 s, 0.00 s before the first pose, 0.00 s after the " in md
    assert '0.55 s in 1 gap(s) between poses' in md


def test_one_run_says_its_spread_is_not_measured() -> None:
    md = report.pipeline_markdown(_demo_like(_session((0.02,))))
    assert 'One run' in md and 'slam.runs' in md
    assert '| Euclidean RMSE | m |' in md and '| - |' in md


def test_report_json_holds_what_the_markdown_says() -> None:
    session = _session()
    data = json.loads(json.dumps(report.pipeline_json(_demo_like(session))))
    assert [r['run'] for r in data['runs']] == ['run_01', 'run_02', 'run_03']
    assert data['runs'][1]['rmse'] == session.runs[1].translation.rmse
    assert data['summary']['rmse'] == {'label': 'Euclidean RMSE', 'unit': 'm',
                                       **asdict(session.summary['rmse'])}  # fmt: skip
    assert data['units']['rot_rmse_deg'] == 'deg' and data['units']['coverage'] == '%'
    assert data['alignment']['methods'] == ['se3']
    assert data['versions'] == {'thermbench': '0', 'pyorbslam3': '1'}
    assert data['runs_evaluated'] == 3 == data['runs_total']
    assert all(
        f['caption'].startswith('bright_line | demo | SE(3)-aligned: ') for f in data['figures']
    )
    assert data['reading'] in report.pipeline_markdown(_demo_like(session))


def test_depth_rows_only_where_depth_was_predicted() -> None:
    plain = report.pipeline_markdown(_demo_like(_session()))
    assert 'depth AbsRel' not in plain
    deep = _demo_like(_session(), metrics={'depth_abs_rel': 0.1, 'depth_rmse': 0.5})
    assert '| predicted depth AbsRel | ratio | 0.1000 | - |' in report.pipeline_markdown(deep)


def test_a_suite_report_has_each_pipeline_side_by_side_with_the_same_rows() -> None:
    a, b = _demo_like(_session()), _demo_like(_session((0.2, 0.25, 0.3)))
    b = report.PipelineReport(**{**asdict_shallow(b), 'name': 'other'})
    md = report.suite_markdown('s', description='', source='src', members=[a, b],
                               links=[('demo', 'demo/report.md')], figures=[])  # fmt: skip
    assert '| item | demo | other |' in md and '| runs | 3 of 3 runs | 3 of 3 runs |' in md
    assert '| metric | unit | demo: median (min..max) | other: median (min..max) |' in md
    single = report.pipeline_markdown(a)
    rows = [line.split(' | ')[0] for line in single.splitlines() if line.startswith('| ')]
    for label in (m.label for m in report.ATE_METRICS):
        assert f'| {label} |' in md and f'| {label}' in rows
    assert 'demo is lower and its runs never reach' in md


def asdict_shallow(r: report.PipelineReport) -> dict[str, object]:
    return {f.name: getattr(r, f.name) for f in fields(r)}


def test_regress_summary_is_a_markdown_table_from_the_shared_helper() -> None:
    checks = [Check('p', 'rmse_median', None, 0.25, 0.03, 'lower', False, 'gone')]
    md = summary_markdown(RegressReport(checks=checks, errors={'q': 'boom'}))
    assert '| p | rmse_median | m | - | 0.25 | **FAIL** | gone |' in md
    assert '| q | (run) | - | - | - | **ERROR** | boom |' in md
    said = RegressReport(checks=checks, reports={'p': Path('out/p/report.md')})
    assert 'the spread: `out/p/report.md`.' in summary_markdown(said)
    assert report.unit_of('ok_fraction_median') == '%' and report.unit_of('runs_failed') == 'count'


def _defines(path: Path, names: set[str]) -> set[str]:
    tree = ast.parse(path.read_text())
    found = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    found |= {
        t.id
        for n in ast.walk(tree)
        if isinstance(n, ast.Assign)
        for t in n.targets
        if isinstance(t, ast.Name)
    }
    return found & names


def test_no_other_module_formats_ate_results_or_pipeline_rows() -> None:
    # Before: cli/ate.py held the table and the JSON/CSV, pipeline.py the row table.
    moved = {'format_table', '_result_json', '_csv', '_COLUMNS', '_AXIS_ROWS', '_DEPTH_ROWS'}
    for module in ('cli/ate.py', 'pipeline.py', 'regress.py'):
        assert not _defines(PACKAGE / module, moved), module


def test_the_sweep_figures_have_captions_of_their_own() -> None:
    md = report.figures_markdown(['figures/ate_per_cell.png'], 'each cell', 'Sweep s')
    assert md.startswith('![ate_per_cell](figures/ate_per_cell.png)\n\n*Figure 1. Sweep s: ')
    assert 'ATE RMSE (metres) of each cell over its runs' in md
    assert 'of x.' in report.caption('figures/new_figure.png', 'x')  # one not known yet
