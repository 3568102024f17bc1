"""Simulated bags read back with rosbags: streams, encodings, rates, stamps, frames, geometry."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from bagread import Recorded, image, read_bag
from scipy.spatial.transform import Rotation, Slerp

from thermbench.geometry import invert, pose_matrix

EXPECTED_TYPES = {
    '/thermal/image_raw': 'sensor_msgs/msg/Image',
    '/thermal/camera_info': 'sensor_msgs/msg/CameraInfo',
    '/camera/color/image_raw': 'sensor_msgs/msg/Image',
    '/camera/color/camera_info': 'sensor_msgs/msg/CameraInfo',
    '/camera/aligned_depth_to_color/image_raw': 'sensor_msgs/msg/Image',
    '/camera/aligned_depth_to_color/camera_info': 'sensor_msgs/msg/CameraInfo',
    '/mocap/pose': 'geometry_msgs/msg/PoseStamped',
    '/tf_static': 'tf2_msgs/msg/TFMessage',
}


@pytest.fixture(scope='module')
def recorded(sim_bags: dict[str, Path]) -> dict[str, Recorded]:
    return {fmt: read_bag(path) for fmt, path in sim_bags.items()}


@pytest.mark.parametrize('fmt', ['ros1', 'ros2', 'mcap'])
def test_every_format_has_the_driver_topics_with_their_types(
    recorded: dict[str, Recorded], fmt: str
) -> None:
    assert recorded[fmt].msgtypes == EXPECTED_TYPES


@pytest.mark.parametrize('fmt', ['ros1', 'ros2', 'mcap'])
def test_images_have_the_encodings_sizes_and_frame_ids_of_real_drivers(
    recorded: dict[str, Recorded], fmt: str
) -> None:
    rec = recorded[fmt]
    expect = {
        '/thermal/image_raw': ('mono16', 160, 128, 'thermal_optical_frame'),
        '/camera/color/image_raw': ('rgb8', 128, 96, 'camera_color_optical_frame'),
        '/camera/aligned_depth_to_color/image_raw': (
            '16UC1',
            128,
            96,
            'camera_color_optical_frame',
        ),
    }
    for topic, (encoding, width, height, frame) in expect.items():
        for _, msg in rec.messages[topic]:
            assert (msg.encoding, msg.width, msg.height, msg.header.frame_id) == (
                encoding,
                width,
                height,
                frame,
            )
            assert msg.step == width * (3 if encoding == 'rgb8' else 2)
            assert msg.is_bigendian == 0
        info_topic = topic.rsplit('/', 1)[0] + '/camera_info'
        _, info = rec.messages[info_topic][0]
        assert (info.width, info.height, info.header.frame_id) == (width, height, frame)


def test_thermal_is_raw16_near_the_boson_level_not_8_bit_in_16(
    recorded: dict[str, Recorded],
) -> None:
    frame = image(recorded['mcap'].messages['/thermal/image_raw'][20][1]).astype(float)
    assert 19000 < np.median(frame) < 23000
    lo, hi = np.percentile(frame, [1, 99])
    assert 150 < hi - lo < 4000  # hundreds of counts, not 0..255 nor full range


@pytest.mark.parametrize('fmt', ['ros1', 'ros2', 'mcap'])
def test_rates_match_30_hz_cameras_and_a_120_hz_mocap(
    recorded: dict[str, Recorded], fmt: str
) -> None:
    rec = recorded[fmt]
    for topic, rate in (
        ('/thermal/image_raw', 30.0),
        ('/camera/color/image_raw', 30.0),
        ('/mocap/pose', 120.0),
    ):
        stamps = rec.stamps(topic) * 1e-9
        median_period = float(np.median(np.diff(stamps)))
        assert median_period == pytest.approx(1 / rate, rel=0.03)
    assert len(rec.messages['/mocap/pose']) >= 100 * 3.0 * 0.95


def test_stamps_jitter_start_apart_arrive_late_and_some_frames_drop(
    recorded: dict[str, Recorded],
) -> None:
    rec = recorded['ros1']
    thermal = rec.stamps('/thermal/image_raw')
    color = rec.stamps('/camera/color/image_raw')
    assert np.all(np.diff(thermal) > 0)
    assert thermal[0] != color[0]
    periods = np.diff(thermal) * 1e-9
    assert np.std(periods[periods < 0.05]) > 1e-5  # jitter, not a perfect clock
    assert np.max(periods) > 1.5 / 30  # at least one frame lost in transport
    for topic in ('/thermal/image_raw', '/camera/color/image_raw', '/mocap/pose'):
        latency = (rec.log_times(topic) - rec.stamps(topic)) * 1e-9
        assert np.all(latency > 0) and np.all(latency < 0.05)
    # Aligned depth is stamped like the colour frame it is aligned to.
    np.testing.assert_array_equal(rec.stamps('/camera/aligned_depth_to_color/image_raw'), color)


def test_tf_static_chains_body_to_thermal_to_colour_a_few_cm_apart(
    recorded: dict[str, Recorded],
) -> None:
    ((_, tf),) = recorded['ros1'].messages['/tf_static']
    pairs = [(t.header.frame_id, t.child_frame_id) for t in tf.transforms]
    assert pairs == [
        ('body', 'thermal_optical_frame'),
        ('thermal_optical_frame', 'camera_color_optical_frame'),
    ]
    offset = tf.transforms[1].transform.translation
    assert 0.02 < np.linalg.norm([offset.x, offset.y, offset.z]) < 0.08
    (_, info_t), (_, info_c) = (
        recorded['ros1'].messages['/thermal/camera_info'][0],
        recorded['ros1'].messages['/camera/color/camera_info'][0],
    )
    assert info_t.K[0] != pytest.approx(info_c.K[0] * 160 / 128, rel=0.05)  # other optics


def test_camera_info_uses_each_distributions_field_names(recorded: dict[str, Recorded]) -> None:
    _, ros1 = recorded['ros1'].messages['/thermal/camera_info'][0]
    _, ros2 = recorded['ros2'].messages['/thermal/camera_info'][0]
    np.testing.assert_array_equal(ros1.K, ros2.k)
    assert ros1.distortion_model == ros2.distortion_model == 'plumb_bob'


def test_the_three_formats_carry_identical_messages(recorded: dict[str, Recorded]) -> None:
    base = recorded['ros2']
    for fmt in ('ros1', 'mcap'):
        for topic in ('/thermal/image_raw', '/camera/aligned_depth_to_color/image_raw'):
            a, b = base.messages[topic], recorded[fmt].messages[topic]
            assert [t for t, _ in a] == [t for t, _ in b]
            assert all(
                np.array_equal(image(x), image(y)) for (_, x), (_, y) in zip(a, b, strict=True)
            )


# -- geometry: depth, intrinsics, extrinsics and mocap agree -------------------------------


def _tf_matrix(tf: object) -> np.ndarray:
    tr, rot = tf.transform.translation, tf.transform.rotation  # type: ignore[attr-defined]
    return pose_matrix([tr.x, tr.y, tr.z], [rot.x, rot.y, rot.z, rot.w])


def _mocap_at(rec: Recorded, stamp_ns: int) -> np.ndarray:
    msgs = rec.messages['/mocap/pose']
    stamps = rec.stamps('/mocap/pose')
    k = int(np.searchsorted(stamps, stamp_ns))
    (_, a), (_, b) = msgs[k - 1], msgs[k]
    w = (stamp_ns - stamps[k - 1]) / (stamps[k] - stamps[k - 1])
    pa, pb = a.pose.position, b.pose.position
    qa, qb = a.pose.orientation, b.pose.orientation
    rots = Rotation.from_quat([[qa.x, qa.y, qa.z, qa.w], [qb.x, qb.y, qb.z, qb.w]])
    t = np.eye(4)
    t[:3, :3] = Slerp([0, 1], rots)([w]).as_matrix()[0]
    t[:3, 3] = (1 - w) * np.array([pa.x, pa.y, pa.z]) + w * np.array([pb.x, pb.y, pb.z])
    return t


def _reprojection_error(
    rec: Recorded, pairs: list[tuple[int, int]], *, pose_frame: dict[int, int] | None = None
) -> float:
    """Median relative error of depth frame i re-projected into frame j with mocap poses.

    ``pose_frame`` substitutes another frame's pose (to show the check can fail).
    """
    ((_, tf),) = rec.messages['/tf_static']
    t_body_color = _tf_matrix(tf.transforms[0]) @ _tf_matrix(tf.transforms[1])
    _, info = rec.messages['/camera/aligned_depth_to_color/camera_info'][0]
    k = np.asarray(info.k).reshape(3, 3)
    msgs = rec.messages['/camera/aligned_depth_to_color/image_raw']
    stamps = rec.stamps('/camera/aligned_depth_to_color/image_raw')
    pose_frame = pose_frame or {}
    errors = []
    for i, j in pairs:
        za = image(msgs[i][1]).astype(float) / 1000
        zb = image(msgs[j][1]).astype(float) / 1000
        t_a = _mocap_at(rec, stamps[pose_frame.get(i, i)]) @ t_body_color
        t_b = _mocap_at(rec, stamps[pose_frame.get(j, j)]) @ t_body_color
        v, u = np.nonzero(za > 0)
        pts = np.linalg.inv(k) @ np.vstack([u, v, np.ones_like(u)]) * za[v, u]
        in_b = (invert(t_b) @ t_a @ np.vstack([pts, np.ones(pts.shape[1])]))[:3]
        proj = k @ in_b
        ub = np.rint(proj[0] / proj[2]).astype(int)
        vb = np.rint(proj[1] / proj[2]).astype(int)
        ok = (proj[2] > 0) & (ub >= 0) & (ub < zb.shape[1]) & (vb >= 0) & (vb < zb.shape[0])
        measured = zb[vb[ok], ub[ok]]
        has = measured > 0
        assert has.sum() > 0.3 * za.size  # the frames overlap
        errors.append(np.abs(in_b[2, ok][has] - measured[has]) / measured[has])
    return float(np.median(np.concatenate(errors)))


def test_ground_truth_reprojects_one_depth_frame_onto_another(
    recorded: dict[str, Recorded],
) -> None:
    """Depth, camera_info, tf_static and mocap all describe the same geometry."""
    assert _reprojection_error(recorded['mcap'], [(10, 25), (30, 50), (50, 75)]) < 0.02


def test_the_reprojection_check_fails_with_the_wrong_pose(recorded: dict[str, Recorded]) -> None:
    assert _reprojection_error(recorded['mcap'], [(10, 60)], pose_frame={60: 10}) > 0.02
