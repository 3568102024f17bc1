"""thermbench.io.bags: every format opens, streams in order, and damage becomes BagError."""

from __future__ import annotations

import random
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from thermbench.errors import BagError, InputError
from thermbench.geometry import Intrinsics, pose_matrix
from thermbench.io.bags import TopicInfo, open_bag
from thermbench.io.bagwrite import BagWriter, Transform, bag_path
from thermbench.io.messages import decode_image, pose_stamped_to_matrix

FORMATS = ('ros1', 'ros2', 'mcap')
N = 8
T0 = 1_700_000_000_000_000_000
DT = 50_000_000
CAM = Intrinsics(width=16, height=12, fx=14.0, fy=14.0, cx=7.5, cy=5.5)


def frames(seed: int = 0) -> dict[str, list[np.ndarray]]:
    rng = np.random.default_rng(seed)
    return {
        'mono16': [rng.integers(0, 65535, (12, 16), dtype=np.uint16) for _ in range(N)],
        '16UC1': [rng.integers(0, 65535, (12, 16), dtype=np.uint16) for _ in range(N)],
        'rgb8': [rng.integers(0, 255, (12, 16, 3), dtype=np.uint8) for _ in range(N)],
        '32FC1': [rng.random((12, 16), dtype=np.float32) * 10 for _ in range(N)],
    }


TOPIC_OF = {
    'mono16': '/thermal/image_raw',
    '16UC1': '/camera/depth/image_rect_raw',
    'rgb8': '/camera/color/image_raw',
    '32FC1': '/predicted/depth',
}


def write_sample(path: Path, fmt: str, seed: int = 0) -> Path:
    """A small recording: four image streams, camera_info, mocap poses and tf_static."""
    out = bag_path(path, fmt)  # type: ignore[arg-type]
    images = frames(seed)
    with BagWriter(out, fmt=fmt) as w:  # type: ignore[arg-type]
        w.write_transforms(
            '/tf_static',
            stamp_ns=T0,
            log_ns=T0,
            transforms=[
                Transform('body', 'thermal', pose_matrix([0.1, 0.0, 0.02], [0, 0, 0, 1])),
                Transform(
                    'thermal', 'thermal_optical', pose_matrix([0, 0, 0], [-0.5, 0.5, -0.5, 0.5])
                ),
            ],
        )
        for i in range(N):
            t = T0 + i * DT
            for k, (encoding, topic) in enumerate(TOPIC_OF.items()):
                w.write_image(
                    topic,
                    stamp_ns=t,
                    log_ns=t + 1000 * (k + 1),
                    frame_id=topic.split('/')[1] + '_optical',
                    image=images[encoding][i],
                    encoding=encoding,
                )
            w.write_camera_info(
                '/thermal/camera_info', stamp_ns=t, log_ns=t + 500, frame_id='x', intrinsics=CAM
            )
            w.write_pose(
                '/mocap/pose', stamp_ns=t, log_ns=t + 9000, frame_id='world', pose=np.eye(4)
            )
    return out


@pytest.fixture(scope='module')
def sample_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp('bags')
    bags = {fmt: write_sample(root / f'sample_{fmt}', fmt) for fmt in FORMATS}
    bags['db3'] = bags['ros2'] / f'{bags["ros2"].name}.db3'
    return bags


def read_everything(path: Path, **kwargs: bool) -> int:
    with open_bag(path, **kwargs) as bag:
        _ = bag.topics
        return sum(1 for _ in bag.messages())


# -- reading ----------------------------------------------------------------------------


@pytest.mark.parametrize('fmt', [*FORMATS, 'db3'])
def test_open_bag_reports_summary_and_topic_table_of_every_format(
    sample_bags: dict[str, Path], fmt: str
) -> None:
    with open_bag(sample_bags[fmt]) as bag:
        assert bag.format == ('ros2' if fmt == 'db3' else fmt)
        assert bag.message_count == 1 + N * 6
        assert bag.start_ns == T0
        assert bag.end_ns == T0 + (N - 1) * DT + 9000
        assert bag.duration_s == pytest.approx(((N - 1) * DT + 9000) / 1e9)
        index = bag.topics  # from the bag's index: counts and first images, no times
        assert index['/thermal/image_raw'].first_ns is None
        assert index['/thermal/image_raw'].rate_hz is None
        topics = bag.scan()
        assert list(topics) == sorted(topics)
        for name, info in index.items():
            assert (info.msgtype, info.count, info.encoding, info.width, info.frame_id) == (
                topics[name].msgtype,
                topics[name].count,
                topics[name].encoding,
                topics[name].width,
                topics[name].frame_id,
            )
        thermal = topics['/thermal/image_raw']
        assert thermal.rate_hz == pytest.approx((N - 1) / ((N - 1) * DT / 1e9))
        assert thermal == TopicInfo(
            name='/thermal/image_raw',
            msgtype='sensor_msgs/msg/Image',
            count=N,
            first_ns=T0 + 1000,
            last_ns=T0 + (N - 1) * DT + 1000,
            rate_hz=thermal.rate_hz,
            encoding='mono16',
            width=16,
            height=12,
            frame_id='thermal_optical',
        )
        tf = topics['/tf_static']
        assert (tf.count, tf.rate_hz, tf.encoding, tf.frame_id) == (1, None, None, None)
        assert topics['/thermal/camera_info'].msgtype == 'sensor_msgs/msg/CameraInfo'
        assert topics['/camera/color/image_raw'].encoding == 'rgb8'


@pytest.mark.parametrize('fmt', FORMATS)
@pytest.mark.parametrize('encoding', list(TOPIC_OF))
def test_images_round_trip_bit_exact_through_every_format(
    sample_bags: dict[str, Path], fmt: str, encoding: str
) -> None:
    expected = frames()[encoding]
    with open_bag(sample_bags[fmt]) as bag:
        got = [decode_image(msg) for _, _, msg in bag.messages([TOPIC_OF[encoding]])]
    assert len(got) == N
    for a, b in zip(got, expected, strict=True):
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize('fmt', FORMATS)
def test_messages_stream_in_receive_time_order_and_filter_by_topic_and_time(
    sample_bags: dict[str, Path], fmt: str
) -> None:
    with open_bag(sample_bags[fmt]) as bag:
        times = [t for _, t, _ in bag.messages()]
        assert times == sorted(times)
        assert len(times) == bag.message_count
        start, end = T0 + 2 * DT, T0 + 5 * DT + 1000
        picked = list(
            bag.messages(['/thermal/image_raw', '/mocap/pose'], start_ns=start, end_ns=end)
        )
    assert {topic for topic, _, _ in picked} == {'/thermal/image_raw', '/mocap/pose'}
    assert all(start <= t < end for _, t, _ in picked)
    # thermal at +1000 ns of frames 2..4 (frame 5's is at exactly end: excluded), poses 2..4
    assert len(picked) == 6


def test_messages_of_a_topic_not_in_the_bag_is_an_input_error_listing_its_topics(
    sample_bags: dict[str, Path],
) -> None:
    with open_bag(sample_bags['ros1']) as bag, pytest.raises(InputError) as err:
        bag.messages(['/nope'])
    assert '/nope' in str(err.value)
    assert '/thermal/image_raw' in str(err.value)


@pytest.mark.parametrize('fmt', FORMATS)
def test_tf_static_of_every_format_composes_into_a_chain(
    sample_bags: dict[str, Path], fmt: str
) -> None:
    # ROS1 bags carry tf2_msgs/TFMessage's definition; rosbags deserialises it from that.
    with open_bag(sample_bags[fmt]) as bag:
        tree = bag.static_transforms()
    assert tree.frames == {'body', 'thermal', 'thermal_optical'}
    t = tree.lookup(target='body', source='thermal_optical')
    expected = pose_matrix([0.1, 0.0, 0.02], [0, 0, 0, 1]) @ pose_matrix(
        [0, 0, 0], [-0.5, 0.5, -0.5, 0.5]
    )
    np.testing.assert_allclose(t, expected, atol=1e-12)


def test_static_transforms_of_a_bag_without_tf_static_is_empty(tmp_path: Path) -> None:
    path = tmp_path / 'poses.mcap'
    with BagWriter(path, fmt='mcap') as w:
        w.write_pose('/mocap/pose', stamp_ns=T0, log_ns=T0, frame_id='world', pose=np.eye(4))
    with open_bag(path) as bag:
        assert len(bag.static_transforms()) == 0


def test_bag_cannot_be_read_after_close(sample_bags: dict[str, Path]) -> None:
    bag = open_bag(sample_bags['mcap'])
    bag.close()
    bag.close()
    with pytest.raises(RuntimeError, match='closed'):
        _ = bag.message_count


# -- missing, empty and foreign input ---------------------------------------------------


def assert_one_line_naming(err: BaseException, name: str) -> None:
    text = str(err)
    assert name in text
    assert '\n' not in text
    assert 'Traceback' not in text


def test_missing_path_is_a_bag_error(tmp_path: Path) -> None:
    with pytest.raises(BagError, match='no such file') as err:
        open_bag(tmp_path / 'gone.bag')
    assert_one_line_naming(err.value, 'gone.bag')


@pytest.mark.parametrize('suffix', ['.bag', '.db3', '.mcap'])
def test_empty_file_is_a_bag_error_saying_empty(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f'empty{suffix}'
    path.touch()
    with pytest.raises(BagError, match='empty file') as err:
        open_bag(path)
    assert_one_line_naming(err.value, path.name)


@pytest.mark.parametrize('suffix', ['.bag', '.db3', '.mcap'])
def test_text_file_renamed_as_a_bag_is_a_bag_error_saying_not_a_bag(
    tmp_path: Path, suffix: str
) -> None:
    path = tmp_path / f'notes{suffix}'
    path.write_text('these are my notes, not a recording\n' * 20)
    with pytest.raises(BagError, match='not a') as err:
        open_bag(path)
    assert_one_line_naming(err.value, path.name)


def test_bag_of_one_format_under_another_suffix_says_which_to_rename_to(
    sample_bags: dict[str, Path], tmp_path: Path
) -> None:
    path = tmp_path / 'really_mcap.bag'
    shutil.copy(sample_bags['mcap'], path)
    with pytest.raises(BagError, match=r'rename it to really_mcap\.mcap'):
        open_bag(path)


def test_unknown_suffix_is_a_bag_error(tmp_path: Path) -> None:
    path = tmp_path / 'recording.txt'
    path.write_text('x')
    with pytest.raises(BagError, match=r"suffix '\.txt'"):
        open_bag(path)


@pytest.mark.parametrize('content', ['empty', 'text', 'named_bag'])
def test_directory_that_is_not_a_ros2_bag_is_a_bag_error(tmp_path: Path, content: str) -> None:
    path = tmp_path / ('x.bag' if content == 'named_bag' else 'folder')
    path.mkdir()
    if content == 'text':
        (path / 'readme.txt').write_text('hello')
    with pytest.raises(BagError, match=r'without metadata\.yaml') as err:
        open_bag(path)
    assert_one_line_naming(err.value, path.name)


def test_ros2_directory_without_metadata_points_to_the_storage_file_inside(
    sample_bags: dict[str, Path], tmp_path: Path
) -> None:
    path = tmp_path / 'nometa'
    shutil.copytree(sample_bags['ros2'], path)
    (path / 'metadata.yaml').unlink()
    with pytest.raises(BagError, match=r'it holds sample_ros2\.db3'):
        open_bag(path)


@pytest.mark.parametrize('damage', ['missing_db3', 'garbled_yaml', 'foreign_yaml', 'empty_db3'])
def test_broken_ros2_directory_is_a_bag_error(
    sample_bags: dict[str, Path], tmp_path: Path, damage: str
) -> None:
    path = tmp_path / 'broken'
    shutil.copytree(sample_bags['ros2'], path)
    db3 = path / 'sample_ros2.db3'
    if damage == 'missing_db3':
        db3.unlink()
    elif damage == 'garbled_yaml':
        (path / 'metadata.yaml').write_text(': : [\n')
    elif damage == 'foreign_yaml':
        (path / 'metadata.yaml').write_text('hello: 1\n')
    else:
        db3.write_bytes(b'')
    with pytest.raises(BagError) as err:
        read_everything(path)
    assert_one_line_naming(err.value, 'broken')


# -- truncated and garbled bags ---------------------------------------------------------


def damaged_copy(src: Path, dst: Path, damage: str) -> Path:
    data = bytearray(src.read_bytes())
    n = len(data)
    if damage == 'half':
        data = data[: n // 2]
    elif damage == 'tail':
        data = data[: n - 100]
    elif damage == 'in_magic':
        data = data[:5]
    elif damage == 'zeroed_middle':
        data[n // 2 : n // 2 + 1024] = bytes(1024)
    dst.write_bytes(bytes(data))
    return dst


# The tail of a sqlite file can be free pages (measured: cutting 100 bytes reads fine).
DAMAGES = [
    ('ros1', 'half'),
    ('ros1', 'tail'),
    ('ros1', 'in_magic'),
    ('ros1', 'zeroed_middle'),
    ('db3', 'half'),
    ('db3', 'in_magic'),
    ('db3', 'zeroed_middle'),
    ('mcap', 'half'),
    ('mcap', 'tail'),
    ('mcap', 'in_magic'),
    ('mcap', 'zeroed_middle'),
]
REMEDY = {'ros1': 'rosbag reindex', 'db3': '.recover', 'mcap': '--salvage'}


@pytest.mark.parametrize(('fmt', 'damage'), DAMAGES)
def test_truncated_or_garbled_bag_is_one_bag_error_naming_file_and_remedy(
    sample_bags: dict[str, Path], tmp_path: Path, fmt: str, damage: str
) -> None:
    src = sample_bags[fmt]
    path = damaged_copy(src, tmp_path / f'damaged{src.suffix}', damage)
    with pytest.raises(BagError) as err:
        read_everything(path)
    assert_one_line_naming(err.value, path.name)
    assert REMEDY[fmt] in str(err.value)


def test_db3_damaged_in_a_message_fails_while_streaming_as_a_bag_error(tmp_path: Path) -> None:
    # Frames of 8 KiB spill into sqlite overflow pages, which opening the database does not
    # touch; a zeroed one makes apsw raise CorruptError mid-iteration (measured).
    rng = np.random.default_rng(2)
    with BagWriter(tmp_path / 'big', fmt='ros2') as w:
        for i in range(10):
            image = rng.integers(0, 65535, (64, 64), dtype=np.uint16)
            w.write_image('/t', stamp_ns=i, log_ns=i, frame_id='t', image=image, encoding='mono16')
    data = (tmp_path / 'big' / 'big.db3').read_bytes()
    path = tmp_path / 'mid.db3'
    pages = len(data) // 4096
    for page in range(pages // 2, pages):
        damaged = bytearray(data)
        damaged[page * 4096 : (page + 1) * 4096] = bytes(4096)
        path.write_bytes(bytes(damaged))
        try:
            bag = open_bag(path)
        except BagError:
            continue  # this page is one sqlite reads when opening
        read = 0
        try:
            with bag:
                for _ in bag.messages():
                    read += 1
        except BagError as err:
            assert read > 0
            assert 'corrupt sqlite3 database' in str(err)
            assert_one_line_naming(err, 'mid.db3')
            return
    pytest.fail('no damaged page surfaced while streaming')


@pytest.mark.parametrize('fmt', ['ros1', 'db3', 'mcap'])
def test_random_damage_never_leaks_a_lower_layer_exception(
    sample_bags: dict[str, Path], tmp_path: Path, fmt: str
) -> None:
    src = sample_bags[fmt]
    data = src.read_bytes()
    rng = random.Random(fmt)
    path = tmp_path / f'fuzz{src.suffix}'
    outcomes = set()
    for _ in range(25):
        damaged = bytearray(data)
        if rng.random() < 0.3:
            damaged = damaged[: rng.randrange(1, len(data))]
        else:
            pos, size = rng.randrange(len(data)), rng.choice([1, 4, 64, 2048])
            damaged[pos : pos + size] = bytes(rng.randrange(256) for _ in range(size))
        path.write_bytes(bytes(damaged))
        try:
            read_everything(path)
            outcomes.add('read')
        except BagError as err:
            assert_one_line_naming(err, path.name)
            outcomes.add('error')
    assert 'error' in outcomes


# -- MCAP salvage -----------------------------------------------------------------------


@pytest.fixture(scope='module')
def big_mcap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # Random 128 KiB frames do not compress: 24 of them fill three 1 MiB MCAP chunks.
    path = tmp_path_factory.mktemp('salvage') / 'long.mcap'
    rng = np.random.default_rng(1)
    with BagWriter(path, fmt='mcap') as w:
        for i in range(24):
            t = T0 + i * DT
            image = rng.integers(0, 65535, (256, 256), dtype=np.uint16)
            w.write_image(
                '/thermal/image_raw',
                stamp_ns=t,
                log_ns=t,
                frame_id='thermal',
                image=image,
                encoding='mono16',
            )
    return path


def test_truncated_mcap_salvage_recovers_the_messages_before_the_break(
    big_mcap: Path, tmp_path: Path
) -> None:
    data = big_mcap.read_bytes()
    path = tmp_path / 'cut.mcap'
    path.write_bytes(data[: int(len(data) * 0.8)])
    with pytest.raises(BagError, match='--salvage'):
        open_bag(path)
    with open_bag(path, salvage=True) as bag:
        info = bag.topics['/thermal/image_raw']
        images = [decode_image(m) for _, _, m in bag.messages()]
        assert bag.salvage_note is not None
        assert 'unreadable from byte' in bag.salvage_note
        assert bag.message_count == info.count == len(images)
    assert 0 < len(images) < 24
    assert info.encoding == 'mono16'
    assert all(im.shape == (256, 256) for im in images)


def test_salvage_of_an_intact_mcap_reads_everything_and_notes_nothing(big_mcap: Path) -> None:
    with open_bag(big_mcap, salvage=True) as bag:
        assert bag.salvage_note is None
        assert bag.message_count == 24
        assert bag.start_ns == T0
        assert bag.end_ns == T0 + 23 * DT
        first = next(iter(bag.messages(start_ns=T0 + 5 * DT)))
    assert first[1] == T0 + 5 * DT


def test_salvage_opens_other_formats_normally(sample_bags: dict[str, Path]) -> None:
    assert read_everything(sample_bags['ros1'], salvage=True) == 1 + N * 6
    assert read_everything(sample_bags['ros2'], salvage=True) == 1 + N * 6


def test_ros2_bag_without_embedded_definitions_is_read_with_the_humble_types(
    tmp_path: Path,
) -> None:
    path = tmp_path / 'old'
    with BagWriter(path, fmt='ros2') as w:
        w.write_pose('/mocap/pose', stamp_ns=T0, log_ns=T0, frame_id='world', pose=np.eye(4))
    db3 = path / 'old.db3'
    # Bags from early ROS2 releases carry no message definitions at all.
    with sqlite3.connect(db3) as db:
        db.execute('DELETE FROM message_definitions')
    db.close()
    with open_bag(db3) as bag:
        [(_, _, msg)] = list(bag.messages())
    assert pose_stamped_to_matrix(msg).tolist() == np.eye(4).tolist()
