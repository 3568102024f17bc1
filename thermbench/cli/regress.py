"""``thermbench regress PIPELINE... | SWEEP --baseline FILE``: fail when a metric gets worse."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from thermbench.cli.flags import examples
from thermbench.errors import InputError

if TYPE_CHECKING:
    from thermbench.regress import RegressReport


def register(sub: Any) -> None:
    """Add the ``regress`` subcommand."""
    p: argparse.ArgumentParser = sub.add_parser(
        'regress',
        help='run pipelines and fail when a metric regressed against a baseline',
        description='Run each pipeline, compare each metric its [regress] table names with '
        'the baseline, within its tolerance, and exit 1 when one got worse (or a run failed). '
        'A suite file stands for the pipelines it lists. A sweep file (given alone) runs '
        'its cells on Dask, as thermbench sweep does, and checks each cell with its '
        '[regress] table. --update-baseline records the results instead.',
        epilog=examples(
            'thermbench regress pipelines/ci_bright_line.toml --baseline my_baseline.json '
            '--update-baseline --set slam.runs=1',
            'thermbench regress pipelines/ci_bright_line.toml --baseline my_baseline.json '
            '--set slam.runs=1 --junit junit.xml --summary summary.md --force',
        )
        + '  (a sweep file, alone, the same way: thermbench regress pipelines/sweep_ci.toml '
        '--baseline sweep.json --workers 2, after a first run with --update-baseline)\n',
    )
    p.add_argument(
        'pipelines',
        metavar='PIPELINE',
        type=Path,
        nargs='+',
        help='pipeline or suite files, each with a [regress] table; or one sweep file',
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
    p.add_argument(
        '--workers',
        type=int,
        metavar='N',
        help='a sweep file: local cluster of N single-threaded worker processes (default: one '
        'per core)',
    )
    p.add_argument(
        '--scheduler',
        metavar='tcp://HOST:PORT',
        help='a sweep file: run on an existing Dask scheduler (default: '
        'DASK_SCHEDULER_ADDRESS, else a local cluster)',
    )
    p.set_defaults(run=run)


def _report(args: argparse.Namespace) -> RegressReport:
    """Regress the pipelines, or the one sweep file, after checking the flags fit them."""
    from thermbench.pipeline import is_sweep
    from thermbench.regress import regress, regress_sweep

    sweeps = [p for p in args.pipelines if is_sweep(p)]
    if not sweeps:
        if args.workers is not None or args.scheduler:
            flag = '--workers' if args.workers is not None else '--scheduler'
            msg = f"{flag} runs a sweep file's cells; {args.pipelines[0]} is not a sweep file"
            raise InputError(msg)
        return regress(
            args.pipelines,
            baseline=args.baseline,
            overrides=args.overrides,
            out_root=args.out,
            update=args.update_baseline,
            force=args.force,
        )
    if len(args.pipelines) > 1:
        msg = (
            f'{sweeps[0]} is a sweep file: regress it alone (thermbench regress '
            f'{sweeps[0]} --baseline FILE), and the pipelines in a call of their own'
        )
        raise InputError(msg)
    if args.overrides:
        msg = (
            f'--set {args.overrides[0]}: not for a sweep file; its cells are its [sweep] '
            "table, edit that (or the file's tables)"
        )
        raise InputError(msg)
    if args.workers is not None and args.workers < 1:
        msg = f'--workers {args.workers}: give 1 or more'
        raise InputError(msg)
    return regress_sweep(
        sweeps[0],
        baseline=args.baseline,
        out_root=args.out,
        update=args.update_baseline,
        workers=args.workers,
        scheduler=args.scheduler or os.environ.get('DASK_SCHEDULER_ADDRESS'),
    )


def run(args: argparse.Namespace) -> int:
    """Run, print the table, write the reports; 1 when anything regressed."""
    from thermbench.io.paths import refuse_existing, write_atomic
    from thermbench.regress import junit_xml, summary_markdown

    refuse_existing([p for p in (args.junit, args.summary) if p is not None], force=args.force)
    report = _report(args)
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
