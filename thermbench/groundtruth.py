"""Ground truth of a conversion: the image camera's optical frame in the world, or a refusal.

A tracker reports the pose of a rigid body, ``T_world_body``: from a pose topic of the bag
(``PoseStamped``, ``PoseWithCovarianceStamped``, ``Odometry``, ``TransformStamped``), from
a tf chain (``--gt-topic /tf:PARENT.CHILD``, CHILD the body) or from a file outside the
bag (``--gt-file``: TUM, EuRoC/ASL, ``rostopic echo -p`` or headed CSV, read by
``thermbench.evaluation.formats``). The camera sits somewhere on that body:
``T_body_camera`` comes from ``/tf_static`` or from ``--gt-extrinsics``, and the pose
written is ``T_world_body @ T_body_camera``. When nothing links the two, the conversion is
refused: writing the body's pose as the camera's would be wrong by the lever arm and the
mounting rotation, without a word.

A pose topic, and a tf chain of a conversion over the whole bag, are read in the
conversion's one pass over the bag (``PendingGroundtruth``): what can refuse them (the
type, no message in the window, a chain that does not exist, no link from the tracked body
to the camera) is settled from the metadata and the first messages before any frame is
read; a pose that cannot be used (NaN, no rotation) stops the conversion where it is met,
and the sequence writer then leaves nothing behind. A tf chain with ``--start``/``--end``
is read whole in a pass of its own, as evo reads it: its poses near the window's edges
may come from outside the window.

Which frame a pose tracks: the message's ``child_frame_id`` (``Odometry``,
``TransformStamped``), CHILD of a tf chain, ``--gt-frame``, else the root of the tf_static
tree above the camera (a mocap rig's body frame).

Deliberately not here: choosing the topic (``thermbench.io.topics``, which never takes an
odometry topic unless named), the TUM file format (``thermbench.io.tum``), and measuring
against the poses (``thermbench.evaluation``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from thermbench.errors import InputError
from thermbench.evaluation.formats import (
    TfChain,
    Trajectory,
    UnknownLayoutError,
    read_trajectory,
    tf_chain_trajectory,
)
from thermbench.io.calibration import read_extrinsics
from thermbench.io.messages import POSE_TYPES, pose_message_to_matrix, stamp_ns

if TYPE_CHECKING:
    from thermbench.geometry import FloatArray
    from thermbench.io.bags import Bag
    from thermbench.io.messages import StaticTransforms
    from thermbench.io.options import ConvertOptions
    from thermbench.io.topics import TopicChoice
    from thermbench.io.tum import SequenceWriter

log = logging.getLogger(__name__)

#: ``--gt-extrinsics identity``: the tracker tracks the camera itself.
IDENTITY = 'identity'
#: Poses this long before the first frame and after the last are kept.
MARGIN_S = 0.05


@dataclass(frozen=True)
class Groundtruth:
    """Camera-to-world poses of the image camera's optical frame.

    Attributes:
        source: What they were read from, for messages (``ground-truth topic /x``).
        remedy: What to check when they do not overlap the frames in time.
        stamps_s: (N,) float64 stamps in seconds, non-decreasing.
        poses: (N, 4, 4) float64 ``T_world_camera``.

    """

    source: str
    remedy: str
    stamps_s: FloatArray
    poses: FloatArray


@dataclass(frozen=True)
class _BodyPoses:
    """``T_world_body`` as read, and what says which body frame it is."""

    stamps_s: FloatArray
    poses: FloatArray
    tracked: str | None  # the body frame the data or the user names; None: not named
    parent: str  # the frame the poses are given in ('' where unknown)


def check_options(opts: ConvertOptions) -> None:
    """Refuse ground-truth flags that contradict each other.

    Raises:
        InputError: ``--gt-file`` with ``--gt-topic``; an offset that is not finite; a tf
            chain with ``--gt-frame`` or ``--stamp bag``.

    """
    if opts.gt_file is not None and opts.gt_topic is not None:
        msg = (
            f'--gt-file {opts.gt_file} and --gt-topic {opts.gt_topic}: ground truth comes from '
            'one of them; drop one'
        )
        raise InputError(msg)
    if not math.isfinite(opts.gt_time_offset_s):  # any sign is an offset: not a field rule
        msg = f'--gt-time-offset must be a finite number of seconds, got {opts.gt_time_offset_s}'
        raise InputError(msg)
    chain = opts.gt_topic is not None and ':' in opts.gt_topic
    if chain and opts.gt_frame is not None:
        msg = (
            f'--gt-frame {opts.gt_frame} with --gt-topic {opts.gt_topic}: the chain names the '
            'tracked frame (CHILD of TOPIC:PARENT.CHILD); drop --gt-frame'
        )
        raise InputError(msg)
    if chain and opts.stamp == 'bag':
        msg = (
            f'--gt-topic {opts.gt_topic} is read at its header stamps, --stamp bag puts the '
            'frames at receive times; drop --stamp bag, or name a pose topic with --gt-topic'
        )
        raise InputError(msg)


def inputs(opts: ConvertOptions) -> list[Path]:
    """The files ground truth reads (an output must not replace them)."""
    extrinsics = opts.gt_extrinsics
    named = [opts.gt_file, None if extrinsics and extrinsics.lower() == IDENTITY else extrinsics]
    return [Path(p) for p in named if p is not None]


def warn_unnamed_odometry(choice: TopicChoice, opts: ConvertOptions, bag_name: str) -> None:
    """One warning line when the bag's only pose topics are odometry, left out."""
    if choice.gt is None and choice.gt_passed and opts.gt_topic is None and opts.gt_file is None:
        topics = ', '.join(choice.gt_passed)
        log.warning(
            '%s: no groundtruth.txt: %s %s odometry, localisation or a command, not ground '
            'truth; name it with --gt-topic %s to write it anyway',
            bag_name,
            topics,
            'is' if len(choice.gt_passed) == 1 else 'are',
            choice.gt_passed[0],
        )


class PendingGroundtruth:
    """Ground truth checked before the frames are read, its poses collected as they pass.

    A pose topic or a tf chain is read in the conversion's one pass over the bag:
    ``prepare_groundtruth`` settles everything that can refuse it (the message type, a
    message in the window, the chain's links, the link from the tracked body to the
    camera, from the first messages) and the frame stream hands this object every message
    of ``topics`` (``add``). A file, or a tf chain of a windowed conversion, is read whole
    up front (``topics`` is empty).

    Attributes:
        topics: The bag topics whose messages ``add`` takes (a pose topic; a tf topic and
            ``/tf_static``); empty when nothing is left to read.

    """

    def __init__(
        self,
        *,
        source: str,
        remedy: str,
        t_body_camera: FloatArray,
        offset_s: float,
        topic: str | None = None,
        msgtype: str = '',
        where: str = '',
        bag_stamps: bool = False,
        body: _BodyPoses | None = None,
        tf_chain: TfChain | None = None,
    ) -> None:
        self.topics: list[str] = (
            tf_chain.topics if tf_chain is not None else [topic] if topic is not None else []
        )
        self._tf_chain = tf_chain
        self._source, self._remedy = source, remedy
        self._t_body_camera = t_body_camera
        self._offset_s = offset_s
        self._msgtype, self._where, self._bag_stamps = msgtype, where, bag_stamps
        self._body = body
        self._stamps: list[float] = []
        self._poses: list[FloatArray] = []

    def add(self, topic: str, recv_ns: int, message: Any) -> None:
        """One message of ``topics``, in the bag's order.

        Raises:
            InputError: The pose holds NaN or no rotation (named by topic and stamp).

        """
        if self._tf_chain is not None:
            self._tf_chain.add(topic, message)
            return
        self._stamps.append((recv_ns if self._bag_stamps else stamp_ns(message)) * 1e-9)
        self._poses.append(
            pose_message_to_matrix(message, msgtype=self._msgtype, topic=self._where)
        )

    def finish(self) -> Groundtruth:
        """The camera's poses, in time order.

        Raises:
            TrajectoryError: A tf chain is never known at one time (its moving links do
                not overlap in time).

        """
        body = self._body
        if self._tf_chain is not None:
            traj = self._tf_chain.trajectory()
            stamps_s, poses = traj.stamps_s, _matrices(traj)
        elif body is None:
            order = np.argsort(self._stamps, kind='stable')
            stamps_s = np.asarray(self._stamps)[order]
            poses = np.asarray(self._poses)[order]
        else:
            stamps_s, poses = body.stamps_s, body.poses
        stamps = stamps_s + self._offset_s  # + 0.0 leaves every stamp as it was
        return Groundtruth(self._source, self._remedy, stamps, poses @ self._t_body_camera)


def prepare_groundtruth(  # noqa: PLR0917 - one caller, the convert stage
    bag: Bag,
    choice: TopicChoice,
    image_topic: str,
    opts: ConvertOptions,
    tf: StaticTransforms,
    window: tuple[int | None, int | None],
) -> PendingGroundtruth | None:
    """The image camera's ground truth, checked; None when the conversion has none.

    Args:
        bag: The open bag.
        choice: The topics; ``choice.gt`` a pose topic or ``/tf:PARENT.CHILD``.
        image_topic: The camera the sequence is in (its frame is the optical frame).
        opts: ``gt_file``, ``gt_time_offset_s`` (added to every source's stamps),
            ``gt_frame``, ``gt_extrinsics``, ``stamp``.
        tf: The bag's tf_static tree.
        window: ``(start_ns, end_ns)`` of a pose topic to read (None: unbounded).

    Returns:
        A file's or tf chain's poses, read; or a pose topic's, to collect in the frame
        pass (``PendingGroundtruth.topic``).

    Raises:
        InputError: A topic that is not a pose or has no message in the window, an
            unreadable file, a tf chain that does not exist, or nothing linking the
            tracked body to the camera.

    """
    camera = bag.topics[image_topic].frame_id or ''
    topic: str | None = None
    tf_chain: TfChain | None = None
    if opts.gt_file is not None:
        source = f'ground-truth file {opts.gt_file}'
        remedy = 'check --gt-time-offset (seconds added to its stamps)'
        body = _from_file(Path(opts.gt_file), opts)
    elif choice.gt is None:
        return None
    elif ':' in choice.gt:
        source = f'ground-truth chain {choice.gt}'
        remedy = 'check --gt-time-offset, or pick another --gt-topic'
        if window == (None, None):
            tf_chain, body = _tf_chain(bag, choice.gt)
        else:
            body = _from_tf(bag, choice.gt)
    else:
        topic = choice.gt
        source = f'ground-truth topic {topic}'
        remedy = 'check --stamp or --gt-time-offset, or pick another --gt-topic'
        body = _topic_body(bag, topic, opts, window)
    t_body_camera = _body_to_camera(source, body, camera, tf, opts)
    return PendingGroundtruth(
        source=source,
        remedy=remedy,
        t_body_camera=t_body_camera,
        offset_s=opts.gt_time_offset_s,
        topic=topic,
        msgtype=bag.topics[topic].msgtype if topic else '',
        where=f'{topic} in {bag.path.name}' if topic else '',
        bag_stamps=opts.stamp == 'bag',
        # A topic's body holds no poses (the frame pass collects them); a file's or a
        # chain read up front holds them all.
        body=None if topic else body,
        tf_chain=tf_chain,
    )


def write_groundtruth(seq: SequenceWriter, gt: Groundtruth, stamps: list[float]) -> int:
    """Write ``groundtruth.txt``: the poses within ``MARGIN_S`` of the frames' span.

    Returns:
        The number of poses written.

    Raises:
        InputError: No pose falls within the frames' span.

    """
    lo, hi = stamps[0], stamps[-1]
    keep = (gt.stamps_s >= lo - MARGIN_S) & (gt.stamps_s <= hi + MARGIN_S)
    if not np.any(keep):
        msg = (
            f'{gt.source} spans {gt.stamps_s[0]:.3f}..{gt.stamps_s[-1]:.3f} s but the frames '
            f'{lo:.3f}..{hi:.3f} s: no overlap in time; {gt.remedy}'
            if len(gt.stamps_s)
            else f'{gt.source} is empty'
        )
        raise InputError(msg)
    poses = list(gt.poses[keep])
    seq.write_trajectory('groundtruth.txt', gt.stamps_s[keep], poses)
    return len(poses)


# -- the sources ------------------------------------------------------------------------


def _topic_body(
    bag: Bag, topic: str, opts: ConvertOptions, window: tuple[int | None, int | None]
) -> _BodyPoses:
    """What a pose topic tracks, from its type and its first message in ``window``.

    The poses themselves are left empty: the frame pass collects them.
    """
    msgtype = bag.topics[topic].msgtype
    if msgtype not in POSE_TYPES:
        msg = (
            f'ground-truth topic {topic} is {msgtype}, not a pose; pick a PoseStamped, '
            'Odometry or TransformStamped topic with --gt-topic'
        )
        raise InputError(msg)
    first: Any = None
    for _, _, message in bag.messages([topic], start_ns=window[0], end_ns=window[1]):
        first = message
        break
    if first is None:
        msg = (
            f'ground-truth topic {topic} has no message in the converted time window; '
            'check --start/--end or pick another --gt-topic'
        )
        raise InputError(msg)
    child = str(getattr(first, 'child_frame_id', '') or '').lstrip('/')
    return _BodyPoses(
        stamps_s=np.empty(0),
        poses=np.empty((0, 4, 4)),
        tracked=opts.gt_frame or child or None,
        parent=str(first.header.frame_id).lstrip('/'),
    )


def _tf_chain(bag: Bag, spec: str) -> tuple[TfChain, _BodyPoses]:
    """A tf chain to collect in the frame pass, checked on the bag's first messages.

    The chain's topics are read from the start only until they link PARENT to CHILD
    through a moving transform (the first messages, as a rule); a chain that never does
    is refused with the error of reading it whole.

    Raises:
        TrajectoryError: No such tf topic, frame or chain, or no moving transform in it.

    """
    where = f'{bag.path}:{spec}'
    probe = TfChain(bag.topics, spec, where=where, every_message=True)
    for topic, _, message in bag.messages(probe.topics):
        probe.add(topic, message)
        if probe.linked():
            break
    else:
        probe.trajectory()  # raises what is missing
    return TfChain(bag.topics, spec, where=where, every_message=True), _chain_body(spec)


def _chain_body(spec: str) -> _BodyPoses:
    """What a tf chain tracks (CHILD, in PARENT); the poses left empty."""
    parent, _, child = spec.partition(':')[2].partition('.')
    return _BodyPoses(np.empty(0), np.empty((0, 4, 4)), child.lstrip('/'), parent.lstrip('/'))


def _from_tf(bag: Bag, spec: str) -> _BodyPoses:
    chain = spec.partition(':')[2]
    parent, _, child = chain.partition('.')
    traj = tf_chain_trajectory(bag, spec, every_message=True)
    return _BodyPoses(traj.stamps_s, _matrices(traj), child.lstrip('/'), parent.lstrip('/'))


def _from_file(path: Path, opts: ConvertOptions) -> _BodyPoses:
    try:
        traj = read_trajectory(path, fmt='auto')
    except UnknownLayoutError:
        msg = (
            f'--gt-file {path}: its columns are not named; add a header line naming them '
            '(timestamp,x,y,z,qx,qy,qz,qw in any order, or EuRoC\'s "#timestamp [ns],'
            'p_RS_R_x [m],...,q_RS_w [],..."), or write it as TUM (timestamp tx ty tz qx qy qz '
            'qw, space-separated)'
        )
        raise InputError(msg) from None
    return _BodyPoses(traj.stamps_s, _matrices(traj), opts.gt_frame or None, '')


def _matrices(traj: Trajectory) -> FloatArray:
    from scipy.spatial.transform import Rotation

    out = np.tile(np.eye(4), (len(traj), 1, 1))
    out[:, :3, :3] = Rotation.from_quat(traj.quat_xyzw).as_matrix()
    out[:, :3, 3] = traj.xyz
    return out


# -- the body to the camera -------------------------------------------------------------


def _body_to_camera(
    source: str, body: _BodyPoses, camera: str, tf: StaticTransforms, opts: ConvertOptions
) -> FloatArray:
    """``T_body_camera``: from ``--gt-extrinsics``, else the tf_static chain, else refused."""
    if opts.gt_extrinsics is not None:
        if opts.gt_extrinsics.lower() == IDENTITY:
            return np.eye(4)
        return read_extrinsics(Path(opts.gt_extrinsics))
    ways = (
        'record /tf_static with the body -> camera transform, or pass --gt-extrinsics FILE '
        '(T_body_camera: the camera in the body frame; --gt-extrinsics identity if the '
        'tracker tracks the camera itself)'
    )
    tracked = body.tracked
    if tracked is None:
        tracked = tf.root(camera)
        if tracked == camera.lstrip('/'):
            msg = (
                f'{source} gives the pose of a tracked body, but nothing links that body to '
                f'the {opts.image} camera {camera!r} (tf_static has no frame above it); {ways}'
            )
            raise InputError(msg)
        if tracked == body.parent:
            msg = (
                f'{source} gives poses in {body.parent!r}, which is also the top of the '
                f'tf_static tree above the {opts.image} camera: which frame it tracks is '
                'unknown; name it with --gt-frame, or pass --gt-extrinsics FILE'
            )
            raise InputError(msg)
    try:
        return tf.lookup(target=tracked, source=camera)
    except InputError:
        msg = (
            f'{source} tracks frame {tracked!r}, but tf_static has no chain from it to the '
            f'{opts.image} frame {camera!r} (its frames: {", ".join(sorted(tf.frames)) or "none"}'
            f'); {ways}, or name the tracked frame with --gt-frame'
        )
        raise InputError(msg) from None
