"""``thermbench inspect``: the summary of every format, and one clean line for bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from thermbench.cli.main import main
from thermbench.geometry import Intrinsics
from thermbench.io.bagwrite import BagWriter, Transform, bag_path

T0 = 1_600_000_000_000_000_000
CAM = Intrinsics(width=32, height=24, fx=30.0, fy=30.0, cx=15.5, cy=11.5)


def write_bag(path: Path, fmt: str, *, second_thermal: bool = False) -> Path:
    out = bag_path(path, fmt)  # type: ignore[arg-type]
    rng = np.random.default_rng(0)
    with BagWriter(out, fmt=fmt) as w:  # type: ignore[arg-type]
        w.write_transforms(
            '/tf_static',
            stamp_ns=T0,
            log_ns=T0,
            transforms=[Transform('body', 'thermal', np.eye(4))],
        )
        for i in range(5):
            t = T0 + i * 100_000_000
            thermal = rng.integers(20000, 21000, (24, 32), dtype=np.uint16)
            w.write_image(
                '/thermal/image_raw',
                stamp_ns=t,
                log_ns=t,
                frame_id='thermal',
                image=thermal,
                encoding='mono16',
            )
            if second_thermal:
                w.write_image(
                    '/lwir/image_raw',
                    stamp_ns=t,
                    log_ns=t,
                    frame_id='lwir',
                    image=thermal,
                    encoding='mono16',
                )
            w.write_camera_info(
                '/thermal/camera_info', stamp_ns=t, log_ns=t, frame_id='thermal', intrinsics=CAM
            )
            depth = rng.integers(0, 5000, (24, 32), dtype=np.uint16)
            w.write_image(
                '/camera/depth/image_rect_raw',
                stamp_ns=t,
                log_ns=t + 1,
                frame_id='depth',
                image=depth,
                encoding='16UC1',
            )
            colour = rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)
            w.write_image(
                '/camera/color/image_raw',
                stamp_ns=t,
                log_ns=t + 2,
                frame_id='color',
                image=colour,
                encoding='rgb8',
            )
            w.write_pose('/mocap/pose', stamp_ns=t, log_ns=t + 3, frame_id='world', pose=np.eye(4))
    return out


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp('inspect')
    return {fmt: write_bag(root / f'rec_{fmt}', fmt) for fmt in ('ros1', 'ros2', 'mcap')}


LABELS = {'ros1': 'ROS1 bag', 'ros2': 'ROS2 bag directory (sqlite3)', 'mcap': 'MCAP file'}


@pytest.mark.parametrize('fmt', ['ros1', 'ros2', 'mcap'])
def test_inspect_prints_summary_topic_table_and_choice_for_every_format(
    bags: dict[str, Path], fmt: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(['inspect', str(bags[fmt])]) == 0
    out = capsys.readouterr().out
    assert f'format:    {LABELS[fmt]}' in out
    assert 'duration:  0.400 s' in out
    assert 'messages:  26' in out
    table = {line.split()[0]: line.split() for line in out.splitlines() if line.startswith('/')}
    assert table['/thermal/image_raw'][1:] == [
        'sensor_msgs/msg/Image',
        '5',
        '10.0',
        'mono16',
        '32x24',
    ]
    assert table['/camera/color/image_raw'][4:] == ['rgb8', '32x24']
    assert table['/tf_static'][1:] == ['tf2_msgs/msg/TFMessage', '1', '-']
    picks = out.split('thermbench would use:')[1]
    assert 'thermal:        /thermal/image_raw' in picks
    assert 'camera_info:  /thermal/camera_info' in picks
    assert 'depth:          /camera/depth/image_rect_raw' in picks
    assert 'colour:         /camera/color/image_raw' in picks
    assert 'ground truth:   /mocap/pose' in picks
    assert 'tf_static:      /tf_static' in picks


def test_inspect_json_is_machine_readable(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(['inspect', '--json', str(bags['mcap'])]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['format'] == 'mcap'
    assert report['message_count'] == 26
    assert report['start_ns'] == T0
    thermal = next(t for t in report['topics'] if t['name'] == '/thermal/image_raw')
    assert (thermal['encoding'], thermal['width'], thermal['height']) == ('mono16', 32, 24)
    assert report['choice']['thermal']['topic'] == '/thermal/image_raw'
    assert report['choice']['gt']['flag'] == '--gt-topic'
    assert report['camera_info']['thermal'] == '/thermal/camera_info'


def test_inspect_reports_an_ambiguous_thermal_choice_instead_of_failing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_bag(tmp_path / 'two', 'mcap', second_thermal=True)
    assert main(['inspect', str(path)]) == 0
    out = capsys.readouterr().out
    assert (
        'thermal:        ambiguous: /lwir/image_raw, /thermal/image_raw (pick with --thermal-topic)'
        in out
    )


def bad_inputs(root: Path, bags: dict[str, Path]) -> dict[str, Path]:
    cases: dict[str, Path] = {'missing': root / 'missing.bag'}
    (root / 'empty.mcap').touch()
    cases['empty'] = root / 'empty.mcap'
    (root / 'notes.bag').write_text('not a bag\n' * 50)
    cases['text_as_bag'] = root / 'notes.bag'
    (root / 'notes.mcap').write_text('not a bag\n' * 50)
    cases['text_as_mcap'] = root / 'notes.mcap'
    (root / 'folder').mkdir()
    cases['plain_directory'] = root / 'folder'
    for fmt, src in (('ros1', bags['ros1']), ('mcap', bags['mcap'])):
        data = src.read_bytes()
        cases[f'truncated_{fmt}'] = root / f'cut{src.suffix}'
        cases[f'truncated_{fmt}'].write_bytes(data[: len(data) // 2])
    db3 = bags['ros2'] / f'{bags["ros2"].name}.db3'
    cases['truncated_db3'] = root / 'cut.db3'
    cases['truncated_db3'].write_bytes(db3.read_bytes()[: db3.stat().st_size // 2])
    return cases


BAD = [
    'missing',
    'empty',
    'text_as_bag',
    'text_as_mcap',
    'plain_directory',
    'truncated_ros1',
    'truncated_mcap',
    'truncated_db3',
]


@pytest.mark.parametrize('case', BAD)
def test_inspect_of_bad_input_prints_one_line_and_exits_2(
    bags: dict[str, Path], tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = bad_inputs(tmp_path, bags)[case]
    assert main(['inspect', str(path)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith('thermbench inspect: error: ')
    assert path.name in lines[0]
    assert 'Traceback' not in captured.err
    assert captured.out == ''


def test_inspect_salvage_shows_what_a_truncated_mcap_still_holds(
    bags: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = bad_inputs(tmp_path, bags)['truncated_mcap']
    assert main(['inspect', '--salvage', str(path)]) == 0
    assert 'salvaged:  unreadable from byte' in capsys.readouterr().out


def test_inspect_as_a_subprocess_exits_2_with_one_line_for_a_truncated_bag(
    bags: dict[str, Path], tmp_path: Path
) -> None:
    path = bad_inputs(tmp_path, bags)['truncated_ros1']
    proc = subprocess.run(
        [sys.executable, '-m', 'thermbench', 'inspect', str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.count('\n') == 1
    assert 'cut.bag: truncated or corrupt ROS1 bag' in proc.stderr
    assert 'Traceback' not in proc.stderr


def test_inspect_as_a_subprocess_summarises_a_good_bag(bags: dict[str, Path]) -> None:
    proc = subprocess.run(
        [sys.executable, '-m', 'thermbench', 'inspect', str(bags['ros1'])],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert '/thermal/image_raw' in proc.stdout
