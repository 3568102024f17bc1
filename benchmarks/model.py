"""ONNX depth models through thermbench's runner: latency per frame and memory.

    python benchmarks/model.py [--frames 50] [--threads 2] [MODEL.onnx ...]

Times ``DepthModel.step`` (normalisation, resizing both ways, onnxruntime, state fed
back, clamping) for the test fixtures (``tests/onnx_fixtures.py``, built with the onnx
package) at 320x256 and 640x512 camera frames, and for every bundled model
(``thermbench/data/models``) and any model named on the command line at 320x256 and at
its own size. Prints median and 90th-percentile milliseconds per frame, frames per
second and the process's peak RSS after each row (it only grows).
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
from pathlib import Path

import numpy as np

from thermbench.depth.bench import time_steps
from thermbench.depth.contract import check_model
from thermbench.depth.registry import MODELS_DIR
from thermbench.depth.runner import DepthModel

ROOT = Path(__file__).resolve().parents[1]


def _time(path: Path, size: tuple[int, int], frames: int, threads: int) -> tuple[float, float]:
    times = time_steps(DepthModel(path, frame_size=size, threads=threads), frames=frames)
    return float(np.median(times)), float(np.percentile(times, 90))


def main() -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('models', nargs='*', type=Path)
    parser.add_argument('--frames', type=int, default=50)
    parser.add_argument('--threads', type=int, default=2)
    args = parser.parse_args()
    rows: list[tuple[str, Path, tuple[int, int]]] = []
    with tempfile.TemporaryDirectory() as tmp:
        sys.path.insert(0, str(ROOT / 'tests'))
        import onnx_fixtures as fx

        for name, build in (('affine', fx.affine), ('accumulating', fx.accumulating)):
            path = build(Path(tmp) / f'{name}.onnx', width=320, height=256)
            rows += [(f'fixture {name}', path, (320, 256)), (f'fixture {name}', path, (640, 512))]
        for path in [*sorted(MODELS_DIR.glob('*.onnx')), *args.models]:
            own = check_model(path).size or (320, 256)
            rows.append((path.stem, path, (320, 256)))
            if own != (320, 256):
                rows.append((path.stem, path, own))
        head = (
            f'{"model":<34} {"camera":>8} {"model in":>9} {"ms med":>7} {"ms p90":>7} '
            f'{"fps":>7} {"RSS MB":>7}'
        )
        print(head)
        print('-' * len(head))
        for label, path, size in rows:
            med, p90 = _time(path, size, args.frames, args.threads)
            model_size = check_model(path).size or size
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(
                f'{label:<34} {size[0]:>4}x{size[1]:<3} {model_size[0]:>4}x{model_size[1]:<4} '
                f'{med:>7.2f} {p90:>7.2f} {1e3 / med:>7.1f} {rss:>7.0f}'
            )
    print(f'threads: {args.threads}; frames: {args.frames} after 5 warm-up')
    return 0


if __name__ == '__main__':
    sys.exit(main())
