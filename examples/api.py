"""The main job through the Python API: bag -> sequence -> ORB-SLAM3 x3 -> ATE -> figures.

    python examples/api.py [BAG] [OUT]

The same steps `thermbench run pipelines/demo.toml` takes, as library calls.
"""

from __future__ import annotations

import sys
from pathlib import Path

from thermbench.convert import ConvertOptions, convert_bag
from thermbench.evaluation.plots import write_figures
from thermbench.evaluation.trajectory import ate_session, read_tum
from thermbench.slam.run import run_slam


def main() -> None:
    """Run the job and print the per-axis errors."""
    here = Path(__file__).parent
    bag = Path(sys.argv[1]) if len(sys.argv) > 1 else here / 'data' / 'bright_line.bag'
    out = Path(sys.argv[2]) if len(sys.argv) > 2 else Path('out') / 'api'
    sequence = out / 'sequence'
    report = convert_bag(
        bag, sequence, ConvertOptions(refine='temporal', depth='sensor'), force=True
    )
    print(f'{report.frames_written} frames, {len(report.nuc_events)} FFC events')
    session = run_slam(sequence, out_root=out / 'runs', runs=3, jobs=2)
    result = ate_session(groundtruth=sequence / 'groundtruth.txt', session=session.session_dir)
    for run in result.runs:
        print(
            f'{run.label}: X {run.x.rmse:.3f} Y {run.y.rmse:.3f} Z {run.z.rmse:.3f} '
            f'Euclidean {run.translation.rmse:.3f} m RMSE, {run.ok_fraction:.0%} tracked'
        )
    print(f'median Euclidean RMSE {result.summary["rmse"].median:.3f} m')
    figures = write_figures(out / 'figures', read_tum(sequence / 'groundtruth.txt'), result.runs)
    print('figures:', ', '.join(str(f) for f in figures))


if __name__ == '__main__':
    main()
