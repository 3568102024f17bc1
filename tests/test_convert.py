"""``thermbench convert bag``: simulated and real bags to TUM RGB-D sequences."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from bagread import read_bag

from thermbench.cli.main import main
from thermbench.convert import ConvertOptions, convert_bag
from thermbench.geometry import Intrinsics, invert, pose_matrix
from thermbench.io.bagwrite import BagWriter, Transform
from thermbench.sim import SimOptions, simulate

SCENARIOS = ['bright_line', 'dark_circle', 'uav_corridor']


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Path]:
    """Every scenario in every format: 2.5 s, thermal 160x128, RGB-D 128x96, FFC at 1 s."""
    root = tmp_path_factory.mktemp('convert_bags')
    out = {}
    for scenario in SCENARIOS:
        for fmt, suffix in (('ros1', '.bag'), ('ros2', ''), ('mcap', '.mcap')):
            path = root / f'{scenario}_{fmt}{suffix}'
            simulate(
                path,
                SimOptions(
                    scenario,
                    duration_s=2.5,
                    thermal_size=(160, 128),
                    color_size=(128, 96),
                    seed=11,
                    ffc_interval_s=1.0,
                ),
                fmt=fmt,
            )  # type: ignore[arg-type]
            out[scenario, fmt] = path
    return out


@pytest.fixture(scope='module')
def sequences(
    bags: dict[tuple[str, str], Path], tmp_path_factory: pytest.TempPathFactory
) -> dict[tuple[str, str], Path]:
    root = tmp_path_factory.mktemp('convert_out')
    out = {}
    for (scenario, fmt), bag in bags.items():
        seq = root / f'{scenario}_{fmt}'
        convert_bag(bag, seq)
        out[scenario, fmt] = seq
    return out


def _tree(seq: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(seq)): p.read_bytes()
        for p in sorted(seq.rglob('*'))
        if p.is_file() and p.name != 'thermbench.json'
    }


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_every_format_converts_to_the_same_sequence(
    sequences: dict[tuple[str, str], Path], scenario: str
) -> None:
    ros2 = _tree(sequences[scenario, 'ros2'])
    assert len([k for k in ros2 if k.startswith('rgb/')]) > 20
    for fmt in ('ros1', 'mcap'):
        assert _tree(sequences[scenario, fmt]) == ros2


def test_sequence_layout_follows_the_tum_benchmark(sequences: dict[tuple[str, str], Path]) -> None:
    seq = sequences['bright_line', 'mcap']
    for name in (
        'rgb.txt',
        'depth.txt',
        'associations.txt',
        'groundtruth.txt',
        'orbslam3.yaml',
        'thermbench.json',
    ):
        assert (seq / name).is_file(), name
    assert not seq.with_name(seq.name + '.partial').exists()
    rgb_lines = (seq / 'rgb.txt').read_text().splitlines()
    assert rgb_lines[0].startswith('#') and 'timestamp filename' in ''.join(rgb_lines[:3])
    assert (seq / 'depth.txt').read_text().startswith('#')
    assoc = (seq / 'associations.txt').read_text().splitlines()
    assert not any(line.startswith('#') for line in assoc)  # rgbd_tum reads no comments
    for line in assoc:
        t_rgb, rgb, t_depth, depth = line.split()
        assert rgb == f'rgb/{t_rgb}.png' and depth == f'depth/{t_depth}.png'
        assert len(t_rgb.split('.')[1]) == 6
        assert abs(float(t_rgb) - float(t_depth)) <= 0.02
        assert (seq / rgb).is_file() and (seq / depth).is_file()
    depth = cv2.imread(str(seq / assoc[5].split()[3]), cv2.IMREAD_UNCHANGED)
    image = cv2.imread(str(seq / assoc[5].split()[1]), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and depth.shape == (128, 160)
    assert image.dtype == np.uint8 and image.shape == (128, 160)
    metres = depth[depth > 0] / 5000.0
    assert 0.2 < np.median(metres) < 6.0
    gt = (seq / 'groundtruth.txt').read_text().splitlines()
    assert gt[0].startswith('#') and len(gt[-1].split()) == 8


def test_provenance_counts_ffc_events_and_drops(sequences: dict[tuple[str, str], Path]) -> None:
    meta = json.loads((sequences['dark_circle', 'ros1'] / 'thermbench.json').read_text())
    assert meta['topics']['thermal'] == '/thermal/image_raw'
    assert meta['topics']['depth'] == '/camera/aligned_depth_to_color/image_raw'
    assert meta['dropped']['ffc_frozen'] >= 10  # two FFCs in 2.5 s, ~9 frozen frames each
    assert len(meta['nuc_events']) == 2
    assert meta['frames_written'] == len(
        (sequences['dark_circle', 'ros1'] / 'associations.txt').read_text().splitlines()
    )


def _read_tum(path: Path) -> tuple[np.ndarray, list[np.ndarray]]:
    rows = [line.split() for line in path.read_text().splitlines() if not line.startswith('#')]
    stamps = np.array([float(r[0]) for r in rows])
    return stamps, [
        pose_matrix([float(v) for v in r[1:4]], [float(v) for v in r[4:8]]) for r in rows
    ]


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_converted_depth_reprojects_with_groundtruth_and_thermal_intrinsics(
    sequences: dict[tuple[str, str], Path], scenario: str
) -> None:
    assert _reprojection_error(sequences[scenario, 'mcap'], ((3, 12), (10, 20), (15, 25))) < 0.03


def _reprojection_error(seq: Path, pairs: tuple[tuple[int, int], ...]) -> float:
    """Median relative depth error of frame i's depth moved into frame j with ground truth."""
    cam = json.loads((seq / 'thermbench.json').read_text())['image_camera']
    k = np.array([[cam['fx'], 0, cam['cx']], [0, cam['fy'], cam['cy']], [0, 0, 1]])
    gt_t, gt_poses = _read_tum(seq / 'groundtruth.txt')
    assoc = [line.split() for line in (seq / 'associations.txt').read_text().splitlines()]

    def pose(t: float) -> np.ndarray:
        return gt_poses[int(np.argmin(np.abs(gt_t - t)))]  # mocap at 120 Hz: within 4 ms

    errors = []
    for i, j in pairs:
        za = cv2.imread(str(seq / assoc[i][3]), cv2.IMREAD_UNCHANGED) / 5000.0
        zb = cv2.imread(str(seq / assoc[j][3]), cv2.IMREAD_UNCHANGED) / 5000.0
        t_b_a = invert(pose(float(assoc[j][0]))) @ pose(float(assoc[i][0]))
        v, u = np.nonzero(za > 0)
        pts = np.linalg.inv(k) @ np.vstack([u, v, np.ones_like(u)]) * za[v, u]
        in_b = (t_b_a @ np.vstack([pts, np.ones(pts.shape[1])]))[:3]
        proj = k @ in_b
        ub, vb = np.rint(proj[0] / proj[2]).astype(int), np.rint(proj[1] / proj[2]).astype(int)
        ok = (proj[2] > 0) & (ub >= 0) & (ub < zb.shape[1]) & (vb >= 0) & (vb < zb.shape[0])
        measured = zb[vb[ok], ub[ok]]
        has = measured > 0
        assert has.sum() > 0.2 * za.size
        errors.append(np.abs(in_b[2, ok][has] - measured[has]) / measured[has])
    return float(np.median(np.concatenate(errors)))


def test_image_rgb_writes_the_colour_camera_with_its_depth_and_groundtruth(
    bags: dict[tuple[str, str], Path], tmp_path: Path
) -> None:
    bag = bags['bright_line', 'ros1']
    seq = tmp_path / 'rgbd'
    report = convert_bag(bag, seq, ConvertOptions(image='rgb'))
    recorded = read_bag(bag)
    colour = recorded.messages['/camera/color/image_raw']
    depth = recorded.messages['/camera/aligned_depth_to_color/image_raw']
    assert report.frames_written == len(colour) == report.thermal_frames
    assert report.topics['rgb'] == '/camera/color/image_raw' and report.topics['thermal'] is None
    assoc = [line.split() for line in (seq / 'associations.txt').read_text().splitlines()]
    # The frames as recorded, in OpenCV's BGR order (ORB-SLAM3 reads them with imread).
    _, first = colour[0]
    rgb = first.data.reshape(first.height, first.width, 3)
    written = cv2.imread(str(seq / assoc[0][1]), cv2.IMREAD_UNCHANGED)
    assert written.shape == rgb.shape and np.array_equal(written[..., ::-1], rgb)
    # Depth aligned to colour stays where it was: millimetres * 5 in TUM's factor 5000.
    _, first_depth = depth[0]
    mm = first_depth.data.view(np.uint16).reshape(first_depth.height, first_depth.width)
    png = cv2.imread(str(seq / assoc[0][3]), cv2.IMREAD_UNCHANGED)
    same = np.isclose(png.astype(float), mm.astype(float) * 5, atol=5)
    assert same.mean() > 0.99
    # Ground truth is the colour camera's: depth re-projects with it as well as thermal's does.
    assert _reprojection_error(seq, ((2, 8), (5, 12), (10, 18))) < 0.03
    settings = (seq / 'orbslam3.yaml').read_text()
    assert 'Camera.RGB: 0' in settings
    assert json.loads((seq / 'thermbench.json').read_text())['image_camera']['width'] == 128


def test_image_rgb_refuses_thermal_only_options(
    bags: dict[tuple[str, str], Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'x'
    bag = str(bags['bright_line', 'mcap'])
    _fails(
        capsys, ['convert', 'bag', bag, str(out), '--image', 'rgb', '--keep-raw'], '--keep-raw', out
    )
    _fails(
        capsys,
        ['convert', 'bag', bag, str(out), '--image', 'rgb', '--rgb-topic', '/thermal/image_raw'],
        '/thermal/image_raw',
        out,
    )


# -- the real Boson frames -----------------------------------------------------------------


@pytest.fixture(scope='module')
def boson_bag(boson_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ten real Boson 320 frames as a ROS1 bag with a camera_info (no depth, no gt)."""
    path = tmp_path_factory.mktemp('boson') / 'boson.bag'
    cam = Intrinsics(320, 256, 300.0, 300.0, 159.5, 127.5)
    with BagWriter(path, fmt='ros1') as bag:
        for i in range(10):
            raw = cv2.imread(str(boson_dir / f'raw16_{i}.tiff'), cv2.IMREAD_UNCHANGED)
            t = 1_600_000_000_000_000_000 + i * 33_333_333
            bag.write_image(
                '/flir_boson/image_raw',
                stamp_ns=t,
                log_ns=t + 1000,
                frame_id='boson_camera',
                image=raw,
                encoding='mono16',
            )
            bag.write_camera_info(
                '/flir_boson/camera_info',
                stamp_ns=t,
                log_ns=t + 2000,
                frame_id='boson_camera',
                intrinsics=cam,
            )
    return path


def test_minmax_on_real_boson_frames_equals_flirs_own_agc(
    boson_bag: Path, boson_dir: Path, tmp_path: Path
) -> None:
    seq = tmp_path / 'boson'
    assert (
        main(
            [
                'convert',
                'bag',
                str(boson_bag),
                str(seq),
                '--refine',
                'minmax',
                '--depth',
                'none',
                '--keep-raw',
            ]
        )
        == 0
    )
    images = sorted((seq / 'rgb').iterdir())
    assert len(images) == 10
    for i in (0, 1, 5, 9):
        ours = cv2.imread(str(images[i]), cv2.IMREAD_UNCHANGED)
        flir = cv2.imread(str(boson_dir / f'agc_{i}.tiff'), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(ours, flir)
    raw = cv2.imread(str(sorted((seq / 'thermal_raw').iterdir())[3]), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(
        raw, cv2.imread(str(boson_dir / 'raw16_3.tiff'), cv2.IMREAD_UNCHANGED)
    )


# -- refinement on a dark scenario ---------------------------------------------------------


def _orb_stats(seq: Path) -> tuple[float, float]:
    frames = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted((seq / 'rgb').iterdir())]
    orb = cv2.ORB_create(nfeatures=1000)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    matches, prev = [], None
    for img in frames:
        _, desc = orb.detectAndCompute(img, None)
        if prev is not None and desc is not None:
            matches.append(sum(m.distance < 40 for m in matcher.match(prev, desc)))
        prev = desc
    means = np.array([f.mean() for f in frames])
    return float(np.mean(matches)), float(np.mean(np.abs(np.diff(means))))


def test_default_refinement_beats_minmax_on_a_dark_scenario(tmp_path: Path) -> None:
    bag = tmp_path / 'dark.mcap'
    simulate(
        bag,
        SimOptions(
            'dark_circle', duration_s=4.0, thermal_size=(320, 256), color_size=(64, 48), seed=5
        ),
        fmt='mcap',
    )
    default, minmax = tmp_path / 'default', tmp_path / 'minmax'
    convert_bag(bag, default, ConvertOptions(depth='none'))
    convert_bag(bag, minmax, ConvertOptions(depth='none', refine='minmax'))
    matched_default, flicker_default = _orb_stats(default)
    matched_minmax, flicker_minmax = _orb_stats(minmax)
    print(
        f'ORB matches/frame default {matched_default:.0f} minmax {matched_minmax:.0f}; '
        f'mean brightness change default {flicker_default:.2f} minmax {flicker_minmax:.2f}'
    )
    assert matched_default > 1.5 * matched_minmax
    assert flicker_default < flicker_minmax


# -- options ------------------------------------------------------------------------------


def test_every_start_end_and_colormap(bags: dict[tuple[str, str], Path], tmp_path: Path) -> None:
    seq = tmp_path / 'cut'
    report = convert_bag(
        bags['bright_line', 'mcap'],
        seq,
        ConvertOptions(start_s=0.5, end_s=2.0, every=2, colormap='inferno', depth='none'),
    )
    stamps = [float(p.stem) for p in (seq / 'rgb').iterdir()]
    assert min(stamps) > 1_700_000_000.4 and max(stamps) < 1_700_000_002.05
    assert report.dropped['every'] > 0
    image = cv2.imread(str(next((seq / 'rgb').iterdir())), cv2.IMREAD_UNCHANGED)
    assert image.ndim == 3 and image.shape[2] == 3
    assert not (seq / 'depth').exists() or not any((seq / 'depth').iterdir())


def test_existing_output_is_refused_without_force(
    bags: dict[tuple[str, str], Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    seq = tmp_path / 'seq'
    seq.mkdir()
    (seq / 'mine.txt').write_text('keep')
    assert main(['convert', 'bag', str(bags['bright_line', 'ros1']), str(seq)]) == 2
    assert '--force' in capsys.readouterr().err
    assert (seq / 'mine.txt').read_text() == 'keep'
    assert main(['convert', 'bag', str(bags['bright_line', 'ros1']), str(seq), '--force']) == 0
    assert not (seq / 'mine.txt').exists()


# -- bad input: one line, exit 2, nothing half-written -------------------------------------


def _fails(capsys: pytest.CaptureFixture[str], argv: list[str], needle: str, out: Path) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert 'Traceback' not in err
    assert needle in err, err
    assert not out.exists()
    assert not out.with_name(out.name + '.partial').exists()


@pytest.mark.parametrize('fmt', ['ros1', 'ros2', 'mcap'])
@pytest.mark.parametrize('damage', ['missing', 'empty', 'truncated', 'garbled', 'text'])
def test_damaged_bags_are_one_line(
    bags: dict[tuple[str, str], Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    fmt: str,
    damage: str,
) -> None:
    src = bags['bright_line', fmt]
    storage = next(src.glob('*.db3')) if src.is_dir() else src
    bag = tmp_path / src.name
    if damage != 'missing':
        if src.is_dir():
            shutil.copytree(src, bag)
            target = bag / storage.name
        else:
            shutil.copy(src, bag)
            target = bag
        data = target.read_bytes()
        target.write_bytes(
            {
                'empty': b'',
                'truncated': data[: len(data) // 2],
                'garbled': data[:4096] + bytes(len(data) - 8192) + data[-4096:],
                'text': b'this is not a bag\n' * 100,
            }[damage]
        )
    out = tmp_path / 'seq'
    _fails(capsys, ['convert', 'bag', str(bag), str(out)], bag.name, out)


def test_truncated_mcap_salvages_what_precedes_the_break(tmp_path: Path) -> None:
    bag = tmp_path / 'long.mcap'
    simulate(
        bag,
        SimOptions(
            'bright_line', duration_s=4.0, thermal_size=(320, 256), color_size=(160, 120), seed=1
        ),
        fmt='mcap',
    )
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(bag.read_bytes()[: int(bag.stat().st_size * 0.6)])
    assert main(['convert', 'bag', str(cut), str(tmp_path / 'refused')]) == 2
    report = convert_bag(cut, tmp_path / 'salvaged', ConvertOptions(salvage=True))
    assert report.salvage
    assert 10 < report.frames_written < 120 * 0.7


def _bag_with(
    tmp_path: Path,
    *,
    info: bool = True,
    encoding: str = 'mono16',
    depth: np.ndarray | None = None,
    gt_offset_s: float = 0.0,
) -> Path:
    path = tmp_path / 'hand.bag'
    cam = Intrinsics(32, 24, 30.0, 30.0, 15.5, 11.5)
    rng = np.random.default_rng(0)
    with BagWriter(path, fmt='ros1') as bag:
        bag.write_transforms(
            '/tf_static',
            stamp_ns=10**18,
            log_ns=10**18,
            transforms=[
                Transform('body', 'thermal', np.eye(4)),
                Transform('thermal', 'depth', np.eye(4)),
            ],
        )
        for i in range(10):
            t = 10**18 + i * 33_333_333
            frame = (21000 + rng.integers(0, 400, (24, 32))).astype(np.uint16)
            if encoding == 'rgb8':
                bag.write_image(
                    '/thermal/image_raw',
                    stamp_ns=t,
                    log_ns=t,
                    frame_id='thermal',
                    image=np.zeros((24, 32, 3), np.uint8),
                    encoding='rgb8',
                )
            else:
                bag.write_image(
                    '/thermal/image_raw',
                    stamp_ns=t,
                    log_ns=t,
                    frame_id='thermal',
                    image=frame,
                    encoding=encoding,
                )
            if info:
                bag.write_camera_info(
                    '/thermal/camera_info', stamp_ns=t, log_ns=t, frame_id='thermal', intrinsics=cam
                )
            if depth is not None:
                bag.write_image(
                    '/camera/depth/image_raw',
                    stamp_ns=t,
                    log_ns=t,
                    frame_id='depth',
                    image=depth,
                    encoding='32FC1',
                )
                bag.write_camera_info(
                    '/camera/depth/camera_info',
                    stamp_ns=t,
                    log_ns=t,
                    frame_id='depth',
                    intrinsics=cam,
                )
            g = t + round(gt_offset_s * 1e9)
            bag.write_pose('/mocap/pose', stamp_ns=g, log_ns=t, frame_id='world', pose=np.eye(4))
    return path


def test_thermal_without_camera_info_points_to_intrinsics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = _bag_with(tmp_path, info=False)
    _fails(
        capsys,
        ['convert', 'bag', str(bag), str(tmp_path / 's'), '--depth', 'none'],
        '--intrinsics',
        tmp_path / 's',
    )
    calib = tmp_path / 'boson.yaml'
    calib.write_text(
        'image_width: 32\nimage_height: 24\ncamera_matrix:\n  rows: 3\n  cols: 3\n'
        '  data: [30, 0, 15.5, 0, 30, 11.5, 0, 0, 1]\ndistortion_model: plumb_bob\n'
        'distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n'
    )
    assert (
        main(
            [
                'convert',
                'bag',
                str(bag),
                str(tmp_path / 's'),
                '--depth',
                'none',
                '--intrinsics',
                str(calib),
            ]
        )
        == 0
    )


def test_a_bag_without_thermal_images_is_one_line(
    bags: dict[tuple[str, str], Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / 'nothermal.bag'
    with BagWriter(bag, fmt='ros1') as w:
        w.write_pose(
            '/mocap/pose', stamp_ns=10**18, log_ns=10**18, frame_id='world', pose=np.eye(4)
        )
    _fails(capsys, ['convert', 'bag', str(bag), str(tmp_path / 's')], 'thermal', tmp_path / 's')


def test_colour_on_the_thermal_topic_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = _bag_with(tmp_path, encoding='rgb8')
    _fails(
        capsys,
        [
            'convert',
            'bag',
            str(bag),
            str(tmp_path / 's'),
            '--depth',
            'none',
            '--thermal-topic',
            '/thermal/image_raw',
        ],
        '/thermal/image_raw',
        tmp_path / 's',
    )


def test_unknown_refine_method_lists_the_methods(
    bags: dict[tuple[str, str], Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _fails(
        capsys,
        [
            'convert',
            'bag',
            str(bags['bright_line', 'mcap']),
            str(tmp_path / 's'),
            '--refine',
            'temporal+sharpen',
        ],
        'sharpen',
        tmp_path / 's',
    )


def test_negative_depth_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = _bag_with(tmp_path, depth=np.full((24, 32), -1.0, np.float32))
    _fails(capsys, ['convert', 'bag', str(bag), str(tmp_path / 's')], 'negative', tmp_path / 's')


def test_nan_depth_means_no_data_as_rep_118_says(tmp_path: Path) -> None:
    depth = np.full((24, 32), 2.0, np.float32)
    depth[:, :10] = np.nan
    bag = _bag_with(tmp_path, depth=depth)
    convert_bag(bag, tmp_path / 's')
    png = cv2.imread(str(next((tmp_path / 's' / 'depth').iterdir())), cv2.IMREAD_UNCHANGED)
    assert np.all(png[:, :10] == 0) and np.median(png[:, 12:]) == 10000


def test_groundtruth_without_overlap_in_time_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = _bag_with(tmp_path, gt_offset_s=100.0)
    _fails(
        capsys,
        ['convert', 'bag', str(bag), str(tmp_path / 's'), '--depth', 'none'],
        'overlap',
        tmp_path / 's',
    )


def test_bad_option_values_are_one_line(
    bags: dict[tuple[str, str], Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = str(bags['bright_line', 'mcap'])
    for argv, needle in (
        (['--every', '0'], '--every'),
        (['--max-dt', '-1'], '--max-dt'),
        (['--start', '5', '--end', '1'], '--end'),
        (['--colormap', 'rainbowz'], 'rainbowz'),
        (['--thermal-topic', '/nope'], '/nope'),
    ):
        _fails(capsys, ['convert', 'bag', bag, str(tmp_path / 's'), *argv], needle, tmp_path / 's')


def test_a_bag_ending_inside_an_ffc_freeze_records_the_event(
    bags: dict[tuple[str, str], Path], tmp_path: Path
) -> None:
    report = convert_bag(bags['dark_circle', 'mcap'], tmp_path / 's', ConvertOptions(end_s=1.2))
    assert report.dropped['ffc_frozen'] >= 3
    assert len(report.nuc_events) == 1
    assert report.nuc_events[0]['jump_counts'] is None  # the stream never came back
