"""``thermbench run PIPELINE``: a pipelines/*.toml experiment, end to end."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from thermbench.cli.flags import examples

if TYPE_CHECKING:
    from thermbench.pipeline import PipelineResult


def register(sub: Any) -> None:
    """Add the ``run`` subcommand."""
    p: argparse.ArgumentParser = sub.add_parser(
        'run',
        help='run a pipeline file (or a suite of them): convert, run-slam, ate, report',
        description='Run a declarative pipeline (pipelines/*.toml) and write its report. '
        'The converted sequence is reused when the bag and [convert] did not change. A suite '
        'file ([suite] pipelines = [...]) runs each and writes a report comparing them. On a '
        'terminal, each stage and its progress show on stderr (--quiet: none).',
        epilog=examples(
            'thermbench run pipelines/ci_bright_line.toml --set slam.runs=1',
            'thermbench run pipelines/ci_bright_line.toml --set slam.runs=1 --force',
        ),
    )
    p.add_argument(
        'pipeline',
        metavar='PIPELINE',
        type=Path,
        help='a pipeline or suite file (docs/pipelines.md lists every table and key)',
    )
    p.add_argument(
        '--set',
        dest='overrides',
        action='append',
        default=[],
        metavar='TABLE.KEY=VALUE',
        help='override a value, e.g. slam.runs=5',
    )
    p.add_argument(
        '--out',
        type=Path,
        default=Path('out'),
        metavar='DIR',
        help='where pipeline results go (default out/); never a folder that is, holds or lies '
        'inside the bag or another file the pipeline reads',
    )
    p.add_argument(
        '--force',
        action='store_true',
        help="replace a finished run's report.md, report.json and figures (without it they "
        'are refused; a run that failed resumes without it; the sequence is reused either way '
        'when the bag and [convert] did not change)',
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run a pipeline (or each pipeline of a suite) and say where the report is."""
    from thermbench.pipeline import load_pipeline, run_pipeline, run_suite

    if 'suite' in load_pipeline(args.pipeline, args.overrides).tables:
        suite = run_suite(
            args.pipeline, overrides=args.overrides, out_root=args.out, force=args.force
        )
        for member in suite.members:
            _print_result(member)
        print(f'comparison: {suite.report_md}')
        return 0
    result = run_pipeline(
        args.pipeline, overrides=args.overrides, out_root=args.out, force=args.force
    )
    _print_result(result)
    print(f'report: {result.report_md}')
    return 0


def _print_result(result: PipelineResult) -> None:
    rmse, ok = result.metrics.get('rmse_median'), result.metrics.get('ok_fraction_median')
    times = ', '.join(f'{k} {v:.1f} s' for k, v in result.stage_s.items())
    print(
        f'{result.out_dir.name}: ATE RMSE (median) '
        f'{"-" if rmse is None else f"{rmse:.3f} m"}, tracked '
        f'{"-" if ok is None else f"{ok:.0%}"}; sequence '
        f'{"reused" if result.reused_sequence else "converted"}; {times}'
    )
