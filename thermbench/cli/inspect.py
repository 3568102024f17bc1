"""``thermbench inspect BAG``: what is in a bag, and which topics thermbench would use.

Like ``rosbag info``: the container, its time span and message count, a table of topics
(type, count, rate, image encoding and size), then the streams ``convert`` would pick
(``thermbench.io.topics.survey_topics``, the ranking ``convert`` uses) and the candidates
ranked below each. A tie between two candidates is reported, not an error; a bag that
cannot be read is (one line, exit 2). ``--json`` prints the same as one JSON object.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from thermbench.cli.flags import examples

if TYPE_CHECKING:
    import argparse

    from thermbench.io.bags import Bag, TopicInfo
    from thermbench.io.topics import TopicSurvey


def register(sub: Any) -> None:
    """Add the ``inspect`` subcommand."""
    p: argparse.ArgumentParser = sub.add_parser(
        'inspect',
        help='summarise a bag and the topics thermbench would use',
        description='Summarise a ROS1 .bag, a ROS2 bag directory, or a .db3/.mcap file.',
        epilog=examples(
            'thermbench inspect examples/data/bright_line.bag',
            'thermbench inspect examples/data/dark_circle.bag --json',
        ),
    )
    p.add_argument('bag', type=Path, metavar='BAG', help='the bag to inspect')
    p.add_argument('--json', action='store_true', help='print one JSON object instead')
    p.add_argument(
        '--salvage',
        action='store_true',
        help='read a truncated MCAP up to the break instead of refusing it',
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Print the summary; BagError/InputError reach the caller for a damaged bag."""
    from thermbench.io.bags import open_bag
    from thermbench.io.topics import survey_topics

    with open_bag(args.bag, salvage=args.salvage) as bag:
        topics = bag.scan()
        survey = survey_topics(topics)
        if args.json:
            json.dump(_as_json(bag, survey), sys.stdout, indent=2)
            sys.stdout.write('\n')
        else:
            sys.stdout.write(_as_text(bag, topics, survey))
    return 0


def _as_text(bag: Bag, topics: dict[str, TopicInfo], survey: TopicSurvey) -> str:
    lines = [
        f'path:      {bag.path}',
        f'format:    {bag.format_label}',
        f'duration:  {bag.duration_s:.3f} s',
        f'start:     {_time(bag.start_ns)}',
        f'end:       {_time(bag.end_ns)}',
        f'messages:  {bag.message_count}',
    ]
    if note := bag.salvage_note:
        lines.append(f'salvaged:  {note}')
    lines.append('')
    header = ('topic', 'type', 'count', 'rate Hz', 'encoding', 'size')
    rows = [header] + [_row(t) for t in topics.values()]
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    right = {2, 3}
    for r in rows:
        cells = [
            c.rjust(w) if i in right else c.ljust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ]
        lines.append('  '.join(cells).rstrip())
    lines += ['', 'thermbench would use:']
    cameras = (
        ('thermal', survey.thermal, survey.thermal_info),
        ('depth', survey.depth, survey.depth_info),
        ('colour', survey.rgb, survey.rgb_info),
    )
    for label, role, info in cameras:
        lines.append(f'  {label + ":":<16}{role.describe()}')
        if role.chosen is not None:
            lines.append(f'    {"camera_info:":<14}{info or "none"}')
            if others := [t for t in role.candidates if t != role.chosen]:
                # Ranked below the choice: named so that the flag can pick one instead.
                lines.append(f'    {"ranked below:":<14}{", ".join(others)} ({role.flag})')
    lines.append(f'  {"ground truth:":<16}{survey.gt.describe()}')
    lines.append(f'  {"tf_static:":<16}{survey.tf_static or "none"}')
    return '\n'.join(lines) + '\n'


def _row(t: TopicInfo) -> tuple[str, str, str, str, str, str]:
    rate = f'{t.rate_hz:.1f}' if t.rate_hz is not None else '-'
    size = f'{t.width}x{t.height}' if t.width and t.height else ''
    return (t.name, t.msgtype, str(t.count), rate, t.encoding or '', size)


def _time(ns: int | None) -> str:
    from datetime import UTC, datetime  # here, not at the top: --help need not pay for it

    if ns is None:
        return '-'
    stamp = datetime.fromtimestamp(ns / 1e9, tz=UTC).strftime('%Y-%m-%d %H:%M:%S.%f')
    return f'{stamp} UTC ({ns / 1e9:.6f})'


def _as_json(bag: Bag, survey: TopicSurvey) -> dict[str, Any]:
    return {
        'path': str(bag.path),
        'format': bag.format,
        'format_label': bag.format_label,
        'start_ns': bag.start_ns,
        'end_ns': bag.end_ns,
        'duration_s': bag.duration_s,
        'message_count': bag.message_count,
        'salvage_note': bag.salvage_note,
        'topics': [asdict(t) for t in bag.topics.values()],
        'choice': {
            role.role: {
                'topic': role.chosen,
                'status': role.describe(),
                'candidates': list(role.candidates),
                'tied': list(role.tied),
                'flag': role.flag,
            }
            for role in survey.roles
        },
        'camera_info': {
            'thermal': survey.thermal_info,
            'depth': survey.depth_info,
            'rgb': survey.rgb_info,
        },
        'tf_static': survey.tf_static,
    }
