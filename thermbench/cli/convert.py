"""``thermbench convert bag BAG OUT``: a recorded bag to a TUM RGB-D sequence."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from thermbench.cli.flags import add_flag, examples, from_flags
from thermbench.io.options import ConvertOptions, specs
from thermbench.thermal.names import COLORMAP_NAMES, REFINE_METHODS

_EXAMPLES = (
    'thermbench convert bag examples/data/bright_line.bag bright_line',
    'thermbench convert bag examples/data/dark_circle.bag dark_2s --end 2 --refine minmax '
    '--colormap inferno',
    'thermbench convert bag examples/data/dark_circle.bag dark_model --end 2 --depth model',
)

#: Where each ``ConvertOptions`` field shows in ``--help``: (group title, fields); the
#: flags themselves (name, help, metavar, choices, default, type) come from the fields.
_LAYOUT: tuple[tuple[str | None, tuple[str, ...]], ...] = (
    (
        'topics (picked automatically when unambiguous)',
        (
            'thermal_topic',
            'rgb_topic',
            'depth_topic',
            'gt_topic',
            'gt_frame',
            'gt_file',
            'gt_time_offset_s',
            'gt_extrinsics',
        ),
    ),
    ('time', ('stamp', 'start_s', 'end_s', 'every', 'max_dt')),
    ('image', ('image', 'refine', 'colormap', 'keep_raw', 'intrinsics', 'rgb_intrinsics', 'crop')),
    (
        'depth',
        (
            'depth',
            'model',
            'refine_model',
            'model_provider',
            'model_threads',
            'model_reset_gap_s',
            'depth_factor',
            'extrinsics',
            'depth_intrinsics',
            'kalibr',
            'kalibr_cameras',
        ),
    ),
    (None, ('salvage', 'workers')),
)


def register(sub: Any) -> None:
    """Add ``convert`` and its ``bag`` subcommand."""
    parent: argparse.ArgumentParser = sub.add_parser(
        'convert',
        help='convert recordings into TUM RGB-D sequences for ORB-SLAM3',
        description='Convert a recording into a TUM RGB-D sequence; KIND is what is read '
        '(bag: a ROS1, ROS2 or MCAP bag).',
        epilog=examples(_EXAMPLES[0]),
    )
    kinds = parent.add_subparsers(
        dest='kind', metavar='KIND', required=True, parser_class=type(parent)
    )
    # argparse formats help with %: a literal one ("1-99 %") must be doubled.
    methods = '; '.join(f'{name}: {text}' for name, text in REFINE_METHODS.items())
    methods = methods.replace('%', '%%')
    p: argparse.ArgumentParser = kinds.add_parser(
        'bag',
        help='a ROS1 .bag, ROS2 bag directory or .db3, or .mcap',
        description='Read a bag, pair thermal with depth, refine thermal to 8 bit, re-project '
        'depth into the thermal camera, move ground truth into the thermal optical frame, and '
        'write a TUM RGB-D sequence with orbslam3.yaml and thermbench.json.',
        epilog=examples(*_EXAMPLES),
    )
    p.add_argument(
        'bag',
        metavar='BAG',
        type=Path,
        help='the recording: a ROS1 .bag, a ROS2 bag directory or .db3, or an .mcap',
    )
    p.add_argument('out', metavar='OUT', type=Path, help='the sequence directory to write')
    extra = {'refine': f' {methods}', 'colormap': f' (one of: {", ".join(COLORMAP_NAMES)})'}
    groups = {title: p.add_argument_group(title) for title, _ in _LAYOUT if title}
    by_name = {s.name: s for s in specs(ConvertOptions)}
    for title, names in _LAYOUT:
        for name in names:
            add_flag(groups[title] if title else p, by_name[name], extra.get(name, ''))
    p.add_argument('--force', action='store_true', help='replace OUT if it exists')
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Convert and print a summary."""
    from thermbench.convert import convert_bag

    report = convert_bag(args.bag, args.out, from_flags(args, ConvertOptions), force=args.force)
    drops = ', '.join(f'{k} {v}' for k, v in report.dropped.items() if v) or 'none'
    print(
        f'wrote {args.out}: {report.frames_written} frames from {report.thermal_frames} '
        f'{args.image} ({drops} dropped), {len(report.nuc_events)} FFC, '
        f'{report.groundtruth_poses} ground-truth poses, {report.wall_s:.1f} s'
    )
    if report.salvage:
        print(f'salvage: {report.salvage}')
    return 0
