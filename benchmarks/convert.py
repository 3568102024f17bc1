"""Conversion speed: thermbench against the same work done in one thread, in one run.

    python benchmarks/convert.py [--duration 10] [--resolution 640x512] [--repeat 1]
                                 [--stages] [--workers-scaling] [--memory] [--cache DIR]

Simulates a ``uav_corridor`` bag (MCAP, thermal 640x512 and RGB-D 640x480 at 30 Hz, mocap
at 120 Hz; cached by its parameters, since simulating takes minutes), then converts it
with sensor depth, each conversion in a fresh child process:

- ``thermbench``: ``convert_bag`` with its defaults (temporal refinement in the reading
  thread, ground truth; each frame's depth registered into the thermal camera and its
  PNGs encoded on one of two worker threads);
- ``sequential``: the same ``convert_bag`` with ``workers=0``: the same functions do the
  same work in one thread, one frame after another (the reference the threads are
  measured against). Its sequence is checked to be byte for byte thermbench's (all but
  ``thermbench.json``'s wall time and path).

Prints frames written per second of each, their ratio, CPU per frame, the CPU of the
busiest thread per frame, system time, minor page faults, peak RSS, and the machine's
load (``os.getloadavg``) beside every run: the ratio, taken in one run, means more than
the absolute numbers on a loaded machine.
On a machine loaded past its cores no thread overlap shows in wall time, so each run also
gives the rate its CPU allows on two idle cores: frames / max(busiest thread, CPU / 2),
an upper bound that perfect overlap would reach. ``--stages`` adds CPU per written frame
by stage (cumulative CPU time of the stage's function in a profiled sequential run; the
profiler adds a little to the stages with many Python calls, bag reading most).
``--workers-scaling`` adds thermbench with ``--workers 1`` and ``2`` (frames on one
worker thread, then on two). ``--memory`` adds a thermbench run on a bag twice as long,
to show peak memory flat in bag length.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, os, resource, sys, threading, time
from pathlib import Path
from thermbench.convert import ConvertOptions, convert_bag
bag, out, workers, profile = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
opts = ConvertOptions(workers=workers)
load = os.getloadavg()[0]
# CPU seconds of every thread, sampled (pool threads are gone by the end): the busiest
# one bounds the frame rate whatever the number of cores.
ticks, threads, before, done = os.sysconf('SC_CLK_TCK'), {}, {}, threading.Event()
def sample():
    for tid in os.listdir('/proc/self/task'):
        try:
            fields = open(f'/proc/self/task/{tid}/stat').read().rpartition(')')[2].split()
        except OSError:
            continue
        threads[tid] = (int(fields[11]) + int(fields[12])) / ticks
def monitor():
    while not done.wait(0.2):
        sample()
if os.path.isdir('/proc/self/task'):
    sample()
    before = dict(threads)  # the imports' CPU, not the conversion's
    threading.Thread(target=monitor, daemon=True).start()
start, cpu = time.perf_counter(), time.process_time()
if profile:
    import cProfile
    prof = cProfile.Profile(time.thread_time)  # CPU: the sequential run is one thread
    report = prof.runcall(convert_bag, bag, out, opts)
    prof.dump_stats(profile)
else:
    report = convert_bag(bag, out, opts)
wall, cpu = time.perf_counter() - start, time.process_time() - cpu
done.set()
sample()
usage = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({'wall': wall, 'cpu': cpu, 'sys': usage.ru_stime, 'minflt': usage.ru_minflt,
                  'busiest': max((v - before.get(k, 0.0) for k, v in threads.items()), default=0.0),
                  'threads': len(threads),
                  'frames': report.frames_written, 'rss_mb': usage.ru_maxrss / 1024,
                  'load_before': load, 'load_after': os.getloadavg()[0]}))
"""

#: Stages of a conversion and the function whose cumulative time is the stage's.
STAGES = [
    ('bag read + decompress + deserialise', 'bags.py', '<genexpr>'),
    ('thermal refine', 'refine.py', '__call__'),
    ('NUC / FFC detection', 'nuc.py', 'update'),
    ('depth decode to metres', 'convert.py', '_depth_metres'),
    ('depth registration', 'register.py', 'register_depth'),
    ('depth_to_png', 'depthpng.py', 'depth_to_png'),
    ('PNG encode + write', 'tum.py', '_encode_png'),
    ('ground truth (poses)', 'groundtruth.py', 'add'),
]


def _bag(cache: Path, duration: float, width: int, height: int) -> Path:
    """The simulated bag, made once per (duration, size) and kept in ``cache``."""
    from thermbench.sim import SimOptions, simulate

    cache.mkdir(parents=True, exist_ok=True)
    bag = cache / f'uav_corridor_{duration:g}s_{width}x{height}.mcap'
    if not bag.exists():
        partial = bag.with_name(f'partial_{bag.name}')
        options = SimOptions('uav_corridor', duration_s=duration, thermal_size=(width, height))
        print(f'simulating {bag} (once; it is cached) ...', file=sys.stderr)
        simulate(partial, options, fmt='mcap', force=True)
        partial.rename(bag)
    return bag


def _convert(bag: Path, out: Path, workers: int, profile: str = '') -> dict[str, float]:
    result = subprocess.run(
        [sys.executable, '-c', CHILD, str(bag), str(out), str(workers), profile],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(result.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def _same_sequence(a: Path, b: Path) -> bool:
    """Every file byte-identical, ``thermbench.json`` but for its wall time and path."""
    files = sorted(p.relative_to(a) for p in a.rglob('*') if p.is_file())
    if files != sorted(p.relative_to(b) for p in b.rglob('*') if p.is_file()):
        return False
    for rel in files:
        x, y = (a / rel).read_bytes(), (b / rel).read_bytes()
        if rel.name == 'thermbench.json':
            jx, jy = json.loads(x), json.loads(y)
            for key in ('wall_s', 'sequence'):
                jx.pop(key, None)
                jy.pop(key, None)
            jx['options'].pop('workers', None)
            jy['options'].pop('workers', None)
            if jx != jy:
                return False
        elif x != y:
            return False
    return True


def _stages(profile: Path, frames: int) -> list[tuple[str, float]]:
    import pstats

    stats = pstats.Stats(str(profile)).stats  # type: ignore[attr-defined]
    out = []
    for name, filename, function in STAGES:
        cum = sum(
            v[3]
            for (path, _, func), v in stats.items()
            if path.endswith(f'/{filename}') and func == function
        )
        out.append((name, cum / frames * 1000))
    return out


def _bound(r: dict[str, float], cores: int = 2) -> float:
    """Frames/s the run's CPU allows on ``cores`` idle cores: its busiest thread, or all."""
    return r['frames'] / max(r['busiest'], r['cpu'] / cores)


def _row(name: str, r: dict[str, float]) -> str:
    return (
        f'{name:11s} {r["frames"]:6.0f} {r["wall"]:7.2f} {r["frames"] / r["wall"]:9.1f} '
        f'{r["cpu"] / r["frames"] * 1000:10.1f} {r["busiest"] / r["frames"] * 1000:10.1f} '
        f'{_bound(r):8.1f} {r["sys"]:6.2f} {r["minflt"] / 1000:7.0f} {r["rss_mb"]:7.0f} '
        f'{r["load_before"]:5.1f}->{r["load_after"]:<5.1f}'
    )


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=10.0)
    parser.add_argument('--resolution', default='640x512')
    parser.add_argument('--repeat', type=int, default=1, help='runs of each, alternating')
    parser.add_argument('--stages', action='store_true', help='CPU per frame by stage')
    parser.add_argument('--memory', action='store_true', help='also a bag twice as long')
    parser.add_argument(
        '--workers-scaling',
        action='store_true',
        help='also --workers 1 and 2 (frame worker threads)',
    )
    parser.add_argument('--cache', type=Path, default=Path(tempfile.gettempdir()) / 'tb-bench')
    args = parser.parse_args()
    width, height = (int(v) for v in args.resolution.split('x'))
    bag = _bag(args.cache, args.duration, width, height)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()
    print(
        f'uav_corridor (simulated), {args.duration:g} s, thermal {width}x{height}, RGB-D '
        f'{width}x{width * 3 // 4} at 30 Hz, MCAP (zstd), sensor depth; {cores} cores, '
        f'load {" ".join(f"{v:.1f}" for v in os.getloadavg())} (1/5/15 min)'
    )
    print(
        f'{"converter":11s} {"frames":>6s} {"wall s":>7s} {"frames/s":>9s} '
        f'{"CPU ms/frm":>10s} {"busiest ms":>10s} {"2-core fps":>8s} {"sys s":>6s} '
        f'{"minflt k":>7s} '
        f'{"RSS MB":>7s} load'
    )
    runs: dict[str, list[dict[str, float]]] = {'sequential': [], 'thermbench': []}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for i in range(args.repeat):
            for name, workers in (('sequential', 0), ('thermbench', 2)):
                out = root / f'{name}_{i}'
                r = _convert(bag, out, workers)
                runs[name].append(r)
                print(_row(name, r), flush=True)
        same = _same_sequence(root / 'sequential_0', root / 'thermbench_0')

        def best(name: str) -> float:
            return max(r['frames'] / r['wall'] for r in runs[name])

        ratio = best('thermbench') / best('sequential')
        print(
            f'thermbench {best("thermbench"):.1f} frames/s, sequential {best("sequential"):.1f} '
            f'frames/s (best of {args.repeat}): {ratio:.2f}x; outputs byte-identical: {same}; '
            f'load now {os.getloadavg()[0]:.1f}'
        )
        bounds = {name: max(_bound(r) for r in rs) for name, rs in runs.items()}
        print(
            f'CPU bound on 2 idle cores (frames / max(busiest thread, CPU / 2)): thermbench '
            f'{bounds["thermbench"]:.1f} frames/s, sequential {bounds["sequential"]:.1f} '
            f'({bounds["thermbench"] / bounds["sequential"]:.2f}x): what the work allows; '
            'the wall-clock rates above are what this machine gave at its load'
        )
        print('targets (issue 19): >= 30 frames/s on 2 quiet cores, >= 1.6x the sequential run')
        if args.stages:
            profile = root / 'sequential.prof'
            r = _convert(bag, root / 'profiled', 0, str(profile))
            print(
                'CPU per written frame by stage (profiled sequential run, '
                f'load {r["load_before"]:.1f}):'
            )
            for name, ms in _stages(profile, int(r['frames'])):
                print(f'  {name:36s} {ms:6.1f} ms')
            print(f'  {"all (process CPU / frames)":36s} {r["cpu"] / r["frames"] * 1000:6.1f} ms')
        if args.workers_scaling:
            for workers in (1, 2):
                r = _convert(bag, root / f'workers_{workers}', workers)
                print(_row(f'workers {workers}', r))
        if args.memory:
            long_bag = _bag(args.cache, 2 * args.duration, width, height)
            r = _convert(long_bag, root / 'long', 2)
            print(_row(f'tb {2 * args.duration:g} s', r), '(peak RSS: flat in bag length?)')


if __name__ == '__main__':
    main()
