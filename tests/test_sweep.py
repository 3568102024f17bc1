"""``thermbench sweep``'s file, cells and statistics, without a cluster (fast).

The runs themselves, on a real Dask cluster, are in ``test_sweep_cluster.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import wilcoxon

from thermbench.cli.main import main
from thermbench.errors import InputError
from thermbench.pipeline import convert_fingerprint, prepare
from thermbench.sweep import cell_stats, compare, holm, load_sweep

ROOT = Path(__file__).parents[1]
DATA = ROOT / 'examples' / 'data'
BASE = f"""[pipeline]
name = "s"
[input]
bag = "{DATA / 'bright_line.bag'}"
[convert]
end_s = 3.0
"""


def _sweep(tmp_path: Path, body: str) -> Path:
    path = tmp_path / 'sweep.toml'
    path.write_text(BASE + '[sweep]\n' + body)
    return path


@pytest.mark.parametrize(
    ('body', 'needle'),
    [
        ('"convert.refin" = ["clahe"]\n', "sweep.toml:8: [sweep] unknown key 'convert.refin'"),
        ('"convert.refine" = [3]\n', 'convert.refine: each value must be str, got 3'),
        ('"convert.refine" = "clahe"\n', 'convert.refine must be a list of values'),
        ('convert.refine = ["clahe"]\n', 'write a swept key in quotes'),
        ('"slam.runs" = [1, 2]\n', 'use repeats'),
        ('"convert.refine" = ["clahe"]\nrepeats = "3"\n', 'repeats must be int'),
        ('"convert.refine" = ["clahe"]\ncompare = "convert.depth"\n', 'is not swept'),
        ('"convert.refine" = ["clahe", "bogus"]\n', "cell convert.refine='bogus'"),
        ('repeats = 2\n', 'varies nothing'),
        ('"convert.refine" = ["clahe"]\nexclude = [{ "convert.refine" = "x" }]\n', 'not a swept'),
    ],
)
def test_bad_sweep_files_are_one_line_naming_the_file_and_key(
    tmp_path: Path, body: str, needle: str
) -> None:
    with pytest.raises(InputError) as err:
        load_sweep(_sweep(tmp_path, body))
    assert needle in str(err.value)
    assert '\n' not in str(err.value)


def test_a_bad_sweep_file_on_the_command_line_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _sweep(tmp_path, '"convert.refin" = ["clahe"]\n')
    assert main(['sweep', str(path), '--dry-run']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1
    assert "unknown key 'convert.refin'" in err


def test_dry_run_prints_the_cells_and_the_task_count_without_writing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _sweep(
        tmp_path,
        f'"input.bag" = ["{DATA / "bright_line.bag"}", "{DATA / "dark_circle.bag"}"]\n'
        '"convert.refine" = ["temporal", "clahe", "minmax"]\n'
        'repeats = 4\n'
        f'exclude = [{{ "input.bag" = "{DATA / "dark_circle.bag"}", '
        '"convert.refine" = "minmax" }]\n',
    )
    out = tmp_path / 'out'
    assert main(['sweep', str(path), '--dry-run', '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert text.count('cell ') == 5  # 2 x 3, less the one excluded
    assert 'dark_circle.bag, convert.refine=minmax' not in text
    # 5 converts (each cell its own sequence) + 5 cells x 4 repeats x (run + ate)
    assert '5 cells x 4 repeats = 20 runs, 5 converts: 45 tasks' in text
    assert not out.exists()


def test_cells_sharing_a_sequence_share_one_convert_with_the_pipelines_hash(
    tmp_path: Path,
) -> None:
    path = _sweep(tmp_path, '"slam.timeout" = [100.0, 200.0]\nrepeats = 2\n')
    sweep = load_sweep(path)
    assert len(sweep.cells) == 2
    assert len({c.key for c in sweep.cells}) == 2  # different [slam]: different cells
    assert len({c.sequence for c in sweep.cells}) == 1  # one sequence for both
    assert sweep.tasks == 1 + 2 * 2 * 2
    plan = prepare(path, extra=('sweep',))
    assert plan.bag is not None
    assert sweep.cells[0].sequence == convert_fingerprint(plan.bag, plan.convert)


def test_holm_matches_the_step_down_by_hand() -> None:
    # sorted: 0.01 * 3 = 0.03; 0.03 * 2 = 0.06; 0.04 * 1 = 0.04 -> kept monotone at 0.06
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.9]) == [1.0, 1.0]


def test_cell_statistics_are_seeded_and_the_interval_holds_the_median() -> None:
    values = [0.10, 0.12, 0.11, 0.30, 0.09, 0.13, 0.105]
    a = cell_stats(values, [1.0, 0.9, None], runs=9, seed=4)
    b = cell_stats(values, [1.0, 0.9, None], runs=9, seed=4)
    assert a == b
    assert a.median == pytest.approx(float(np.median(values)))
    assert a.q1 is not None and a.q3 is not None
    assert a.q1 <= a.median <= a.q3
    assert a.ci_low is not None and a.ci_high is not None
    assert min(values) <= a.ci_low <= a.median <= a.ci_high <= max(values)
    assert (a.ok, a.failed, a.tracked_median) == (7, 2, pytest.approx(0.95))
    empty = cell_stats([], [], runs=3, seed=0)
    assert (empty.median, empty.failed) == (None, 3)


def test_compare_pairs_cells_over_the_other_keys_and_holm_corrects(tmp_path: Path) -> None:
    bags = ', '.join(
        f'"{DATA / n}"' for n in ('bright_line.bag', 'dark_circle.bag', 'uav_corridor.bag')
    )
    path = _sweep(
        tmp_path,
        f'"input.bag" = [{bags}]\n"convert.refine" = ["temporal", "clahe", "minmax"]\n'
        'compare = "convert.refine"\n',
    )
    sweep = load_sweep(path)
    base = {'temporal': 0.1, 'clahe': 0.2, 'minmax': 0.1}
    medians = {}
    for n, cell in enumerate(sweep.cells):
        medians[cell.key] = base[cell.values['convert.refine']] + 0.01 * n
    medians[sweep.cells[-1].key] = None  # uav_corridor + minmax failed: that pair drops
    found = {(c.a, c.b): c for c in compare(sweep, medians)}
    assert set(found) == {('temporal', 'clahe'), ('temporal', 'minmax'), ('clahe', 'minmax')}
    pair = found[('temporal', 'clahe')]
    assert pair.pairs == 3
    assert pair.median_difference == pytest.approx(0.11)
    assert pair.p == pytest.approx(wilcoxon([0.11, 0.11, 0.11]).pvalue)
    assert found[('temporal', 'minmax')].pairs == 2
    tested = [
        found[k].p for k in (('temporal', 'clahe'), ('temporal', 'minmax'), ('clahe', 'minmax'))
    ]
    assert [found[k].p_holm for k in found] == pytest.approx(holm([p for p in tested if p]))
    # three pairs cannot reach 0.05 (the exact test's smallest p is 0.25): noise, said so
    assert not any(c.significant for c in found.values())


def test_the_cluster_table_is_checked_and_slurm_says_what_it_needs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = _sweep(tmp_path, '"convert.refine" = ["clahe"]\n[cluster]\nqueues = "normal"\n')
    with pytest.raises(InputError, match=r"sweep.toml:10: unknown key 'queues' in \[cluster\]"):
        load_sweep(bad)
    mistyped = _sweep(tmp_path, '"convert.refine" = ["clahe"]\n[cluster]\ncores = "4"\n')
    with pytest.raises(InputError, match=r"sweep.toml:10: \[cluster\] cores must be int, got '4'"):
        load_sweep(mistyped)
    none = _sweep(tmp_path, '"convert.refine" = ["clahe"]\n')
    assert main(['sweep', str(none), '--cluster', 'slurm', '--out', str(tmp_path / 'o')]) == 2
    assert 'needs a [cluster] table' in capsys.readouterr().err
    good = _sweep(
        tmp_path, '"convert.refine" = ["clahe"]\n[cluster]\nqueue = "normal"\ncores = 4\n'
    )
    assert load_sweep(good).cluster == {'queue': 'normal', 'cores': 4}
    try:
        import dask_jobqueue  # noqa: F401
    except ImportError:
        assert main(['sweep', str(good), '--cluster', 'slurm', '--out', str(tmp_path / 'o')]) == 2
        err = capsys.readouterr().err
        assert err.count('\n') == 1
        assert "pip install 'thermbench[sweep,slurm]'" in err


@pytest.mark.parametrize('command', ['run', 'regress'])
def test_a_sweep_file_given_as_a_pipeline_says_which_commands_take_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    sweep = ROOT / 'pipelines' / 'sweep_ci.toml'
    suite = tmp_path / 'suite.toml'
    suite.write_text(f'[suite]\npipelines = ["{sweep}"]\n')
    argv = [command, str(suite if command == 'regress' else sweep)]
    if command == 'regress':
        argv += ['--baseline', str(tmp_path / 'b.json')]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1
    assert f'{sweep} is a sweep file ([sweep] table), not a pipeline' in err
    assert f'thermbench sweep {sweep}' in err and f'thermbench regress {sweep}' in err
