"""``thermbench regress PIPELINE... --baseline FILE``: fail when a metric gets worse."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from thermbench.cli.flags import examples
from thermbench.errors import InputError


def register(sub: Any) -> None:
    """Add the ``regress`` subcommand."""
    p: argparse.ArgumentParser = sub.add_parser(
        'regress',
        help='run pipelines and fail when a metric regressed against a baseline',
        description='Run each pipeline, compare each metric its [regress] table names with '
        'the baseline, within its tolerance, and exit 1 when one got worse (or a run failed). '
        'A suite file stands for the pipelines it lists. --update-baseline records the '
        'results instead.',
        epilog=examples(
            'thermbench regress pipelines/ci_bright_line.toml --baseline my_baseline.json '
            '--update-baseline --set slam.runs=1',
            'thermbench regress pipelines/ci_bright_line.toml --baseline my_baseline.json '
            '--set slam.runs=1 --junit junit.xml --summary summary.md --force',
        ),
    )
    p.add_argument(
        'pipelines',
        metavar='PIPELINE',
        type=Path,
        nargs='+',
        help='pipeline or suite files, each with a [regress] table',
    )
    p.add_argument(
        '--baseline',
        type=Path,
        required=True,
        metavar='FILE',
        help='the recorded results to compare with (JSON, as --update-baseline writes it)',
    )
    p.add_argument(
        '--update-baseline',
        action='store_true',
        help='record the results as the new baseline (after a deliberate change), each '
        'to 4 significant digits; refused when a run failed or a metric was not measured',
    )
    p.add_argument('--junit', type=Path, metavar='FILE', help='write JUnit XML')
    p.add_argument('--summary', type=Path, metavar='FILE', help='write a Markdown summary')
    p.add_argument(
        '--force',
        action='store_true',
        help="replace the pipelines' reports in --out and the --junit and --summary files "
        '(without it, any of them already there is refused before a pipeline runs)',
    )
    p.add_argument(
        '--set',
        dest='overrides',
        action='append',
        default=[],
        metavar='TABLE.KEY=VALUE',
        help='override a value in every pipeline',
    )
    p.add_argument(
        '--out',
        type=Path,
        default=Path('out/regress'),
        metavar='DIR',
        help='where the pipelines write their results (default %(default)s)',
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run, print the table, write the reports; 1 when anything regressed."""
    from thermbench.io.paths import refuse_existing, write_atomic
    from thermbench.regress import junit_xml, regress, summary_markdown

    refuse_existing([p for p in (args.junit, args.summary) if p is not None], force=args.force)
    report = regress(
        args.pipelines,
        baseline=args.baseline,
        overrides=args.overrides,
        out_root=args.out,
        update=args.update_baseline,
        force=args.force,
    )
    if args.update_baseline:
        for name, metrics in report.metrics.items():
            for metric, value in metrics.items():
                print(f'RECORD {name:24s} {metric} {value}')
    else:
        for c in report.checks:
            print(f'{"PASS" if c.passed else "FAIL"}  {c.pipeline:24s} {c.message}')
    for name, error in report.errors.items():
        print(f'ERROR {name:24s} {error}')
    for path, text in ((args.junit, junit_xml(report)), (args.summary, summary_markdown(report))):
        if path is not None:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                write_atomic(path, text)
            except OSError as err:
                msg = f'cannot write {path}: {err.strerror or err}'
                raise InputError(msg) from None
    if args.update_baseline:
        print(f'baseline written: {args.baseline}')
        return 0
    print('passed' if report.passed else 'REGRESSED')
    return 0 if report.passed else 1
