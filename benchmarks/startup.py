"""Time how fast ``thermbench --version`` and ``thermbench COMMAND --help`` start.

Run: ``.venv/bin/python benchmarks/startup.py [--runs N] [--base DIR]``. Each command runs
N times in a fresh interpreter, round-robin with ``python -c pass`` (the interpreter's own
start, measured in the same run), and the table gives the median wall time of each, the
median less the bare start, the fastest run, the median CPU time (user + system: what a
quiet machine's wall time comes close to) and the load average before and after (a loaded
machine makes wall times larger; compare rows of one run, not numbers across machines).
``--base DIR`` also times another source tree (e.g. a checkout before a change), run as
``PYTHONPATH=DIR python -m thermbench``, round-robin with the same commands.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

from thermbench.cli.main import build_parser


def commands() -> list[list[str]]:
    """``--version``, ``--help`` and every command's ``--help`` (as argv after thermbench)."""
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return [['--version'], ['--help'], *([name, '--help'] for name in sub.choices)]


def timed(argv: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of one run of ``argv``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    # From a neutral folder: `python -m` puts the working directory first on sys.path, so
    # run from a checkout it would time that checkout whatever PYTHONPATH says.
    subprocess.run(
        argv,
        env=env,
        cwd=tempfile.gettempdir(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        check=True,
    )
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=7, help='runs of each command (default 7)')
    parser.add_argument('--base', metavar='DIR', help='also time this source tree')
    args = parser.parse_args()
    here = dict(os.environ)
    trees = {'thermbench': here}
    if args.base:
        trees['base'] = {**here, 'PYTHONPATH': args.base}
    jobs: list[tuple[str, str, list[str], dict[str, str]]] = [
        ('python -c pass', '', [sys.executable, '-c', 'pass'], here)
    ]
    for cmd in commands():
        for tree, env in trees.items():
            argv = [sys.executable, '-m', 'thermbench', *cmd]
            jobs.append((f'thermbench {" ".join(cmd)}', tree, argv, env))
    load_before = os.getloadavg()
    times: dict[tuple[str, str], list[tuple[float, float]]] = {
        (name, tree): [] for name, tree, _, _ in jobs
    }
    for _ in range(args.runs):
        for name, tree, argv, env in jobs:
            times[name, tree].append(timed(argv, env))
    load_after = os.getloadavg()
    bare = statistics.median(w for w, _ in times['python -c pass', ''])
    width = max(len(name) for name, _, _, _ in jobs)
    print(f'{"command":{width}}  {"tree":10}  median s  minus bare s  min s  median CPU s')
    for (name, tree), ts in times.items():
        median = statistics.median(w for w, _ in ts)
        cpu = statistics.median(c for _, c in ts)
        print(
            f'{name:{width}}  {tree or "-":10}  {median:8.3f}  {median - bare:12.3f}  '
            f'{min(w for w, _ in ts):5.3f}  {cpu:12.3f}'
        )
    print(
        f'{args.runs} runs each, round-robin; {sys.executable}; load average (1, 5, 15 min) '
        f'before {", ".join(f"{x:.2f}" for x in load_before)}, after '
        f'{", ".join(f"{x:.2f}" for x in load_after)}; {os.cpu_count()} CPUs'
    )


if __name__ == '__main__':
    main()
