"""TUM RGB-D sequences written atomically, and TUM trajectory files read strictly."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from thermbench.errors import InputError, ThermbenchError
from thermbench.io import tum
from thermbench.io.tum import (
    SequenceWriter,
    read_associations,
    read_image_list,
    read_trajectory,
    trajectory_text,
    write_trajectory,
)

STAMPS = (1700000000.05, 1700000000.0833333, 1700000000.1166667)


def _frame(seed: int, shape: tuple[int, int] = (12, 16)) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    image = rng.integers(0, 256, shape, dtype=np.uint8)
    depth = rng.uniform(0.3, 5.0, shape).astype(np.float32)
    return image, depth


def _write(path: Path, **kwargs: Any) -> None:
    with SequenceWriter(path, **kwargs) as seq:
        for i, stamp in enumerate(STAMPS):
            image, depth = _frame(i)
            seq.add(stamp, image, depth, raw=np.full(image.shape, 21000 + i, np.uint16))


def test_a_sequence_has_the_tum_layout_headers_and_associations(tmp_path: Path) -> None:
    seq_dir = tmp_path / 'seq'
    with SequenceWriter(seq_dir, source='line.bag') as seq:
        for i in (2, 0, 1):  # added out of order: the lists are sorted by stamp
            seq.add(STAMPS[i], *_frame(i))
        seq.add(1700000000.15, _frame(3)[0], None)  # a frame without depth
        assert seq.frames == 4
    names = ['1700000000.050000', '1700000000.083333', '1700000000.116667']
    assert (seq_dir / 'rgb.txt').read_text() == (
        "# color images\n# file: 'line.bag'\n# timestamp filename\n"
        + ''.join(f'{n} rgb/{n}.png\n' for n in [*names, '1700000000.150000'])
    )
    assert (seq_dir / 'depth.txt').read_text() == (
        "# depth maps\n# file: 'line.bag'\n# timestamp filename\n"
        + ''.join(f'{n} depth/{n}.png\n' for n in names)
    )
    assoc = (seq_dir / 'associations.txt').read_text()
    assert assoc == ''.join(f'{n} rgb/{n}.png {n} depth/{n}.png\n' for n in names)
    assert not any(line.startswith('#') for line in assoc.splitlines())  # rgbd_tum reads all
    parsed = read_associations(seq_dir / 'associations.txt')
    assert [a.rgb_file for a in parsed] == [f'rgb/{n}.png' for n in names]
    assert [a.depth_stamp_s for a in parsed] == pytest.approx(STAMPS, abs=1e-6)
    assert all(
        (seq_dir / a.rgb_file).is_file() and (seq_dir / a.depth_file).is_file() for a in parsed
    )
    assert [f for _, f in read_image_list(seq_dir / 'rgb.txt')][-1] == 'rgb/1700000000.150000.png'
    assert not (seq_dir / 'thermal_raw').exists()
    assert not (tmp_path / 'seq.partial').exists()


def test_images_and_depth_are_written_exactly(tmp_path: Path) -> None:
    seq_dir = tmp_path / 'seq'
    image, _ = _frame(0, (6, 5))
    depth = np.array(
        [[0.0, 1.0, 2.5, 13.107, 13.2]] + [[0.2, 0.4, 0.6, 0.8, 1.0]] * 5, dtype=np.float32
    )
    bgr = np.dstack([image, 255 - image, image // 2])
    raw = np.arange(30, dtype=np.uint16).reshape(6, 5) * 2000 + 7
    with SequenceWriter(seq_dir, keep_raw=True, depth_factor=5000.0) as seq:
        seq.add(1.0, image, depth, raw=raw)
        seq.add(2.0, bgr, depth, raw=raw)
    gray = cv2.imread(str(seq_dir / 'rgb/1.000000.png'), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(gray, image)
    np.testing.assert_array_equal(
        cv2.imread(str(seq_dir / 'rgb/2.000000.png'), cv2.IMREAD_UNCHANGED), bgr
    )
    png = cv2.imread(str(seq_dir / 'depth/1.000000.png'), cv2.IMREAD_UNCHANGED)
    assert png.dtype == np.uint16
    assert png[0].tolist() == [0, 5000, 12500, 65535, 0]  # 13.2 m does not fit: 0, not 65535
    np.testing.assert_array_equal(png[1:], np.rint(depth[1:].astype(np.float64) * 5000))
    back = cv2.imread(str(seq_dir / 'thermal_raw/2.000000.png'), cv2.IMREAD_UNCHANGED)
    assert back.dtype == np.uint16
    np.testing.assert_array_equal(back, raw)  # bit-exact


def test_an_exception_leaves_neither_the_sequence_nor_a_partial_one(tmp_path: Path) -> None:
    seq_dir = tmp_path / 'seq'
    with pytest.raises(RuntimeError, match='boom'), SequenceWriter(seq_dir) as seq:
        seq.add(1.0, *_frame(0))
        assert (tmp_path / 'seq.partial' / 'rgb').is_dir()
        raise RuntimeError('boom')
    assert not seq_dir.exists()
    assert not (tmp_path / 'seq.partial').exists()


def test_an_existing_sequence_is_refused_without_force(tmp_path: Path) -> None:
    seq_dir = tmp_path / 'seq'
    seq_dir.mkdir()
    (seq_dir / 'mine.txt').write_text('keep')
    with pytest.raises(InputError, match='--force'):
        _write(seq_dir)
    assert (seq_dir / 'mine.txt').read_text() == 'keep'
    assert not (tmp_path / 'seq.partial').exists()


def test_force_replaces_only_at_the_successful_end(tmp_path: Path) -> None:
    seq_dir = tmp_path / 'seq'
    seq_dir.mkdir()
    (seq_dir / 'old.txt').write_text('old')
    with pytest.raises(ValueError), SequenceWriter(seq_dir, force=True) as seq:
        seq.add(1.0, *_frame(0))
        assert (seq_dir / 'old.txt').exists()  # still the old sequence while writing
        seq.add(2.0, np.zeros((3, 3), np.float32))  # not an 8-bit image
    assert (seq_dir / 'old.txt').exists()
    _write(seq_dir, force=True)
    assert not (seq_dir / 'old.txt').exists()
    assert (seq_dir / 'associations.txt').is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['seq']


def test_a_stale_partial_directory_is_cleared(tmp_path: Path) -> None:
    (tmp_path / 'seq.partial' / 'rgb').mkdir(parents=True)
    (tmp_path / 'seq.partial' / 'rgb' / '9.000000.png').write_bytes(b'junk')
    _write(tmp_path / 'seq')
    assert not (tmp_path / 'seq' / 'rgb' / '9.000000.png').exists()


def test_extra_files_are_written_into_the_sequence(tmp_path: Path) -> None:
    seq_dir = tmp_path / 'seq'
    poses = np.stack([np.eye(4)] * 2)
    with SequenceWriter(seq_dir) as seq:
        seq.add(1.0, *_frame(0))
        seq.write_text('orbslam3.yaml', '%YAML:1.0\n')
        seq.write_json('thermbench.json', {'frames': 1, 'drops': {'thermal': 0}})
        seq.write_trajectory('groundtruth.txt', [1.0, 2.0], poses)
        with pytest.raises(ValueError, match='written by SequenceWriter'):
            seq.write_text('associations.txt', '')
        with pytest.raises(ValueError, match='inside the sequence'):
            seq.write_text('../escape.txt', '')
    assert (seq_dir / 'orbslam3.yaml').read_text() == '%YAML:1.0\n'
    assert '"drops": {\n    "thermal": 0' in (seq_dir / 'thermbench.json').read_text()
    gt = (seq_dir / 'groundtruth.txt').read_text().splitlines()
    assert gt[0] == '# timestamp tx ty tz qx qy qz qw'
    assert len(gt) == 3
    assert not (tmp_path / 'escape.txt').exists()


def test_bad_frames_are_refused(tmp_path: Path) -> None:
    with SequenceWriter(tmp_path / 'seq') as seq:
        seq.add(1.0, *_frame(0))
        with pytest.raises(InputError, match=r'two frames have the stamp 1\.000000'):
            seq.add(1.0000001, *_frame(1))
        image, depth = _frame(2)
        depth[0, 0] = np.nan
        with pytest.raises(ValueError, match='NaN'):
            seq.add(2.0, image, depth)
        with pytest.raises(ValueError, match='differ in size'):
            seq.add(3.0, image, depth[:5])
    with pytest.raises(InputError, match='depth factor'):
        SequenceWriter(tmp_path / 'other', depth_factor=0.0)


def test_an_encoding_failure_propagates_and_cleans_up(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def fail(path: Path, image: np.ndarray) -> None:
        raise OSError(28, 'No space left on device')

    monkeypatch.setattr(tum, '_encode_png', fail)
    with pytest.raises(ThermbenchError, match='No space left on device'):
        _write(tmp_path / 'seq')
    assert not (tmp_path / 'seq').exists()
    assert not (tmp_path / 'seq.partial').exists()


def test_frames_in_flight_are_bounded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = tum._encode_png
    finished = 0
    lock = threading.Lock()

    def slow(path: Path, image: np.ndarray) -> None:
        nonlocal finished
        time.sleep(0.005)
        real(path, image)
        with lock:
            finished += 1

    monkeypatch.setattr(tum, '_encode_png', slow)
    in_flight = []
    with SequenceWriter(tmp_path / 'seq', workers=2) as seq:
        for i in range(30):
            seq.add(float(i), *_frame(i))
            with lock:
                in_flight.append(2 * (i + 1) - finished)
    assert max(in_flight) <= 4  # 2 x workers PNGs, however fast frames arrive
    assert len(list((tmp_path / 'seq' / 'depth').iterdir())) == 30


def test_workers_zero_encodes_inline(tmp_path: Path) -> None:
    _write(tmp_path / 'seq', workers=0)
    assert len(read_associations(tmp_path / 'seq' / 'associations.txt')) == 3


def _random_poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    poses[:, :3, 3] = rng.uniform(-20, 20, (n, 3))
    return poses


def test_a_trajectory_round_trips_to_1e_9(tmp_path: Path) -> None:
    stamps = 1700000000.0 + np.cumsum(np.random.default_rng(1).uniform(0.01, 0.05, 50))
    poses = _random_poses(50)
    write_trajectory(tmp_path / 'gt.txt', stamps, poses)
    text = (tmp_path / 'gt.txt').read_text()
    assert text.startswith('# timestamp tx ty tz qx qy qz qw\n')
    assert len(text.splitlines()[1].split()) == 8
    back_stamps, back_poses = read_trajectory(tmp_path / 'gt.txt')
    np.testing.assert_allclose(back_stamps, stamps, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back_poses, poses, rtol=0, atol=1e-9)
    assert trajectory_text(stamps[:1], poses[:1], header=False).count('\n') == 1


def test_reading_tolerates_comments_blank_lines_and_commas(tmp_path: Path) -> None:
    path = tmp_path / 'est.txt'
    path.write_text(
        '# written by ORB-SLAM3\n\n1.5 1 2 3 0 0 0 1\n  \n'
        '2.5,1,2,3,0,0,0.7071068,0.7071068\n'
        '3.5\t1\t2\t3\t0\t0\t0\t1.000001\n'
    )
    stamps, poses = read_trajectory(path)
    assert stamps.tolist() == [1.5, 2.5, 3.5]
    np.testing.assert_allclose(
        poses[1][:3, :3], Rotation.from_euler('z', 90, degrees=True).as_matrix(), atol=1e-6
    )
    np.testing.assert_allclose(poses[:, :3, 3], [[1, 2, 3]] * 3)


@pytest.mark.parametrize(
    ('line', 'message'),
    [
        ('1.0 1 2 3 0 0 0', 'expected 8 columns'),
        ('1.0 1 2 3 0 0 0 1 9', 'expected 8 columns'),
        ('1.0 1 nan 3 0 0 0 1', 'NaN or infinite'),
        ('1.0 1 2 inf 0 0 0 1', 'NaN or infinite'),
        ('1.0 1 2 x 0 0 0 1', 'not a number'),
        ('1.0 0 0 0 1 2 3 0', 'quaternion'),
    ],
)
def test_a_malformed_trajectory_line_names_file_and_line(
    tmp_path: Path, line: str, message: str
) -> None:
    path = tmp_path / 'bad.txt'
    path.write_text(f'# header\n0.5 0 0 0 0 0 0 1\n{line}\n')
    with pytest.raises(InputError, match=message) as err:
        read_trajectory(path)
    assert f'{path}:3:' in str(err.value)


def test_an_empty_trajectory_reads_as_no_poses(tmp_path: Path) -> None:
    (tmp_path / 'empty.txt').write_text('# nothing tracked\n')
    stamps, poses = read_trajectory(tmp_path / 'empty.txt')
    assert stamps.shape == (0,)
    assert poses.shape == (0, 4, 4)
    with pytest.raises(InputError, match='cannot read'):
        read_trajectory(tmp_path / 'missing.txt')


def test_malformed_associations_are_refused(tmp_path: Path) -> None:
    path = tmp_path / 'associations.txt'
    path.write_text('1.0 rgb/1.0.png 1.0 depth/1.0.png\n2.0 rgb/2.0.png\n')
    with pytest.raises(InputError, match=r'associations.txt:2: expected "t rgb_file t depth_file"'):
        read_associations(path)
    path.write_text('# a comment, as associate.py allows\n1.0,rgb/1.png,1.01,depth/1.png\n')
    assert read_associations(path)[0].depth_stamp_s == 1.01


# --- one set of TUM rules: the sequence's reader and the evaluation's ------------------

_SHARED = {
    'seven columns': ('1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n', ':2: expected 8 columns'),
    'not a number': ('1 0 0 0 0 0 0 1\n2 a 0 0 0 0 0 1\n', ":2: not a number in '2 a"),
    'infinite': ('1 0 0 0 0 0 0 1\n2 inf 0 0 0 0 0 1\n', ':2: NaN or infinite value'),
    'nan then seven': ('1 nan 0 0 0 0 0 1\n2 0 0 0 0 0 1\n', ':2: expected 8 columns'),
}


@pytest.mark.parametrize('case', sorted(_SHARED))
def test_the_sequence_and_evaluation_readers_refuse_a_line_alike(tmp_path: Path, case: str) -> None:
    from thermbench.errors import TrajectoryError
    from thermbench.evaluation.formats import read_tum

    text, needle = _SHARED[case]
    path = tmp_path / 'traj.txt'
    path.write_text(text)
    messages = []
    for reader in (read_trajectory, read_tum):
        with pytest.raises(TrajectoryError) as caught:
            reader(path)
        messages.append(str(caught.value))
    assert messages[0] == messages[1] and f'{path}{needle}' in messages[0]


def test_both_readers_read_the_same_poses_and_only_evaluation_sorts(tmp_path: Path) -> None:
    from thermbench.evaluation.formats import read_tum

    rng = np.random.default_rng(4)
    quat = Rotation.random(5, random_state=5).as_quat()
    lines = [
        '\ufeff# a byte order mark and a comment',
        *(f'{t:.6f},{x:.4f}\t{y:.4f} {z:.4f} {q[0]} {q[1]} {q[2]} {q[3]}'
          for t, (x, y, z), q in zip([3, 1, 2, 5, 4], rng.normal(size=(5, 3)), quat, strict=True)),
    ]  # fmt: skip
    path = tmp_path / 'traj.txt'
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    stamps, poses = read_trajectory(path)
    assert stamps.tolist() == [3, 1, 2, 5, 4]  # file order: slam judges what was written
    evaluated = read_tum(path)
    order = np.argsort(stamps, kind='stable')
    assert evaluated.stamps_s.tolist() == stamps[order].tolist()
    assert np.array_equal(evaluated.xyz, poses[order, :3, 3])


def test_the_evaluation_reader_is_built_on_the_sequence_rules() -> None:
    from thermbench.evaluation import formats

    assert formats.tum_values is tum.tum_values and formats.read_table is tum.read_table


def test_training_reads_associations_with_the_sequence_reader(tmp_path: Path) -> None:
    from thermbench.errors import SequenceError
    from thermbench.train.data import load_sequence

    seq = tmp_path / 'seq'
    (seq / 'thermal_raw').mkdir(parents=True)
    (seq / 'associations.txt').write_text('1.0 rgb/1.png 1.0\n')  # a line cut short
    with pytest.raises(SequenceError, match=r'associations.txt:1: expected "t rgb_file'):
        load_sequence(seq)


def test_every_png_kind_decodes_to_its_array_in_opencv_and_pillow(tmp_path: Path) -> None:
    """The encoder settings (Huffman-only gray, RLE depth) are lossless to any PNG reader."""
    from PIL import Image

    rng = np.random.default_rng(7)
    # Frame-sized and textured like a frame (smooth gradients, noise, flat runs, holes).
    ramp = np.add.outer(np.arange(512), np.arange(640)).astype(np.float64)
    gray = (np.clip(ramp / 5 + rng.normal(0, 6, ramp.shape), 0, 255)).astype(np.uint8)
    depth = (1.0 + ramp / 400 + rng.normal(0, 0.01, ramp.shape)).astype(np.float32)
    depth[100:180, 200:400] = 0.0
    raw = (21000 + ramp * 3 + rng.normal(0, 20, ramp.shape)).astype(np.uint16)
    bgr = np.dstack([gray, 255 - gray, gray // 2])
    with SequenceWriter(tmp_path / 'seq', keep_raw=True) as seq:
        seq.add(1.0, gray, depth, raw=raw)
        seq.add(2.0, bgr, depth, raw=raw)
    want_depth = np.rint(depth.astype(np.float64) * 5000).astype(np.uint16)
    for name, want in [
        ('rgb/1.000000.png', gray),
        ('rgb/2.000000.png', bgr),
        ('depth/1.000000.png', want_depth),
        ('thermal_raw/1.000000.png', raw),
    ]:
        path = tmp_path / 'seq' / name
        got = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert got.dtype == want.dtype, name
        np.testing.assert_array_equal(got, want, err_msg=name)
        with Image.open(path) as img:
            pil = np.asarray(img)
        if want.ndim == 3:
            pil = pil[..., ::-1]  # Pillow reads RGB, OpenCV wrote BGR
        np.testing.assert_array_equal(pil.astype(want.dtype), want, err_msg=name)


# --- the plain-file fast path reads what the line reader reads -------------------------

_PLAIN = '1700000000.000000000 0.5 -1.25e-3 +3 0 0 0 1\n1700000000.033 1. -.5 2E2 0 0 1 0\n'
_NOT_PLAIN = {
    'tab': _PLAIN.replace(' ', '\t', 1),
    'two spaces': _PLAIN.replace(' ', '  ', 1),
    'space at an end': _PLAIN.replace('\n', ' \n', 1),
    'blank line': _PLAIN.replace('\n', '\n\n', 1),
    'crlf': _PLAIN.replace('\n', '\r\n'),
    'comma': _PLAIN.replace(' ', ',', 1),
    'comment after data': _PLAIN + '# end\n',
    'nan': _PLAIN.replace('0.5', 'nan'),
    'a field that is no number': _PLAIN.replace('0.5', '1e'),
    'seven fields': _PLAIN.replace(' 1\n', '\n', 1),
    'not ascii': '# caf\u00e9\n' + _PLAIN,
}


def _line_reader_values(path: Path) -> np.ndarray:
    table = tum.read_table(path)
    return tum.table_values(path, table.rows, table.numbers)


@pytest.mark.parametrize('head', ['', '# timestamp tx ty tz qx qy qz qw\n', '\ufeff#a\n# b \n'])
@pytest.mark.parametrize('end', ['', '\n'])
def test_a_plain_file_reads_at_once_to_the_line_readers_values(
    tmp_path: Path, head: str, end: str
) -> None:
    rng = np.random.default_rng(7)
    path = tmp_path / 'traj.txt'
    np.savetxt(path, rng.normal(size=(50, 8)) * 10.0 ** rng.integers(-9, 10, (50, 8)), fmt='%.17g')
    body = path.read_text().rstrip('\n')
    for text in (_PLAIN.rstrip('\n'), body):
        path.write_text(head + text + end, encoding='utf-8')
        plain = tum.read_plain(path)
        table = tum.read_table(path)
        assert plain is not None
        assert plain.values.tobytes() == _line_reader_values(path).tobytes()  # the same bits
        assert (plain.numbers, plain.comment) == (table.numbers, table.comment)


@pytest.mark.parametrize('case', sorted(_NOT_PLAIN))
def test_a_file_that_is_not_plain_is_left_to_the_line_reader(tmp_path: Path, case: str) -> None:
    from thermbench.errors import TrajectoryError
    from thermbench.evaluation.formats import read_tum

    path = tmp_path / 'traj.txt'
    path.write_text(_NOT_PLAIN[case], encoding='utf-8')
    assert tum.read_plain(path) is None
    try:
        read_tum(path)  # what the line reader makes of it, message and all
    except TrajectoryError as err:
        assert str(err).startswith(f'{path}:'), err
