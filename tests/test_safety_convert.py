"""convert, simulate and train never lose, fake or half-publish data (issue 13).

Each test pins what a careful user sees: the exit code, exactly one line on stderr with no
traceback, and what is left on disk (the input intact, nothing incomplete published).
Bags are written with thermbench's own writer; processes are real ``thermbench`` runs.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import onnx_fixtures as fx
import pytest
from disks import FILLER, fill, tmpfs

from thermbench.cli.main import main
from thermbench.convert import ConvertOptions, convert_bag
from thermbench.errors import InputError, ThermbenchError
from thermbench.geometry import Intrinsics
from thermbench.io.bagwrite import BagWriter, Transform
from thermbench.io.tum import SequenceWriter, read_associations, read_image_list
from thermbench.sim import SimOptions, simulate

# -- helpers ------------------------------------------------------------------------------


def _digest(path: Path) -> str:
    """A hash of a file or of a whole directory tree (names and bytes)."""
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob('*') if p.is_file()) if path.is_dir() else [path]
    for p in files:
        h.update(str(p.relative_to(path) if path.is_dir() else p.name).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert 'Traceback' not in err
    return lines[0]


def _fails(capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> str:
    capsys.readouterr()
    assert main(argv) == 2
    line = _one_line(capsys.readouterr().err)
    assert needle.lower() in line.lower(), line
    return line


def _thermbench(*argv: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, '-m', 'thermbench', *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def _assert_complete(seq: Path) -> None:
    """Every file the listings name is there, and nothing is left beside the sequence."""
    listed = [f for _, f in read_image_list(seq / 'rgb.txt')]
    for a in read_associations(seq / 'associations.txt'):
        listed += [a.rgb_file, a.depth_file]
    assert listed
    assert all((seq / f).is_file() for f in listed)
    assert not seq.with_name(seq.name + '.partial').exists()
    assert not seq.with_name(f'.{seq.name}.lock').exists()


@pytest.fixture(scope='module')
def small_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """bright_line, 1.5 s at 160x128 / 128x96, in every format."""
    root = tmp_path_factory.mktemp('safety_bags')
    options = SimOptions(
        'bright_line', duration_s=1.5, thermal_size=(160, 128), color_size=(128, 96), seed=5
    )
    bags = {}
    for fmt, name in (('ros1', 'rec.bag'), ('ros2', 'rec_ros2'), ('mcap', 'rec.mcap')):
        simulate(root / name, options, fmt=fmt)  # type: ignore[arg-type]
        bags[fmt] = root / name
    return bags


# -- 1. an output never is, holds or lies inside an input -------------------------------


@pytest.mark.parametrize('force', [False, True])
@pytest.mark.parametrize(
    'case', ['out_is_file_bag', 'out_holds_file_bag', 'out_is_ros2_dir', 'out_is_ros2_via_db3',
             'out_inside_ros2_dir', 'bag_is_out_partial']
)  # fmt: skip
def test_convert_never_writes_onto_over_or_inside_the_bag(
    small_bags: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    case: str,
    force: bool,
) -> None:
    folder = tmp_path / 'recordings'
    folder.mkdir()
    if case in {'out_is_file_bag', 'out_holds_file_bag'}:
        bag = folder / 'rec.mcap'
        shutil.copy(small_bags['mcap'], bag)
        out = bag if case == 'out_is_file_bag' else folder
        given = bag
    elif case == 'bag_is_out_partial':
        bag = folder / 'seq.partial'
        shutil.copy(small_bags['ros1'], bag)
        out, given = folder / 'seq', bag
    else:
        bag = folder / 'rec_ros2'
        shutil.copytree(small_bags['ros2'], bag)
        given = next(bag.glob('*.db3')) if case == 'out_is_ros2_via_db3' else bag
        out = bag / 'seq' if case == 'out_inside_ros2_dir' else bag
    before = _digest(bag)
    argv = ['convert', 'bag', str(given), str(out), *(['--force'] if force else [])]
    _fails(capsys, argv, 'the input')
    assert _digest(bag) == before
    assert sorted(p.name for p in folder.iterdir()) == [bag.name]


def test_convert_refuses_an_output_that_is_its_intrinsics_file(
    small_bags: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    calib = tmp_path / 'calib.yaml'
    calib.write_text('image_width: 160\n')
    argv = ['convert', 'bag', str(small_bags['mcap']), str(calib), '--force']
    _fails(capsys, [*argv, '--intrinsics', str(calib)], 'the input')
    assert calib.read_text() == 'image_width: 160\n'


@pytest.mark.parametrize('what', ['folder_of_bags', 'folder_named_bag', 'folder_named_mcap'])
def test_simulate_force_replaces_only_a_bag(
    small_bags: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], what: str
) -> None:
    if what == 'folder_of_bags':
        out = tmp_path / 'mybags'  # no suffix: a ROS2 bag directory would go here
        out.mkdir()
        shutil.copy(small_bags['ros1'], out / 'rec.bag')
        shutil.copytree(small_bags['ros2'], out / 'rec_ros2')
    else:
        out = tmp_path / ('mybags.bag' if what == 'folder_named_bag' else 'mybags.mcap')
        out.mkdir()
        shutil.copy(small_bags['ros1'], out / 'rec.bag')
        (out / 'notes.txt').write_text('mine\n')
    before = _digest(out)
    argv = ['simulate', 'bright_line', str(out), '--duration', '0.3', '--force']
    _fails(capsys, [*argv, '--thermal-resolution', '64x48'], 'never a folder')
    assert _digest(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]


def test_simulate_force_still_replaces_a_bag_of_each_format(
    small_bags: dict[str, Path], tmp_path: Path
) -> None:
    for name in small_bags.values():
        out = tmp_path / name.name
        (shutil.copytree if name.is_dir() else shutil.copy)(name, out)
        before = _digest(out)
        argv = ['simulate', 'dark_circle', str(out), '--duration', '0.3', '--force']
        assert main([*argv, '--thermal-resolution', '64x48']) == 0
        assert _digest(out) != before


@pytest.fixture(scope='module')
def training_sequence(
    small_bags: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
) -> Path:
    """A real sequence train can read (raw thermal and sensor depth)."""
    seq = tmp_path_factory.mktemp('train_data') / 'seq'
    convert_bag(small_bags['mcap'], seq, ConvertOptions(keep_raw=True))
    return seq


TRAIN_CONFIG = """
[model]
encoder = 'resnet8'
recurrent = 'none'
width = 0.25
decoder_width = 0.25
trn_channels = 4
height = 48
width_px = 64
[data]
sequences = ['{seq}']
[optim]
steps = 1
batch = 1
clip_length = 2
warmup = 1
[train]
output = '{out}'
"""


@pytest.mark.parametrize('where', ['is', 'inside', 'holds', 'sim_cache'])
def test_train_output_onto_over_or_inside_its_data_is_refused(
    training_sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], where: str
) -> None:
    seq = tmp_path / 'data' / 'seq_a'
    shutil.copytree(training_sequence, seq)
    before = _digest(seq)
    out = {
        'is': seq,
        'inside': seq / 'run',
        'holds': tmp_path / 'data',
        'sim_cache': tmp_path / 'sim',
    }[where]
    config = tmp_path / 'c.toml'
    text = TRAIN_CONFIG.format(seq=seq, out=out)
    if where == 'sim_cache':
        text += (
            f"[data.simulate]\ndir = '{tmp_path / 'sim'}'\nscenarios = ['bright_line']\n"
            'seeds = [100]\nval_seeds = []\nduration_s = 0.5\n'
        )
    config.write_text(text)
    _fails(capsys, ['train', str(config)], 'the training output')
    assert _digest(seq) == before
    assert not (tmp_path / 'sim').exists()


def test_export_onto_its_own_checkpoint_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ckpt = tmp_path / 'best.pt'
    ckpt.write_bytes(b'weights')
    _fails(capsys, ['export', str(ckpt), '-o', str(ckpt)], 'the input')
    assert ckpt.read_bytes() == b'weights'


# -- 2. one writer per sequence; only complete sequences are published ----------------


@pytest.fixture(scope='module')
def slow_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Big enough that a conversion is still running when the test looks (3 s, 320x256)."""
    bag = tmp_path_factory.mktemp('slow') / 'slow.mcap'
    options = SimOptions(
        'bright_line', duration_s=3.0, thermal_size=(320, 256), color_size=(160, 120), seed=2
    )
    simulate(bag, options, fmt='mcap')
    return bag


def _start_and_pause(bag: Path, out: Path) -> subprocess.Popen[str]:
    """A real ``thermbench convert`` stopped (SIGSTOP) while it writes ``out.partial``."""
    partial = out.with_name(out.name + '.partial')
    for _ in range(5):
        proc = subprocess.Popen(
            [sys.executable, '-m', 'thermbench', 'convert', 'bag', str(bag), str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 60
        while not (partial / 'rgb').is_dir() and proc.poll() is None:
            assert time.monotonic() < deadline, 'convert never started writing'
            time.sleep(0.002)
        proc.send_signal(signal.SIGSTOP)
        if proc.poll() is None and not out.exists():
            return proc
        # It finished before it could be caught: start over.
        proc.send_signal(signal.SIGCONT)
        proc.communicate(timeout=60)
        shutil.rmtree(out, ignore_errors=True)
    pytest.fail('could not catch a conversion in progress')


def test_a_second_convert_into_the_same_output_is_refused_naming_the_first(
    slow_bag: Path, tmp_path: Path
) -> None:
    out = tmp_path / 'seq'
    first = _start_and_pause(slow_bag, out)
    try:
        second = _thermbench('convert', 'bag', str(slow_bag), str(out))
        assert second.returncode == 2, second.stdout + second.stderr
        line = _one_line(second.stderr)
        assert f'pid {first.pid}' in line and str(out) in line, line
        assert out.with_name('seq.partial').is_dir()  # the first one's work is untouched
        assert not out.exists()
        # With --force as well: the lock is no option to override.
        forced = _thermbench('convert', 'bag', str(slow_bag), str(out), '--force')
        assert forced.returncode == 2
        assert f'pid {first.pid}' in _one_line(forced.stderr)
    finally:
        first.send_signal(signal.SIGCONT)
        stdout, stderr = first.communicate(timeout=120)
    assert first.returncode == 0, stderr
    assert stdout.startswith(f'wrote {out}:')
    _assert_complete(out)


def test_a_killed_convert_leaves_a_stale_partial_that_the_next_run_removes(
    slow_bag: Path, tmp_path: Path
) -> None:
    out = tmp_path / 'seq'
    first = _start_and_pause(slow_bag, out)
    first.kill()  # SIGKILL: no cleanup at all; the kernel drops its lock
    first.communicate(timeout=60)
    assert out.with_name('seq.partial').is_dir()
    rerun = _thermbench('convert', 'bag', str(slow_bag), str(out))
    assert rerun.returncode == 0, rerun.stderr
    _assert_complete(out)


def _frame(i: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(i)
    return rng.integers(0, 255, (12, 16), dtype=np.uint8), np.full((12, 16), 1.5, np.float32)


def test_a_sequence_missing_a_listed_file_is_not_published(tmp_path: Path) -> None:
    out = tmp_path / 'seq'
    missing = r'1 of 6 files the listings name are missing'
    with pytest.raises(ThermbenchError, match=missing), SequenceWriter(out, workers=0) as seq:
        for i in range(3):
            seq.add(float(i), *_frame(i))
        (tmp_path / 'seq.partial' / 'depth' / '1.000000.png').unlink()  # someone else
    assert sorted(p.name for p in tmp_path.iterdir()) == []


# -- 3. bad values in a bag: one line naming the topic ---------------------------------

CAM = Intrinsics(32, 24, 30.0, 30.0, 15.5, 11.5)


def _pose_message(bag: BagWriter, topic: str, stamp: int, xyz: Any, q: Any) -> None:
    ts = bag.typestore.types
    msg = ts['geometry_msgs/msg/PoseStamped'](
        header=bag._header(topic, stamp, 'world'),
        pose=ts['geometry_msgs/msg/Pose'](
            position=ts['geometry_msgs/msg/Point'](x=xyz[0], y=xyz[1], z=xyz[2]),
            orientation=ts['geometry_msgs/msg/Quaternion'](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )
    bag._write(topic, 'geometry_msgs/msg/PoseStamped', stamp, msg)


def _tf_static(bag: BagWriter, stamp: int, xyz: Any, q: Any) -> None:
    ts = bag.typestore.types
    good = ts['geometry_msgs/msg/TransformStamped'](
        header=bag._header('/tf_static', stamp, 'body', count=False),
        child_frame_id='thermal',
        transform=ts['geometry_msgs/msg/Transform'](
            translation=ts['geometry_msgs/msg/Vector3'](x=xyz[0], y=xyz[1], z=xyz[2]),
            rotation=ts['geometry_msgs/msg/Quaternion'](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )
    bag._write(
        '/tf_static',
        'tf2_msgs/msg/TFMessage',
        stamp,
        ts['tf2_msgs/msg/TFMessage'](transforms=[good]),
    )


def _bag(
    tmp_path: Path,
    *,
    gt: tuple[Any, Any] = ((0, 0, 0), (0, 0, 0, 1)),
    tf: tuple[Any, Any] = ((0.1, 0, 0), (0, 0, 0, 1)),
    cam: Intrinsics = CAM,
    depth: np.ndarray | None = None,
) -> Path:
    """A hand-made ROS1 bag: 10 thermal frames, camera_info, tf_static, mocap poses;
    frame 5's pose and the tf_static transform are ``gt`` and ``tf``, (xyz, xyzw)."""
    path = tmp_path / 'hand.bag'
    rng = np.random.default_rng(0)
    with BagWriter(path, fmt='ros1') as bag:
        _tf_static(bag, 10**18, *tf)
        if depth is not None:
            bag.write_transforms(
                '/tf_static',
                stamp_ns=10**18,
                log_ns=10**18,
                transforms=[Transform('thermal', 'depth', np.eye(4))],
            )
        for i in range(10):
            t = 10**18 + i * 33_333_333
            frame = (21000 + rng.integers(0, 400, (24, 32))).astype(np.uint16)
            bag.write_image(
                '/thermal/image_raw',
                stamp_ns=t,
                log_ns=t,
                frame_id='thermal',
                image=frame,
                encoding='mono16',
            )
            bag.write_camera_info(
                '/thermal/camera_info', stamp_ns=t, log_ns=t, frame_id='thermal', intrinsics=cam
            )
            if depth is not None:
                image = depth if i % 2 == 0 else np.full_like(depth, 2.0)
                bag.write_image(
                    '/camera/depth/image_raw',
                    stamp_ns=t,
                    log_ns=t,
                    frame_id='depth',
                    image=image,
                    encoding='32FC1',
                )
                bag.write_camera_info(
                    '/camera/depth/camera_info',
                    stamp_ns=t,
                    log_ns=t,
                    frame_id='depth',
                    intrinsics=CAM,
                )
            xyz, q = gt if i == 5 else ((0.01 * i, 0, 0), (0, 0, 0, 1))
            _pose_message(bag, '/mocap/pose', t, xyz, q)
    return path


NAN = float('nan')


@pytest.mark.parametrize(
    ('bad', 'needle'),
    [
        ({'gt': ((NAN, 0, 0), (0, 0, 0, 1))}, '/mocap/pose in hand.bag'),
        ({'gt': ((0, 0, 0), (0, 0, NAN, 1))}, '/mocap/pose in hand.bag'),
        ({'gt': ((0, 0, 0), (0, 0, 0, 0))}, '/mocap/pose in hand.bag'),
        ({'tf': ((0, 0, 0), (0, 0, 0, 0))}, '/tf_static in hand.bag'),
        ({'tf': ((NAN, 0, 0), (0, 0, 0, 1))}, '/tf_static in hand.bag'),
        ({'cam': Intrinsics(32, 24, NAN, 30.0, 15.5, 11.5)}, '/thermal/camera_info'),
        ({'cam': Intrinsics(32, 24, 30.0, 30.0, NAN, 11.5)}, '/thermal/camera_info'),
    ],
    ids=['gt_nan_xyz', 'gt_nan_quat', 'gt_zero_quat', 'tf_zero_quat', 'tf_nan', 'k_nan_fx',
         'k_nan_cx'],
)  # fmt: skip
def test_nan_or_no_rotation_in_a_bag_is_one_line_naming_the_topic(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], bad: dict[str, Any], needle: str
) -> None:
    bag = _bag(tmp_path, **bad)
    out = tmp_path / 'seq'
    _fails(capsys, ['convert', 'bag', str(bag), str(out), '--depth', 'none'], needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['hand.bag']


def test_the_same_bag_with_good_values_converts(tmp_path: Path) -> None:
    bag = _bag(tmp_path)
    assert main(['convert', 'bag', str(bag), str(tmp_path / 'seq'), '--depth', 'none']) == 0
    assert len((tmp_path / 'seq' / 'groundtruth.txt').read_text().splitlines()) == 11


# -- 4. a full disk: one line, nothing that looks complete -----------------------------


@pytest.fixture
def small_disk(tmp_path: Path) -> Any:
    with tmpfs(tmp_path / 'disk') as disk:
        yield disk


def test_a_full_disk_while_writing_the_text_files_is_one_input_error(small_disk: Path) -> None:
    out = small_disk / 'seq'
    with pytest.raises(InputError) as caught, SequenceWriter(out, workers=0) as seq:
        for i in range(3):
            seq.add(float(i), *_frame(i))
        fill(small_disk)
    message = str(caught.value)
    assert 'no space left' in message.lower()
    assert str(small_disk / 'seq.partial') in message
    assert sorted(p.name for p in small_disk.iterdir()) == [FILLER]


def test_convert_onto_a_full_disk_is_one_line_and_leaves_nothing(
    small_bags: dict[str, Path], small_disk: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fill(small_disk, leave=200_000)  # the sequence needs about 700 KB
    argv = ['convert', 'bag', str(small_bags['mcap']), str(small_disk / 'seq')]
    _fails(capsys, argv, 'no space left')
    assert sorted(p.name for p in small_disk.iterdir()) == [FILLER]


# -- 5. bad data is never accepted silently ----------------------------------------------


def test_depth_frames_that_are_entirely_nan_are_warned_once_and_counted(tmp_path: Path) -> None:
    bag = _bag(tmp_path, depth=np.full((24, 32), NAN, np.float32))  # every other frame
    out = tmp_path / 'seq'
    done = _thermbench('convert', 'bag', str(bag), str(out))
    assert done.returncode == 0, done.stderr
    warning = _one_line(done.stderr)
    assert warning.startswith('WARNING: ') and '/camera/depth/image_raw' in warning
    report = json.loads((out / 'thermbench.json').read_text())
    assert report['depth_frames'] == 10
    assert report['depth_frames_empty'] == 5


def test_a_bag_with_valid_depth_counts_no_empty_frames(tmp_path: Path) -> None:
    bag = _bag(tmp_path, depth=np.full((24, 32), 1.5, np.float32))
    out = tmp_path / 'seq'
    assert main(['convert', 'bag', str(bag), str(out)]) == 0
    assert json.loads((out / 'thermbench.json').read_text())['depth_frames_empty'] == 0


@pytest.mark.parametrize('kind', ['depth', 'inverse_depth'])
def test_a_model_predicting_negative_depth_is_one_line(
    small_bags: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    # depth = -2 * thermal - 0.5 with thermal min-max normalised to 0..1: all negative.
    model = fx.affine(
        tmp_path / 'neg.onnx', gain=-2.0, offset=-0.5, metadata={'thermbench.output': kind}
    )
    out = tmp_path / 'seq'
    argv = ['convert', 'bag', str(small_bags['mcap']), str(out), '--depth', 'model']
    line = _fails(capsys, [*argv, '--model', str(model)], 'negative')
    assert 'neg.onnx' in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ['neg.onnx']


# -- 6. any interruption removes the partial sequence and lets go of the lock ----------


@pytest.mark.parametrize('interruption', [KeyboardInterrupt, SystemExit])
def test_an_interruption_removes_the_partial_stops_the_encoders_and_unlocks(
    tmp_path: Path, interruption: type[BaseException]
) -> None:
    out = tmp_path / 'seq'
    with pytest.raises(interruption), SequenceWriter(out, workers=2) as seq:
        for i in range(20):
            seq.add(float(i), *_frame(i))
        assert (tmp_path / '.seq.lock').is_file()
        raise interruption
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    assert not [t for t in threading.enumerate() if t.name.startswith('png')]
    with SequenceWriter(out) as seq:  # the next run is not locked out
        seq.add(0.0, *_frame(0))
    _assert_complete(out)


def test_sigterm_during_convert_removes_the_partial_and_the_lock(
    slow_bag: Path, tmp_path: Path
) -> None:
    out = tmp_path / 'seq'
    proc = _start_and_pause(slow_bag, out)
    proc.send_signal(signal.SIGTERM)  # delivered when it runs again, mid-conversion
    proc.send_signal(signal.SIGCONT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 143, stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []
