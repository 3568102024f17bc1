"""``thermbench convert bag BAG OUT``: a recorded bag to a TUM RGB-D sequence."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from thermbench.thermal.refine import DEFAULT_REFINE, REFINE_METHODS


def register(sub: Any) -> None:
    """Add ``convert`` and its ``bag`` subcommand."""
    parent: argparse.ArgumentParser = sub.add_parser(
        'convert', help='convert recordings into TUM RGB-D sequences for ORB-SLAM3'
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
    )
    p.add_argument('bag', metavar='BAG', type=Path)
    p.add_argument('out', metavar='OUT', type=Path, help='the sequence directory to write')
    topics = p.add_argument_group('topics (picked automatically when unambiguous)')
    topics.add_argument('--thermal-topic', metavar='TOPIC')
    topics.add_argument('--rgb-topic', metavar='TOPIC', help='colour topic (with --image rgb)')
    topics.add_argument('--depth-topic', metavar='TOPIC')
    topics.add_argument('--gt-topic', metavar='TOPIC', help="ground truth; 'none' leaves it out")
    topics.add_argument(
        '--gt-frame',
        metavar='FRAME',
        help='the tf frame a PoseStamped ground truth tracks (default: the '
        'root of the tf_static tree above the thermal camera)',
    )
    timing = p.add_argument_group('time')
    timing.add_argument(
        '--stamp',
        choices=('header', 'bag'),
        default='header',
        help='header stamps (default) or bag receive times',
    )
    timing.add_argument('--start', type=float, metavar='S', help='seconds from the bag start')
    timing.add_argument('--end', type=float, metavar='S', help='seconds from the bag start')
    timing.add_argument(
        '--every', type=int, default=1, metavar='N', help='keep every N-th thermal frame'
    )
    timing.add_argument(
        '--max-dt',
        type=float,
        default=0.02,
        metavar='S',
        help='largest thermal-depth stamp difference (default 0.02)',
    )
    image = p.add_argument_group('image')
    image.add_argument(
        '--image',
        choices=('thermal', 'rgb'),
        default='thermal',
        help='the stream ORB-SLAM3 sees: thermal, refined (default), or the colour camera '
        'as recorded (the RGB-D baseline; depth and ground truth follow that camera)',
    )
    image.add_argument(
        '--refine',
        default=DEFAULT_REFINE,
        metavar='METHOD[+METHOD]',
        help=f"refinement chain (default {DEFAULT_REFINE}), or model: the ONNX model's "
        f'refined output (T-RefNet). {methods}',
    )
    image.add_argument('--colormap', metavar='NAME', help='colour-map the refined image')
    image.add_argument(
        '--keep-raw', action='store_true', help='also write the 16-bit frames to thermal_raw/'
    )
    image.add_argument(
        '--intrinsics',
        type=Path,
        metavar='FILE',
        help='image camera calibration (ROS camera_calibration YAML), when '
        'the bag has no camera_info',
    )
    depth = p.add_argument_group('depth')
    depth.add_argument(
        '--depth',
        choices=('sensor', 'model', 'none'),
        default='sensor',
        help='sensor: RGB-D depth re-projected into the thermal camera; model: predicted '
        'from thermal by an ONNX model (the sensor depth, if recorded, goes to depth_gt/)',
    )
    depth.add_argument(
        '--model',
        metavar='FILE|NAME',
        help='the ONNX model for --depth model / --refine model: a file or a bundled '
        "model's name (default: the bundled default; see thermbench model list)",
    )
    depth.add_argument(
        '--refine-model',
        metavar='FILE|NAME',
        help='a separate refinement-only model for --refine model',
    )
    depth.add_argument(
        '--model-provider',
        choices=('cpu', 'cuda', 'auto'),
        default='cpu',
        help='onnxruntime provider (default cpu; auto takes CUDA when offered)',
    )
    depth.add_argument(
        '--model-threads', type=int, metavar='N', help='onnxruntime threads (default: its own)'
    )
    depth.add_argument(
        '--model-reset-gap',
        type=float,
        default=0.5,
        metavar='S',
        help='a gap between frames longer than this resets the recurrent state (default 0.5)',
    )
    depth.add_argument(
        '--depth-factor',
        type=float,
        default=5000.0,
        help='depth PNG value per metre (default 5000, as TUM)',
    )
    depth.add_argument(
        '--extrinsics',
        type=Path,
        metavar='FILE',
        help='T_thermal_depth (YAML/JSON translation + rotation), instead of tf_static',
    )
    p.add_argument('--salvage', action='store_true', help='read a truncated MCAP up to the break')
    p.add_argument('--workers', type=int, default=2, help='PNG encoding threads (default 2)')
    p.add_argument('--force', action='store_true', help='replace OUT if it exists')
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Convert and print a summary."""
    from thermbench.convert import ConvertOptions, convert_bag

    options = ConvertOptions(
        image=args.image,
        thermal_topic=args.thermal_topic,
        rgb_topic=args.rgb_topic,
        depth_topic=args.depth_topic,
        gt_topic=args.gt_topic,
        gt_frame=args.gt_frame,
        stamp=args.stamp,
        start_s=args.start,
        end_s=args.end,
        every=args.every,
        max_dt=args.max_dt,
        refine=args.refine,
        colormap=args.colormap,
        depth=args.depth,
        model=args.model,
        refine_model=args.refine_model,
        model_provider=args.model_provider,
        model_threads=args.model_threads,
        model_reset_gap_s=args.model_reset_gap,
        depth_factor=args.depth_factor,
        intrinsics=args.intrinsics,
        extrinsics=args.extrinsics,
        keep_raw=args.keep_raw,
        salvage=args.salvage,
        workers=args.workers,
    )
    report = convert_bag(args.bag, args.out, options, force=args.force)
    drops = ', '.join(f'{k} {v}' for k, v in report.dropped.items() if v) or 'none'
    print(
        f'wrote {args.out}: {report.frames_written} frames from {report.thermal_frames} '
        f'{args.image} ({drops} dropped), {len(report.nuc_events)} FFC, '
        f'{report.groundtruth_poses} ground-truth poses, {report.wall_s:.1f} s'
    )
    if report.salvage:
        print(f'salvage: {report.salvage}')
    return 0
