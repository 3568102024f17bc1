"""evaluation/report.py: the one home of result tables, number cells and ATE JSON/CSV."""

from __future__ import annotations

import ast
from pathlib import Path

from thermbench.evaluation import report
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


def test_pipeline_report_rows_add_depth_only_where_depth_was_predicted() -> None:
    plain = report.pipeline_markdown(
        'p', description='d', source='s', metrics={'rmse_median': 0.5}, figures=[], stages_s={}
    )
    assert '| Euclidean RMSE | 0.5000 |' in plain and 'depth' not in plain
    deep = report.metric_rows({'depth_abs_rel': 0.1})
    assert deep[-3:] == list(report.DEPTH_ROWS)


def test_regress_summary_is_a_markdown_table_from_the_shared_helper() -> None:
    checks = [Check('p', 'rmse_median', None, 0.25, 0.03, 'lower', False, 'gone')]
    md = summary_markdown(RegressReport(checks=checks, errors={'q': 'boom'}))
    assert '| p | rmse_median | - | 0.25 | **FAIL** | gone |' in md
    assert '| q | (run) | - | - | **ERROR** | boom |' in md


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
