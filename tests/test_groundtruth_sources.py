"""Ground truth from a topic, a tf chain or a file, moved to the camera, or refused.

Each bag is written with rosbags (``thermbench.io.bagwrite``): thermal frames with a
camera_info, and a tracked body moving on a known path; the camera sits on the body at a
known, non-trivial ``T_body_camera``. Every ``groundtruth.txt`` written is checked to 1e-9
against ``T_world_body(t) @ T_body_camera`` as the test put them in; a bag that does not
say how the body and the camera are linked must be refused, not converted with the
body's pose written as the camera's.
"""

from __future__ import annotations

import json
import logging
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from thermbench.cli.main import main
from thermbench.evaluation.formats import read_trajectory
from thermbench.geometry import Intrinsics, matrix_to_pose, pose_matrix
from thermbench.io.bags import Bag, TopicInfo
from thermbench.io.bagwrite import BagWriter, Transform
from thermbench.io.topics import choose_topics, survey_topics
from thermbench.sim import SimOptions, simulate
from thermbench.sim.record import build_scenario

if TYPE_CHECKING:
    from collections.abc import Iterator

CAM = Intrinsics(32, 24, 30.0, 30.0, 15.5, 11.5)
T0_NS = 1_700_000_000_000_000_000
FRAME_NS = 33_333_333
MOCAP_NS = 8_333_333  # 120 Hz
FRAMES = 12
CAMERA = 'boson_camera'
BODY = 'rig'
VRPN = '/vrpn_client_node/rig/pose'
#: The thermal camera on the rig: 12 cm forward, 4 cm left, 7 cm up, looking forward
#: (optical z along the body's x) and tilted down by 10 degrees.
T_BODY_CAMERA = pose_matrix(
    [0.12, 0.04, 0.07],
    (
        Rotation.from_euler('y', 10, degrees=True) * Rotation.from_euler('xyz', [-90, 0, -90], True)
    ).as_quat(),
)


def world_body(ns: int) -> np.ndarray:
    """``T_world_body`` at ``ns``: a curve with a turning, rolling body."""
    t = (ns - T0_NS) * 1e-9
    rot = Rotation.from_euler('zyx', [0.8 * t + 0.3, 0.2 * np.sin(3 * t), 0.1 * t])
    return pose_matrix([1.0 + 0.5 * t, -0.3 + 0.2 * np.sin(2 * t), 1.2 + 0.05 * t], rot.as_quat())


def mocap_stamps() -> list[int]:
    """Mocap samples from before the first frame to after the last."""
    return list(range(T0_NS - 2 * MOCAP_NS, T0_NS + FRAMES * FRAME_NS + 2 * MOCAP_NS, MOCAP_NS))


def _odometry(bag: BagWriter, topic: str, ns: int, pose: np.ndarray, child: str) -> None:
    ts = bag.typestore.types
    t, q = matrix_to_pose(pose)
    cov = np.zeros(36)
    msg = ts['nav_msgs/msg/Odometry'](
        header=bag._header(topic, ns, 'world'),
        child_frame_id=child,
        pose=ts['geometry_msgs/msg/PoseWithCovariance'](
            pose=ts['geometry_msgs/msg/Pose'](
                position=ts['geometry_msgs/msg/Point'](x=t[0], y=t[1], z=t[2]),
                orientation=ts['geometry_msgs/msg/Quaternion'](x=q[0], y=q[1], z=q[2], w=q[3]),
            ),
            covariance=cov,
        ),
        twist=ts['geometry_msgs/msg/TwistWithCovariance'](
            twist=ts['geometry_msgs/msg/Twist'](
                linear=ts['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
                angular=ts['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
            ),
            covariance=cov,
        ),
    )
    bag._write(topic, 'nav_msgs/msg/Odometry', ns, msg)


def _transform_stamped(bag: BagWriter, topic: str, ns: int, pose: np.ndarray, child: str) -> None:
    ts = bag.typestore.types
    t, q = matrix_to_pose(pose)
    msg = ts['geometry_msgs/msg/TransformStamped'](
        header=bag._header(topic, ns, 'world'),
        child_frame_id=child,
        transform=ts['geometry_msgs/msg/Transform'](
            translation=ts['geometry_msgs/msg/Vector3'](x=t[0], y=t[1], z=t[2]),
            rotation=ts['geometry_msgs/msg/Quaternion'](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )
    bag._write(topic, 'geometry_msgs/msg/TransformStamped', ns, msg)


def rig_bag(
    path: Path,
    *,
    poses: tuple[tuple[str, str], ...] = ((VRPN, 'pose'),),
    tf_static: list[Transform] | None = None,
    pose_frame: str = 'world',
    nan_at_ns: int | None = None,
) -> Path:
    """Thermal frames on ``boson_camera`` and the rig's path on each ``(topic, kind)``.

    ``kind``: ``pose`` (PoseStamped in ``pose_frame``), ``odom`` (Odometry, child ``rig``),
    ``transform`` (TransformStamped, child ``rig``) or ``tf`` (``/tf`` world -> rig).
    ``tf_static``: the static transforms (None: none recorded). ``nan_at_ns``: the pose
    at that stamp has a NaN position.
    """
    rng = np.random.default_rng(0)
    events: list[tuple[int, int, Any]] = []
    for i in range(FRAMES):
        events.append((T0_NS + i * FRAME_NS, 0, ('frame', None)))
    for ns in mocap_stamps():
        for topic, kind in poses:
            events.append((ns, 1, (kind, topic)))
    with BagWriter(path, fmt='ros1') as bag:
        if tf_static is not None:
            bag.write_transforms('/tf_static', stamp_ns=T0_NS, log_ns=T0_NS, transforms=tf_static)
        for ns, _, (kind, topic) in sorted(events, key=lambda e: (e[0], e[1])):
            pose = world_body(ns)
            if ns == nan_at_ns:
                pose[0, 3] = np.nan
            if kind == 'frame':
                frame = (21000 + rng.integers(0, 400, (24, 32))).astype(np.uint16)
                bag.write_image(
                    '/flir_boson/image_raw',
                    stamp_ns=ns,
                    log_ns=ns,
                    frame_id=CAMERA,
                    image=frame,
                    encoding='mono16',
                )
                bag.write_camera_info(
                    '/flir_boson/camera_info',
                    stamp_ns=ns,
                    log_ns=ns,
                    frame_id=CAMERA,
                    intrinsics=CAM,
                )
            elif kind == 'pose':
                bag.write_pose(topic, stamp_ns=ns, log_ns=ns, frame_id=pose_frame, pose=pose)
            elif kind == 'odom':
                _odometry(bag, topic, ns, pose, BODY)
            elif kind == 'transform':
                _transform_stamped(bag, topic, ns, pose, BODY)
            else:
                bag.write_transforms(
                    '/tf', stamp_ns=ns, log_ns=ns, transforms=[Transform('world', BODY, pose)]
                )
    return path


LINKED = [Transform(BODY, CAMERA, T_BODY_CAMERA)]


def read_gt(seq: Path) -> tuple[np.ndarray, np.ndarray]:
    rows = [
        [float(v) for v in line.split()]
        for line in (seq / 'groundtruth.txt').read_text().splitlines()
        if not line.startswith('#')
    ]
    values = np.asarray(rows)
    return values[:, 0], np.asarray([pose_matrix(r[1:4], r[4:8]) for r in values])


def assert_camera_poses(seq: Path, t_body_camera: np.ndarray, offset_s: float = 0.0) -> int:
    """Every written pose is ``T_world_body @ t_body_camera`` at its stamp, to 1e-9."""
    stamps, poses = read_gt(seq)
    known = np.asarray(mocap_stamps())
    for stamp, pose in zip(stamps, poses, strict=True):
        ns = int(known[np.argmin(np.abs(known * 1e-9 + offset_s - stamp))])
        assert abs(ns * 1e-9 + offset_s - stamp) < 1e-6
        expected = world_body(ns) @ t_body_camera
        assert np.abs(pose - expected).max() < 1e-9, stamp
    return len(stamps)


def convert(bag: Path, out: Path, *flags: str) -> int:
    return main(['convert', 'bag', str(bag), str(out), '--depth', 'none', *flags])


def refused(capsys: pytest.CaptureFixture[str], bag: Path, out: Path, *flags: str) -> str:
    assert convert(bag, out, *flags) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert 'Traceback' not in err
    assert not out.exists()
    return err


def write_extrinsics(path: Path, t: np.ndarray) -> Path:
    xyz, q = matrix_to_pose(t)
    path.write_text(
        json.dumps({'translation': [float(v) for v in xyz], 'rotation': [float(v) for v in q]})
    )
    return path


# -- the body and the camera: tf_static, --gt-extrinsics, or refused --------------------


def test_a_nan_pose_met_in_the_frame_pass_is_one_line_and_leaves_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The pose topic is read with the frames; a bad pose there still writes nothing."""
    bad_ns = mocap_stamps()[len(mocap_stamps()) // 2]
    bag = rig_bag(tmp_path / 'nan.bag', tf_static=LINKED, nan_at_ns=bad_ns)
    out = tmp_path / 'seq'
    err = refused(capsys, bag, out)
    assert VRPN in err and 'NaN' in err and f'{bad_ns * 1e-9:.6f}' in err, err
    assert not out.with_name('seq.partial').exists()


def test_a_tracked_body_with_tf_static_to_the_camera_is_composed_with_it(tmp_path: Path) -> None:
    bag = rig_bag(tmp_path / 'linked.bag', tf_static=LINKED)
    assert convert(bag, tmp_path / 'seq') == 0
    assert assert_camera_poses(tmp_path / 'seq', T_BODY_CAMERA) >= 4 * FRAMES


def test_no_link_between_body_and_camera_is_refused_naming_both_ways(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = rig_bag(tmp_path / 'unlinked.bag')
    err = refused(capsys, bag, tmp_path / 'seq')
    assert VRPN in err and CAMERA in err
    assert '/tf_static' in err and '--gt-extrinsics FILE' in err
    assert '--gt-extrinsics identity' in err


def test_gt_extrinsics_gives_the_camera_on_the_body(tmp_path: Path) -> None:
    bag = rig_bag(tmp_path / 'unlinked.bag')
    calib = write_extrinsics(tmp_path / 'body_camera.json', T_BODY_CAMERA)
    assert convert(bag, tmp_path / 'seq', '--gt-extrinsics', str(calib)) == 0
    assert_camera_poses(tmp_path / 'seq', T_BODY_CAMERA)


def test_gt_extrinsics_wins_over_tf_static(tmp_path: Path) -> None:
    bag = rig_bag(tmp_path / 'linked.bag', tf_static=[Transform(BODY, CAMERA, np.eye(4))])
    calib = write_extrinsics(tmp_path / 'body_camera.json', T_BODY_CAMERA)
    assert convert(bag, tmp_path / 'seq', '--gt-extrinsics', str(calib)) == 0
    assert_camera_poses(tmp_path / 'seq', T_BODY_CAMERA)


def test_gt_extrinsics_identity_says_the_tracker_tracks_the_camera(tmp_path: Path) -> None:
    bag = rig_bag(tmp_path / 'unlinked.bag')
    assert convert(bag, tmp_path / 'seq', '--gt-extrinsics', 'identity') == 0
    assert_camera_poses(tmp_path / 'seq', np.eye(4))


def test_a_child_frame_outside_tf_static_is_refused_naming_gt_extrinsics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # vicon_bridge: TransformStamped whose child is the subject, tf_static elsewhere.
    other = [Transform('base_link', CAMERA, T_BODY_CAMERA)]
    bag = rig_bag(tmp_path / 'v.bag', poses=(('/vicon/rig/rig', 'transform'),), tf_static=other)
    err = refused(capsys, bag, tmp_path / 'seq')
    assert "'rig'" in err and '--gt-extrinsics FILE' in err
    assert convert(bag, tmp_path / 'seq', '--gt-frame', 'base_link') == 0
    assert_camera_poses(tmp_path / 'seq', T_BODY_CAMERA)


def test_poses_given_in_the_tf_root_itself_are_refused_naming_gt_frame(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # tf_static world -> rig -> camera: the root is the frame the poses are given in.
    tree = [Transform('world', BODY, pose_matrix([1.0, 0.5, 0.0], [0, 0, 0, 1])), *LINKED]
    bag = rig_bag(tmp_path / 'w.bag', tf_static=tree)
    err = refused(capsys, bag, tmp_path / 'seq')
    assert "'world'" in err and '--gt-frame' in err
    assert convert(bag, tmp_path / 'seq', '--gt-frame', BODY) == 0
    assert_camera_poses(tmp_path / 'seq', T_BODY_CAMERA)


def test_a_simulated_bag_still_converts_with_no_flag_to_its_exact_ground_truth(
    tmp_path: Path,
) -> None:
    options = SimOptions('bright_line', duration_s=1.0, thermal_size=(64, 48), seed=5)
    simulate(tmp_path / 'sim.bag', options, fmt='ros1')
    assert convert(tmp_path / 'sim.bag', tmp_path / 'seq') == 0
    scenario, _ = build_scenario(options)
    stamps, poses = read_gt(tmp_path / 'seq')
    assert len(stamps) > 100
    t0 = 1_700_000_000.0
    for stamp, pose in zip(stamps[::10], poses[::10], strict=True):
        expected = scenario.motion(stamp - t0) @ scenario.rig.t_body_thermal
        assert np.abs(pose - expected).max() < 1e-6  # stamps carry ~1e-7 s of rounding


# -- odometry is not ground truth unless named -------------------------------------------


def _info(name: str, msgtype: str) -> TopicInfo:
    return TopicInfo(name, msgtype, 100, 0, 10**10, 10.0)


POSE = 'geometry_msgs/msg/PoseStamped'
ODOM = 'nav_msgs/msg/Odometry'


@pytest.mark.parametrize(
    'name',
    [
        '/odom',
        '/zed2/zed_node/odom',
        '/zed2/zed_node/pose',
        '/amcl_pose',
        '/odometry/filtered',
        '/vins_estimator/odometry',
        '/camera/odom/sample',
        '/mavros/local_position/pose',
        '/vio/pose',
        '/orb_slam3/pose',
        '/move_base_simple/goal',
        '/initialpose',
        '/mavros/setpoint_position/local',
    ],
)
def test_odometry_and_localisation_topics_are_never_picked(name: str) -> None:
    topics = {name: _info(name, ODOM if 'odom' in name else POSE)}
    choice = choose_topics(topics, required=())
    assert choice.gt is None and choice.gt_passed == (name,)
    survey = survey_topics(topics)
    assert name in survey.gt.describe() and '--gt-topic' in survey.gt.describe()
    assert choose_topics(topics, gt=name, required=()).gt == name


@pytest.mark.parametrize(
    'name',
    [
        VRPN,
        '/vicon/rig/rig',
        '/mocap_node/rig/pose',
        '/natnet_ros/rig/pose',  # a plain pose topic: neutral, still taken
        '/qualisys/rig/odom',
        '/ground_truth/odom',
        '/optitrack/rig/pose',
    ],
)
def test_mocap_names_win_over_odometry(name: str) -> None:
    topics = {name: _info(name, POSE), '/odom': _info('/odom', ODOM)}
    assert choose_topics(topics, required=()).gt == name


def test_only_odometry_converts_without_groundtruth_and_one_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    bag = rig_bag(tmp_path / 'odom.bag', poses=(('/zed/zed_node/odom', 'odom'),), tf_static=LINKED)
    with caplog.at_level(logging.WARNING):
        assert convert(bag, tmp_path / 'seq') == 0
    warned = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warned) == 1, warned
    assert '/zed/zed_node/odom' in warned[0] and '--gt-topic' in warned[0]
    assert not (tmp_path / 'seq' / 'groundtruth.txt').exists()
    assert convert(bag, tmp_path / 'named', '--gt-topic', '/zed/zed_node/odom') == 0
    assert_camera_poses(tmp_path / 'named', T_BODY_CAMERA)


def test_inspect_shows_odometry_left_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = rig_bag(tmp_path / 'odom.bag', poses=(('/odom', 'odom'),), tf_static=LINKED)
    assert main(['inspect', str(bag)]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if 'ground truth:' in ln)
    assert '/odom' in line and 'odometry' in line and '--gt-topic' in line


def test_vrpn_wins_over_odometry_in_a_bag(tmp_path: Path) -> None:
    bag = rig_bag(
        tmp_path / 'both.bag', poses=((VRPN, 'pose'), ('/odom', 'odom')), tf_static=LINKED
    )
    assert convert(bag, tmp_path / 'seq') == 0
    meta = json.loads((tmp_path / 'seq' / 'thermbench.json').read_text())
    assert meta['topics']['groundtruth'] == VRPN
    assert_camera_poses(tmp_path / 'seq', T_BODY_CAMERA)


# -- /tf chains ---------------------------------------------------------------------------


def test_gt_topic_tf_chain_is_completed_by_tf_static(tmp_path: Path) -> None:
    bag = rig_bag(tmp_path / 'tf.bag', poses=(('/tf', 'tf'),), tf_static=LINKED)
    assert convert(bag, tmp_path / 'seq', '--gt-topic', f'/tf:world.{BODY}') == 0
    # every mocap sample within the frames' span, not evo's 10 Hz grid
    assert assert_camera_poses(tmp_path / 'seq', T_BODY_CAMERA) >= 4 * FRAMES


def test_gt_topic_tf_chain_is_read_in_the_frames_pass(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The chain's /tf messages come with the frames (one pass), not in a pass of their own.

    Only the check before the frames reads /tf by itself, up to its first linking message.
    """
    bag = rig_bag(tmp_path / 'tf.bag', poses=(('/tf', 'tf'),), tf_static=LINKED)
    passes: list[Counter[str]] = []
    real = Bag.messages

    def counted(self: Bag, topics: Any = None, **window: Any) -> Iterator[tuple[str, int, object]]:
        seen: Counter[str] = Counter()
        passes.append(seen)
        for item in real(self, topics, **window):
            seen[item[0]] += 1
            yield item

    monkeypatch.setattr(Bag, 'messages', counted)
    assert convert(bag, tmp_path / 'seq', '--gt-topic', f'/tf:world.{BODY}') == 0
    frames_pass = next(p for p in passes if p['/flir_boson/image_raw'] == FRAMES)
    assert frames_pass['/tf'] == len(mocap_stamps())
    assert sum(p['/tf'] for p in passes) <= len(mocap_stamps()) + 1
    assert_camera_poses(tmp_path / 'seq', T_BODY_CAMERA)


def test_gt_topic_tf_chain_in_the_frames_pass_writes_what_a_pass_of_its_own_does(
    tmp_path: Path,
) -> None:
    """Byte for byte: ``--start 0`` (a window: the chain read whole on its own) and none."""
    bag = rig_bag(tmp_path / 'tf.bag', poses=(('/tf', 'tf'),), tf_static=LINKED)
    spec = f'/tf:world.{BODY}'
    assert convert(bag, tmp_path / 'one', '--gt-topic', spec) == 0
    assert convert(bag, tmp_path / 'own', '--gt-topic', spec, '--start', '0') == 0
    one, own = ((tmp_path / d / 'groundtruth.txt').read_bytes() for d in ('one', 'own'))
    assert one == own
    assert len(one.splitlines()) > 4 * FRAMES


def test_gt_topic_tf_chain_without_a_link_to_the_camera_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = rig_bag(tmp_path / 'tf.bag', poses=(('/tf', 'tf'),))
    err = refused(capsys, bag, tmp_path / 'seq', '--gt-topic', f'/tf:world.{BODY}')
    assert '--gt-extrinsics FILE' in err and '/tf_static' in err
    calib = write_extrinsics(tmp_path / 'body_camera.json', T_BODY_CAMERA)
    flags = ('--gt-topic', f'/tf:world.{BODY}', '--gt-extrinsics', str(calib))
    assert convert(bag, tmp_path / 'seq', *flags) == 0
    assert_camera_poses(tmp_path / 'seq', T_BODY_CAMERA)


@pytest.mark.parametrize(
    ('flags', 'needle'),
    [(('--gt-frame', BODY), '--gt-frame'), (('--stamp', 'bag'), '--stamp bag')],
)
def test_a_tf_chain_with_a_contradicting_flag_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: tuple[str, ...], needle: str
) -> None:
    bag = rig_bag(tmp_path / 'tf.bag', poses=(('/tf', 'tf'),), tf_static=LINKED)
    err = refused(capsys, bag, tmp_path / 'seq', '--gt-topic', f'/tf:world.{BODY}', *flags)
    assert needle in err


@pytest.mark.parametrize(
    ('spec', 'needle'),
    [('/tff:world.rig', 'its tf topics: /tf'), ('/tf:world', 'PARENT.CHILD'),
     ('/tf:world.nowhere', 'no tf chain from world to nowhere')],
)  # fmt: skip
def test_a_bad_tf_chain_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], spec: str, needle: str
) -> None:
    bag = rig_bag(tmp_path / 'tf.bag', poses=(('/tf', 'tf'),), tf_static=LINKED)
    assert needle in refused(capsys, bag, tmp_path / 'seq', '--gt-topic', spec)


# -- files outside the bag ----------------------------------------------------------------


def _samples() -> list[tuple[int, np.ndarray, np.ndarray]]:
    out = []
    for ns in mocap_stamps():
        xyz, q = matrix_to_pose(world_body(ns))
        out.append((ns, xyz, q))
    return out


def _tum(path: Path) -> Path:
    lines = ['# timestamp tx ty tz qx qy qz qw']
    for ns, p, q in _samples():
        lines.append(
            f'{ns // 10**9}.{ns % 10**9:09d} ' + ' '.join(repr(float(v)) for v in (*p, *q))
        )
    path.write_text('\n'.join(lines) + '\n')
    return path


def _asl(path: Path) -> Path:
    lines = [
        '#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],'
        'q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []'
    ]
    for ns, p, q in _samples():
        lines.append(','.join([str(ns), *(repr(float(v)) for v in (*p, q[3], q[0], q[1], q[2]))]))
    path.write_text('\n'.join(lines) + '\n')
    return path


def _headed_csv(path: Path) -> Path:
    """VIVID++-style: named columns, in their own order and case, nanosecond stamps."""
    lines = ['QW,X,qx,Timestamp,y,QY,Z,qz']
    for ns, p, q in _samples():
        values = (q[3], p[0], q[0], ns, p[1], q[1], p[2], q[2])
        lines.append(','.join(str(v) if isinstance(v, int) else repr(float(v)) for v in values))
    path.write_text('\n'.join(lines) + '\n')
    return path


def _rostopic_csv(path: Path) -> Path:
    """``rostopic echo -p`` of a PoseStamped topic: received 3 ms after each stamp."""
    fields = ['position.x', 'position.y', 'position.z']
    fields += ['orientation.x', 'orientation.y', 'orientation.z', 'orientation.w']
    head = '%time,field.header.seq,field.header.stamp,field.header.frame_id,'
    lines = [head + ','.join(f'field.pose.{f}' for f in fields)]
    for i, (ns, p, q) in enumerate(_samples()):
        values = ','.join(repr(float(v)) for v in (*p, *q))
        lines.append(f'{ns + 3_000_000},{i},{ns},world,{values}')
    path.write_text('\n'.join(lines) + '\n')
    return path


@pytest.mark.parametrize(
    'writer',
    [_tum, _asl, _headed_csv, _rostopic_csv],
    ids=['tum', 'asl', 'headed_csv', 'rostopic_csv'],
)
def test_gt_file_gives_the_same_groundtruth_as_the_topic(tmp_path: Path, writer: Any) -> None:
    bag = rig_bag(tmp_path / 'linked.bag', tf_static=LINKED)
    assert convert(bag, tmp_path / 'topic') == 0
    gt_file = writer(tmp_path / 'gt.txt')
    assert convert(bag, tmp_path / 'file', '--gt-file', str(gt_file)) == 0
    t_topic, p_topic = read_gt(tmp_path / 'topic')
    t_file, p_file = read_gt(tmp_path / 'file')
    assert len(t_file) == len(t_topic) >= 4 * FRAMES
    assert np.abs(t_file - t_topic).max() < 1e-6
    assert np.abs(p_file - p_topic).max() < 1e-9
    assert_camera_poses(tmp_path / 'file', T_BODY_CAMERA)


def test_gt_file_without_tf_static_is_composed_with_gt_extrinsics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = rig_bag(tmp_path / 'bare.bag', poses=())
    gt_file = _tum(tmp_path / 'gt.txt')
    err = refused(capsys, bag, tmp_path / 'seq', '--gt-file', str(gt_file))
    assert str(gt_file) in err and '--gt-extrinsics FILE' in err
    calib = write_extrinsics(tmp_path / 'body_camera.json', T_BODY_CAMERA)
    assert (
        convert(bag, tmp_path / 'seq', '--gt-file', str(gt_file), '--gt-extrinsics', str(calib))
        == 0
    )
    assert_camera_poses(tmp_path / 'seq', T_BODY_CAMERA)


def test_gt_time_offset_shifts_the_file_stamps(tmp_path: Path) -> None:
    bag = rig_bag(tmp_path / 'linked.bag', poses=(), tf_static=LINKED)
    lines = _tum(tmp_path / 'gt.txt').read_text().splitlines()
    shifted = [lines[0]] + [
        ' '.join([f'{float(r.split()[0]) - 100.0:.9f}', *r.split()[1:]]) for r in lines[1:]
    ]
    (tmp_path / 'early.txt').write_text('\n'.join(shifted) + '\n')
    flags = ('--gt-file', str(tmp_path / 'early.txt'))
    assert convert(bag, tmp_path / 'none', *flags) == 2  # no overlap in time
    assert convert(bag, tmp_path / 'seq', *flags, '--gt-time-offset', '100') == 0
    assert_camera_poses(tmp_path / 'seq', T_BODY_CAMERA)


@pytest.mark.parametrize(
    ('flags', 'needle'),
    [
        (('--gt-topic', VRPN), '--gt-topic'),
        (('--gt-time-offset', 'nan'), '--gt-time-offset'),
    ],
)
def test_gt_file_usage_errors_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: tuple[str, ...], needle: str
) -> None:
    bag = rig_bag(tmp_path / 'linked.bag', tf_static=LINKED)
    gt_file = _tum(tmp_path / 'gt.txt')
    assert needle in refused(capsys, bag, tmp_path / 'seq', '--gt-file', str(gt_file), *flags)


def test_a_gt_file_without_named_columns_is_refused_with_the_header_to_add(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = rig_bag(tmp_path / 'linked.bag', tf_static=LINKED)
    lines = _asl(tmp_path / 'gt.csv').read_text().splitlines()[1:]
    (tmp_path / 'bare.csv').write_text('\n'.join(lines) + '\n')
    err = refused(capsys, bag, tmp_path / 'seq', '--gt-file', str(tmp_path / 'bare.csv'))
    assert 'header' in err and 'timestamp,x,y,z,qx,qy,qz,qw' in err and '--format' not in err


def test_a_csv_header_without_hash_reads_as_the_same_header_with_it(tmp_path: Path) -> None:
    # pandas writes the column names on a line of their own, without '#'
    plain = _headed_csv(tmp_path / 'plain.csv')
    hashed = tmp_path / 'hashed.csv'
    hashed.write_text('#' + plain.read_text())
    a, b = read_trajectory(plain), read_trajectory(hashed)
    assert len(a) == len(mocap_stamps())
    assert np.array_equal(a.stamps_s, b.stamps_s) and np.array_equal(a.xyz, b.xyz)
    assert np.array_equal(a.quat_xyzw, b.quat_xyzw)
