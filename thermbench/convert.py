"""The convert stage: a recorded bag to a TUM RGB-D sequence ORB-SLAM3 can run on.

Reads the bag once in time order: thermal frames (the master clock) are checked for FFC
freezes, refined to 8 bit and paired with the nearest depth frame, which is re-projected
into the thermal camera; ground truth (a mocap topic or a tf chain, read in the same pass,
or a file) is moved into the thermal optical frame (``thermbench.groundtruth``).
Everything streams: a handful of frames are held at any time, each frame is registered and
encoded on one of a few worker threads (``--workers``), and the sequence directory only
appears, complete, at the end (see ``thermbench.io.tum.SequenceWriter``).

The CLI (``thermbench convert bag``) and the pipeline layer both call ``convert_bag``.
"""

from __future__ import annotations

import json
import logging
import platform
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from thermbench import __version__
from thermbench.depth.register import register_depth
from thermbench.depth.registry import resolve_model
from thermbench.depth.runner import DepthModel
from thermbench.errors import InputError
from thermbench.groundtruth import (
    PendingGroundtruth,
    prepare_groundtruth,
    warn_unnamed_odometry,
    write_groundtruth,
)
from thermbench.groundtruth import check_options as check_groundtruth_options
from thermbench.groundtruth import inputs as groundtruth_inputs
from thermbench.io.bags import Bag, open_bag
from thermbench.io.calibration import (
    FORMATS,
    Camchain,
    plumb_bob_fit,
    read_camchain,
    read_extrinsics,
    read_intrinsics,
)
from thermbench.io.messages import (
    StaticTransforms,
    camera_info_to_intrinsics,
    decode_image,
    image_encoding,
    stamp_ns,
    to_rgb,
)
from thermbench.io.options import ConvertOptions, check_fields, parse_crop
from thermbench.io.paths import check_output_apart
from thermbench.io.topics import TopicChoice, choose_topics
from thermbench.io.tum import SequenceWriter, WorkPool, staging_paths
from thermbench.memory import keep_freed_memory
from thermbench.progress import bar
from thermbench.slam.settings import orbslam3_settings
from thermbench.sync import Pair, StreamAssociator
from thermbench.thermal.colormap import apply_colormap
from thermbench.thermal.nuc import NucDetector
from thermbench.thermal.refine import DEFAULT_REFINE, parse_refiner

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

    from thermbench.geometry import FloatArray, Intrinsics
    from thermbench.thermal.refine import Refiner

log = logging.getLogger(__name__)

# ConvertOptions is defined in io/options.py (light enough for --help) and exported here.
__all__ = ['MODEL', 'ConvertOptions', 'ConvertReport', 'ImageStage', 'convert_bag']


@dataclass
class ConvertReport:
    """What a conversion read, wrote and dropped (also written as ``thermbench.json``).

    ``depth_frames_empty`` counts depth frames without one valid pixel (all NaN, infinite
    or 0): kept, as the recording has them, but warned about once.
    """

    sequence: str
    bag: str
    topics: dict[str, str | None]
    frames_written: int = 0
    thermal_frames: int = 0
    depth_frames: int = 0
    depth_frames_empty: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    nuc_events: list[dict[str, float | int | None]] = field(default_factory=list)
    groundtruth_poses: int = 0
    span_s: tuple[float, float] | None = None
    wall_s: float = 0.0
    salvage: str | None = None
    model: dict[str, Any] | None = None


def convert_bag(
    bag_path: Path, out: Path, options: ConvertOptions | None = None, *, force: bool = False
) -> ConvertReport:
    """Convert ``bag_path`` into the TUM RGB-D sequence directory ``out``.

    The job in five steps: open the bag and choose its topics; the cameras' geometry;
    stream the frames into the sequence; its ground truth; its settings and provenance.

    Returns:
        What was converted.

    Raises:
        InputError: Unusable bag, topic, option or calibration; ``out`` exists without
            ``force``; nothing left to write.
        BagError: The bag is missing, damaged or not a bag.

    """
    opts = options or ConvertOptions()
    keep_freed_memory()  # frame-sized buffers reused, not mapped afresh every frame
    _check_options(opts)
    _check_apart(bag_path, out, opts)
    started = time.perf_counter()
    refiner, after = _refiners(opts)  # a bad --refine or --colormap fails before reading
    with open_bag(bag_path, salvage=opts.salvage) as bag:
        choice, image_topic = _open_topics(bag, opts)
        geometry = _camera_geometry(bag, choice, image_topic, opts)
        depth_model, refine_model = _models(opts, geometry.image_cam)
        stage = ImageStage(
            refiner=refiner,
            after=after,
            depth_model=depth_model,
            refine_model=refine_model,
            colormap=opts.colormap,
        )
        window = _window(bag, opts)
        report = _new_report(bag, bag_path, out, choice, opts)
        # Ground truth is checked before the frames (a bad topic fails before anything is
        # written), a pose topic's poses are collected in the frames' pass, and they are
        # written after the frames, cut to the span the frames cover.
        gt = prepare_groundtruth(bag, choice, image_topic, opts, geometry.tf, window)
        with SequenceWriter(
            out,
            force=force,
            depth_factor=opts.depth_factor,
            keep_raw=opts.keep_raw,
            workers=0,  # the frame workers encode: each frame's PNGs on its own thread
            depth_gt=depth_model is not None and geometry.depth_cam is not None,
        ) as seq:
            stream = _FrameStream(seq, geometry, stage, opts, report)
            stamps = stream.run(bag, bag_path, choice, window, gt)
            report.model = stage.model_report()
            if gt is not None:
                report.groundtruth_poses = write_groundtruth(seq, gt.finish(), stamps)
            _write_settings(seq, report, opts, geometry.slam_cam, stamps, started)
    log.info('converted %s: %d frames', bag_path, report.frames_written)
    return report


# -- the steps ------------------------------------------------------------------------------

MODEL = 'model'


def _refiners(opts: ConvertOptions) -> tuple[Refiner | None, Refiner | None]:
    """The classical refiner (None with ``--refine model``), and ``model+STEPS``' steps."""
    model_refine, _, after_spec = opts.refine.partition('+')
    uses_model = model_refine == MODEL
    refiner = None if uses_model else parse_refiner(opts.refine)
    # model+STEPS: classical 8-bit steps (e.g. clahe) after the model's refined image.
    after = parse_refiner(after_spec) if uses_model and after_spec else None
    if opts.colormap:
        apply_colormap(np.zeros((2, 2), np.uint8), opts.colormap)
    return refiner, after


def _open_topics(bag: Bag, opts: ConvertOptions) -> tuple[TopicChoice, str]:
    """Step 1: the topics to read, and the image topic (the clock everything pairs with)."""
    thermal = opts.image == 'thermal'
    if not any(t.is_image for t in bag.topics.values()):
        kinds = ', '.join(sorted({t.msgtype for t in bag.topics.values()})) or 'nothing'
        msg = (
            f'{bag.path}: holds no image topic at all (no sensor_msgs/Image or '
            f'CompressedImage; it holds {kinds}), so there is nothing to convert; '
            'record the cameras, or check that this is the right bag'
        )
        raise InputError(msg)
    # With --image rgb the thermal stream is not read: 'none' may say so.
    leave_out_thermal = not thermal and (opts.thermal_topic or '').lower() == 'none'
    choice = choose_topics(
        bag.topics,
        thermal=None if leave_out_thermal else opts.thermal_topic,
        depth='none' if opts.depth == 'none' else opts.depth_topic,
        rgb=opts.rgb_topic if not thermal else 'none',
        gt='none' if opts.gt_file is not None else opts.gt_topic,
        required=(opts.image, 'depth') if opts.depth == 'sensor' else (opts.image,),
        image=opts.image,
    )
    image_topic = choice.thermal if thermal else choice.rgb
    assert image_topic is not None  # required above
    warn_unnamed_odometry(choice, opts, bag.path.name)
    return choice, image_topic


@dataclass(frozen=True)
class _Geometry:
    """The cameras of a conversion: the image camera the output is in, and the depth camera.

    ``slam_cam`` is the image camera as ORB-SLAM3's settings describe it: the image camera
    itself, or for a ``rational_polynomial`` lens (which ORB-SLAM3 cannot model) the
    nearest ``plumb_bob`` one.
    """

    image_topic: str
    image_cam: Intrinsics
    tf: StaticTransforms
    depth_cam: Intrinsics | None
    t_image_depth: FloatArray
    slam_cam: Intrinsics


def _camera_geometry(
    bag: Bag, choice: TopicChoice, image_topic: str, opts: ConvertOptions
) -> _Geometry:
    """Step 2: intrinsics of both cameras and the depth camera's pose in the image camera.

    Each camera's intrinsics come from its file flag, else its ``--kalibr`` entry, else
    its camera_info; the depth camera's pose from ``--kalibr`` (when it holds both
    cameras), else ``--extrinsics``, else tf_static.
    """
    chain = _KalibrCameras.read(opts)
    _check_calibration_flags(opts, chain)
    image_info = choice.thermal_info if opts.image == 'thermal' else choice.rgb_info
    image_cam = _fit_to_image(
        _image_intrinsics(bag, image_topic, image_info, opts, chain=chain),
        _recorded_size(bag, image_topic),
        image_topic,
        opts,
    )
    tf = bag.static_transforms(choice.tf_static) if choice.tf_static else StaticTransforms()
    depth_cam, t_image_depth = _depth_geometry(bag, choice, image_topic, opts, tf, chain=chain)
    return _Geometry(
        image_topic, image_cam, tf, depth_cam, t_image_depth, _slam_camera(image_cam, opts.image)
    )


def _slam_camera(cam: Intrinsics, image: str) -> Intrinsics:
    """The image camera for ORB-SLAM3's settings, whose PinHole model reads k1 k2 p1 p2 k3."""
    if cam.distortion_model != 'rational_polynomial' or not any(cam.distortion[5:]):
        return cam  # k4..k6 all zero: rational_polynomial is plumb_bob
    fitted, worst_px = plumb_bob_fit(cam)
    log.warning(
        '%s camera: ORB-SLAM3 has no rational_polynomial lens model; orbslam3.yaml gets '
        'the nearest plumb_bob lens (k1 k2 p1 p2 k3 = %s, within %.2f px of the rational '
        'one across the image); depth registration uses the rational model',
        image,
        ' '.join(f'{d:.6g}' for d in fitted.distortion),
        worst_px,
    )
    return fitted


@dataclass(frozen=True)
class _KalibrCameras:
    """``--kalibr``'s camchain and which of its entries is which camera (``--kalibr-cameras``)."""

    chain: Camchain
    names: dict[str, str]  # 'thermal', 'depth', 'rgb' -> camchain entry, for those in it

    @classmethod
    def read(cls, opts: ConvertOptions) -> _KalibrCameras | None:
        """``--kalibr`` with its entries named (None without ``--kalibr``).

        Raises:
            InputError: ``--kalibr-cameras`` without ``--kalibr``, or naming an entry the
                camchain lacks; a bad camchain.

        """
        if opts.kalibr is None:
            if opts.kalibr_cameras is not None:
                msg = '--kalibr-cameras names entries of a camchain: pass it with --kalibr FILE'
                raise InputError(msg)
            return None
        chain = read_camchain(Path(opts.kalibr))
        if opts.kalibr_cameras is None:
            listed: Sequence[str | None] = list(chain.cameras)[:3]
        else:
            listed = [n.strip() or None for n in opts.kalibr_cameras.split(',')]
            if not 1 <= len(listed) <= 3 or not any(listed):
                msg = (
                    f'--kalibr-cameras {opts.kalibr_cameras!r} must be THERMAL[,DEPTH[,RGB]]: '
                    f'one to three entries of {opts.kalibr} ({", ".join(chain.cameras)})'
                )
                raise InputError(msg)
        names = {
            role: name
            for role, name in zip(('thermal', 'depth', 'rgb'), listed, strict=False)
            if name is not None
        }
        for name in names.values():
            chain.camera(name, flag='--kalibr-cameras THERMAL,DEPTH,RGB')
        return cls(chain, names)

    def camera(self, role: str) -> Intrinsics | None:
        """The camera of ``role`` (thermal, depth, rgb), or None when the camchain lacks it."""
        name = self.names.get(role)
        return None if name is None else self.chain.cameras[name]

    def t_image_depth(self, image: str) -> FloatArray | None:
        """``T_image_depth`` from the camchain, or None unless it holds both cameras."""
        if image not in self.names or 'depth' not in self.names:
            return None
        return self.chain.transform(target=self.names[image], source=self.names['depth'])


def _check_calibration_flags(opts: ConvertOptions, chain: _KalibrCameras | None) -> None:
    """Refuse calibration flags that would be ignored, or that two sources would give."""
    thermal = opts.image == 'thermal'
    unused = (
        ('--rgb-intrinsics', opts.rgb_intrinsics, 'only applies with --image rgb')
        if thermal
        else (
            '--intrinsics',
            opts.intrinsics,
            "is the thermal camera's; with --image rgb pass the colour camera's "
            'calibration as --rgb-intrinsics',
        )
    )
    if unused[1] is not None:
        msg = f'{unused[0]} {unused[2]}'
        raise InputError(msg)
    if chain is None:
        return
    image_flag = '--intrinsics' if thermal else '--rgb-intrinsics'
    for role, flag, path in (
        (opts.image, image_flag, opts.intrinsics if thermal else opts.rgb_intrinsics),
        ('depth', '--depth-intrinsics', opts.depth_intrinsics),
    ):
        if path is not None and role in chain.names:
            msg = (
                f'{flag} and --kalibr both give the {role} camera ({chain.names[role]} in '
                f'{chain.chain.path}); drop one, or leave it out of --kalibr-cameras'
            )
            raise InputError(msg)
    if opts.extrinsics is not None and chain.t_image_depth(opts.image) is not None:
        msg = (
            "--extrinsics and --kalibr both give the depth camera's pose in the "
            f'{opts.image} camera (T_cn_cnm1 in {chain.chain.path}); drop one'
        )
        raise InputError(msg)


def _new_report(
    bag: Bag, bag_path: Path, out: Path, choice: TopicChoice, opts: ConvertOptions
) -> ConvertReport:
    thermal = opts.image == 'thermal'
    return ConvertReport(
        sequence=str(out),
        bag=str(bag_path),
        topics={
            'image': opts.image,
            'thermal': choice.thermal if thermal else None,
            'thermal_info': choice.thermal_info if thermal else None,
            'rgb': None if thermal else choice.rgb,
            'rgb_info': None if thermal else choice.rgb_info,
            'depth': choice.depth,
            'depth_info': choice.depth_info,
            'groundtruth': choice.gt,
            'tf_static': choice.tf_static,
        },
        salvage=bag.salvage_note,
    )


class ImageStage:
    """Raw thermal frames to the 8-bit image ORB-SLAM3 sees, and the depth predicted from them.

    Owns the chain ``--refine`` and ``--depth model`` describe: a classical refiner, or the
    refined output of an ONNX model (``refine_model``'s, else the depth model's) followed by
    the classical ``model+STEPS`` (``after``); then the colour map. Every step with state
    forgets it together in ``reset`` (the caller's cue: an FFC event); the models also start
    afresh by themselves after a gap in time (their ``max_gap_s``).

    Args:
        refiner: The classical refiner (None: the image comes from a model).
        after: Classical 8-bit steps after a model's refined image.
        depth_model: Predicts depth (and may give the refined image).
        refine_model: A separate model for the refined image.
        colormap: Colour-map the image (a ``thermbench.thermal.colormap`` name).

    Raises:
        ValueError: Nothing gives the image (no refiner and no model with a refined output).

    """

    def __init__(
        self,
        *,
        refiner: Refiner | None = None,
        after: Refiner | None = None,
        depth_model: DepthModel | None = None,
        refine_model: DepthModel | None = None,
        colormap: str | None = None,
    ) -> None:
        if refiner is None and refine_model is None and depth_model is None:
            msg = 'ImageStage needs a refiner or a model with a refined output'
            raise ValueError(msg)
        self.refiner = refiner
        self.after = after
        self.depth_model = depth_model
        self.refine_model = refine_model
        self.colormap = colormap

    def reset(self) -> None:
        """Forget every step's state: the next frame is mapped as if it were the first."""
        for stateful in (self.refiner, self.after, self.depth_model, self.refine_model):
            if stateful is not None:
                stateful.reset()

    def skip(self, raw: npt.NDArray[Any]) -> None:
        """A frame left out of the output (``--every``).

        The classical refiner still sees it, so that its range follows the camera at the
        camera's rate; the models (the costly part) do not run.
        """
        if self.refiner is not None:
            self.refiner(raw)

    def __call__(
        self, raw: npt.NDArray[Any], t: float
    ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32] | None]:
        """The frame ``raw`` (H, W) of raw counts at ``t`` seconds: its image, predicted depth.

        Returns:
            The 8-bit image, (H, W) gray or (H, W, 3) BGR with a colour map; the predicted
            depth in metres, (H, W) float32, or None without a depth model.

        """
        gray = self.refiner(raw) if self.refiner is not None else None
        predicted = None
        if self.depth_model is not None:
            prediction = self.depth_model.step(raw, t)
            predicted = prediction.depth
            if gray is None and self.refine_model is None:
                gray = prediction.refined
        if self.refine_model is not None:
            gray = self.refine_model.step(raw, t).refined
        if gray is None:
            msg = 'the model gave no refined image'  # DepthModel(need_refined=True) checks
            raise ValueError(msg)
        if self.after is not None:
            gray = self.after(gray)
        image = apply_colormap(gray, self.colormap) if self.colormap else gray
        return image, predicted

    def model_report(self) -> dict[str, Any] | None:
        """The models used, for ``thermbench.json`` (None without one)."""
        return _model_report(self.depth_model, self.refine_model)


@dataclass
class _Frame:
    """A thermal (or colour) frame on its way to the writer."""

    raw: npt.NDArray[Any]
    image: npt.NDArray[np.uint8]
    predicted: npt.NDArray[np.float32] | None = None


class _FrameStream:
    """Step 3: image and depth messages in time order, paired, into the sequence.

    Reading, FFC detection and refinement run in order in the calling thread (the refiner
    has state); each paired frame then goes whole to one of ``--workers N`` threads, which
    registers its depth and encodes its PNGs (numpy and OpenCV release the GIL), so a
    frame's arrays stay on one thread and the threads hand nothing to each other. Files
    are named by their stamps and the lists sorted at the end, so the order in which the
    workers finish does not show in the sequence. With ``--workers 0`` the calling thread
    does it all, one frame after another.
    """

    def __init__(
        self,
        seq: SequenceWriter,
        geometry: _Geometry,
        stage: ImageStage,
        opts: ConvertOptions,
        report: ConvertReport,
    ) -> None:
        self.seq = seq
        self.geometry = geometry
        self.stage = stage
        self.opts = opts
        self.report = report
        self.nuc = NucDetector()
        self.assoc: StreamAssociator[_Frame, npt.NDArray[np.float32]] = StreamAssociator(
            max_dt=opts.max_dt
        )
        self.dropped = {'ffc_frozen': 0, 'every': 0, 'no_depth': 0, 'bad_stamp': 0}
        self.stamps: list[float] = []
        self._images = 0  # image frames counted by --every

    def run(
        self,
        bag: Bag,
        bag_path: Path,
        choice: TopicChoice,
        window: tuple[int | None, int | None],
        gt: PendingGroundtruth | None = None,
    ) -> list[float]:
        """Read, pair and write every frame; fill the report in; the stamps written.

        ``gt``'s topics (a pose topic, or a tf chain's) are read in the same pass: each of
        their messages goes to ``gt.add``.

        Raises:
            InputError: A frame or a ground-truth pose is unusable, or no frame could be
                written.

        """
        image_topic = self.geometry.image_topic
        gt_topics = set(gt.topics) if gt is not None else set()
        topics = [image_topic] + ([choice.depth] if choice.depth else []) + sorted(gt_topics)
        # The bar counts thermal (image) frames, what a user thinks of as the sequence.
        frames = bar(total=bag.topics[image_topic].count, desc=f'convert {bag_path.name}')
        workers = self.opts.workers
        # Two frames in flight per worker: one being worked on, one waiting, so that no
        # worker idles while the reading thread refines the next frame.
        pool = WorkPool(workers, limit=2 * workers, name='convert')
        try:
            for topic, recv_ns, msg in bag.messages(topics, start_ns=window[0], end_ns=window[1]):
                if topic in gt_topics:
                    assert gt is not None  # gt_topics are gt's
                    gt.add(topic, recv_ns, msg)
                    continue
                t = (stamp_ns(msg) if self.opts.stamp == 'header' else recv_ns) * 1e-9
                if topic != image_topic:
                    self._emit(pool, self.assoc.push_other(t, self._depth(msg, topic, t)))
                    continue
                frames.update()
                if frame := self._image(msg, topic, t):
                    self._emit(pool, self.assoc.push_master(t, frame))
            self._emit(pool, self.assoc.finish())
            pool.finish()
        except BaseException:
            pool.close()  # nothing may still write into the partial directory
            raise
        finally:
            frames.close()
        self._tally(bag_path)
        return self.stamps

    def _image(self, msg: Any, topic: str, t: float) -> _Frame | None:
        """An image message as a frame to pair, or None when it is left out."""
        self.report.thermal_frames += 1
        cam = self.geometry.image_cam
        if self.opts.image == 'rgb':
            bgr = _colour_bgr(msg, topic, cam)
            return _Frame(bgr, bgr) if self._keep() else None
        raw = decode_image(msg, topic=topic)
        if raw.ndim == 2:  # a colour frame is refused below, whatever the crop
            raw = np.ascontiguousarray(_cropped(raw, self.opts.crop))
        _check_thermal(raw, topic, cam, self.opts.crop)
        status = self.nuc.update(raw, t)
        if status.event is not None:
            self.stage.reset()  # the offset jumped: re-acquire the range, forget the state
        if status.frozen:
            self.dropped['ffc_frozen'] += 1
            return None
        if not self._keep():
            self.stage.skip(raw)
            return None
        image, predicted = self.stage(raw, t)
        return _Frame(raw, image, predicted)

    def _keep(self) -> bool:
        """Whether the next image frame is kept by ``--every``."""
        self._images += 1
        if (self._images - 1) % self.opts.every:
            self.dropped['every'] += 1
            return False
        return True

    def _depth(self, msg: Any, topic: str, t: float) -> npt.NDArray[np.float32]:
        self.report.depth_frames += 1
        depth = _depth_metres(msg, topic)
        if not np.any(depth > 0):
            if not self.report.depth_frames_empty:
                log.warning(
                    'depth topic %s: the frame at %.6f s holds no valid depth '
                    '(every pixel NaN, infinite or 0); frames like it are kept '
                    'and counted as depth_frames_empty in thermbench.json',
                    topic,
                    t,
                )
            self.report.depth_frames_empty += 1
        return depth

    def _emit(self, pool: WorkPool, pairs: list[Pair[_Frame, npt.NDArray[np.float32]]]) -> None:
        for pair in pairs:
            if self.opts.depth == 'sensor' and pair.other is None:
                self.dropped['no_depth'] += 1
                continue
            pool.submit(self._write, pair.stamp_s, pair.item, pair.other)
            self.stamps.append(pair.stamp_s)

    def _register(self, depth_src: npt.NDArray[np.float32]) -> npt.NDArray[np.float32] | None:
        geo = self.geometry
        if geo.depth_cam is None:
            return None
        return register_depth(
            depth_src, source=geo.depth_cam, target=geo.image_cam, t_target_source=geo.t_image_depth
        )

    def _write(
        self, stamp: float, frame: _Frame, depth_src: npt.NDArray[np.float32] | None
    ) -> None:
        """Register the frame's depth and add the frame (its PNGs encoded here)."""
        sensor = None if depth_src is None else self._register(depth_src)
        raw = frame.raw if self.opts.keep_raw else None
        if frame.predicted is None:
            self.seq.add(stamp, frame.image, sensor, raw)
        else:
            self.seq.add(stamp, frame.image, frame.predicted, raw, depth_gt_m=sensor)

    def _tally(self, bag_path: Path) -> None:
        report, dropped = self.report, self.dropped
        if not self.stamps:
            msg = f'{bag_path}: no thermal frame could be written ({_why_empty(report, dropped)})'
            raise InputError(msg)
        report.frames_written = len(self.stamps)
        report.span_s = (self.stamps[0], self.stamps[-1])
        self.nuc.finish()  # a bag that ends inside a freeze still records it
        report.nuc_events = [asdict(e) for e in self.nuc.events]
        dropped['depth_unmatched'] = self.assoc.stats.other_unmatched
        dropped['duplicates'] = self.assoc.stats.duplicates
        dropped['out_of_order'] = self.assoc.stats.out_of_order
        report.dropped = dropped


def _write_settings(  # noqa: PLR0917 - private, one caller
    seq: SequenceWriter,
    report: ConvertReport,
    opts: ConvertOptions,
    cam: Intrinsics,
    stamps: list[float],
    started: float,
) -> None:
    """Step 5: ``orbslam3.yaml`` for the image camera, and ``thermbench.json``."""
    fps = _frame_rate(stamps)
    seq.write_text(
        'orbslam3.yaml',
        orbslam3_settings(cam, fps=fps, depth_factor=opts.depth_factor, rgb=False),
    )
    report.wall_s = time.perf_counter() - started
    seq.write_json('thermbench.json', _provenance(report, opts, cam, fps))


# -- pieces ---------------------------------------------------------------------------------


def _models(opts: ConvertOptions, cam: Intrinsics) -> tuple[DepthModel | None, DepthModel | None]:
    """The depth model and a separate refinement model, as the options ask."""
    wants_refined = opts.refine.partition('+')[0] == MODEL
    kwargs: dict[str, Any] = {
        'frame_size': (cam.width, cam.height),
        'provider': opts.model_provider,
        'threads': opts.model_threads,
        'max_gap_s': opts.model_reset_gap_s,
    }
    depth_model = None
    if opts.depth == 'model':
        depth_model = DepthModel(
            resolve_model(opts.model),
            need_depth=True,
            need_refined=wants_refined and opts.refine_model is None,
            **kwargs,
        )
    refine_model = None
    if wants_refined and (opts.refine_model is not None or depth_model is None):
        name = opts.refine_model if opts.refine_model is not None else opts.model
        refine_model = DepthModel(resolve_model(name), need_refined=True, **kwargs)
    return depth_model, refine_model


def _model_report(*models: DepthModel | None) -> dict[str, Any] | None:
    used = {
        role: {
            'path': str(m.path),
            'size': list(m.size),
            'normalisation': str(m.contract.normalisation),
            'frames': m.frames,
            'resets': m.resets,
            'metadata': m.contract.metadata,
            **({'refined_upsample': m.refined_upsample} if m.contract.refined else {}),
        }
        for role, m in zip(('depth', 'refine'), models, strict=True)
        if m is not None
    }
    return used or None


def _check_options(opts: ConvertOptions) -> None:
    """Each field by its own choices and rule (``io.options``), then the rules across fields."""
    check_fields(opts)
    check_groundtruth_options(opts)
    if opts.image == 'rgb':
        thermal_only = [
            flag
            for flag, used in (
                ('--refine', opts.refine != DEFAULT_REFINE),
                ('--colormap', opts.colormap is not None),
                ('--keep-raw', opts.keep_raw),
                ('--crop', opts.crop is not None),
                ('--depth model', opts.depth == 'model'),
            )
            if used
        ]
        if thermal_only:
            msg = (
                f'{", ".join(thermal_only)} only apply to thermal images; drop them with '
                '--image rgb (the colour frames go to ORB-SLAM3 as recorded)'
            )
            raise InputError(msg)
    if opts.start_s is not None and opts.end_s is not None and opts.end_s <= opts.start_s:
        msg = f'--end {opts.end_s} must come after --start {opts.start_s}'
        raise InputError(msg)


def _check_apart(bag_path: Path, out: Path, opts: ConvertOptions) -> None:
    """Refuse an ``out`` that would replace or hold what the conversion reads.

    ``--force`` removes ``out`` and the writer clears a stale ``out.partial``, so either
    being the bag (or a folder holding it) would delete the recording. Checked before
    anything is read, whatever the flags.
    """
    inputs = [bag_path] + [
        Path(p)
        for p in (
            opts.intrinsics,
            opts.extrinsics,
            opts.depth_intrinsics,
            opts.rgb_intrinsics,
            opts.kalibr,
            opts.model,
            opts.refine_model,
            *groundtruth_inputs(opts),
        )
        if p is not None and Path(p).exists()
    ]
    check_output_apart(out, inputs, what='OUT')
    for staging in staging_paths(out):
        check_output_apart(staging, inputs, what="OUT's staging directory")


def _window(bag: Bag, opts: ConvertOptions) -> tuple[int | None, int | None]:
    start = bag.start_ns or 0
    lo = None if opts.start_s is None else start + round(opts.start_s * 1e9)
    hi = None if opts.end_s is None else start + round(opts.end_s * 1e9)
    return lo, hi


def _first_message(bag: Bag, topic: str) -> Any:
    for _, _, msg in bag.messages([topic]):
        return msg
    return None


def _image_intrinsics(
    bag: Bag,
    topic: str,
    info_topic: str | None,
    opts: ConvertOptions,
    *,
    chain: _KalibrCameras | None = None,
) -> Intrinsics:
    thermal = opts.image == 'thermal'
    flag = '--intrinsics' if thermal else '--rgb-intrinsics'
    path = opts.intrinsics if thermal else opts.rgb_intrinsics
    from_chain = chain.camera(opts.image) if chain is not None else None
    if path is not None:
        cam = read_intrinsics(Path(path), flag=flag)
    elif from_chain is not None:
        cam = from_chain
    elif info_topic is not None:
        cam = camera_info_to_intrinsics(
            _first_message(bag, info_topic), topic=info_topic, flag=flag
        )
    else:
        msg = (
            f'{opts.image} topic {topic} has no camera_info beside it; pass {flag} FILE '
            f'({FORMATS}) or --kalibr FILE'
        )
        raise InputError(msg)
    return cam


def _recorded_size(bag: Bag, topic: str) -> tuple[int, int] | None:
    """``(width, height)`` of the images on ``topic`` as recorded; None if it has none.

    A raw ``Image`` topic's size is known from the bag's scan; a ``CompressedImage`` one's
    from decoding its first frame.
    """
    info = bag.topics[topic]
    if info.width is not None and info.height is not None:
        return info.width, info.height
    first = _first_message(bag, topic)
    if first is None:
        return None
    image = decode_image(first, topic=topic)
    return image.shape[1], image.shape[0]


def _fit_to_image(
    cam: Intrinsics, recorded: tuple[int, int] | None, topic: str, opts: ConvertOptions
) -> Intrinsics:
    """The intrinsics of the frames as converted: after ``--crop``, checked against the size.

    Intrinsics of the cropped size are used as they are; intrinsics of the recorded size
    describe the uncropped sensor, so the crop moves their principal point (the pixel grid
    loses ``LEFT`` columns and ``TOP`` rows; focal lengths and distortion stay).

    Raises:
        InputError: The crop leaves no image, or the intrinsics fit neither size (with the
            ``--crop`` that would fix a size off by camera telemetry rows).

    """
    if recorded is None:
        return cam  # no frame to compare with: the frame loop finds none either
    width, height = recorded
    top, bottom, left, right = parse_crop(opts.crop) if opts.crop else (0, 0, 0, 0)
    size = (width - left - right, height - top - bottom)
    if size[0] <= 0 or size[1] <= 0:
        msg = (
            f'--crop {opts.crop} leaves nothing of the {width}x{height} images on {topic}; '
            'the crop is TOP,BOTTOM,LEFT,RIGHT pixels cut from each side'
        )
        raise InputError(msg)
    if (cam.width, cam.height) == size:
        return cam
    if (cam.width, cam.height) == recorded:
        return replace(cam, width=size[0], height=size[1], cx=cam.cx - left, cy=cam.cy - top)
    cropped = f', {size[0]}x{size[1]} after --crop {opts.crop}' if size != recorded else ''
    msg = (
        f'{opts.image} images on {topic} are {width}x{height}{cropped}, but the '
        f'intrinsics say {cam.width}x{cam.height}; '
        + (
            _telemetry_hint(recorded, cam)
            or f'pass matching {"--intrinsics" if opts.image == "thermal" else "--rgb-intrinsics"}'
        )
    )
    raise InputError(msg)


#: Sensor sizes of thermal cores that can add telemetry rows to the frame, and their names.
_TELEMETRY_CORES = {
    (640, 512): 'FLIR Boson 640',
    (320, 256): 'FLIR Boson 320',
    (160, 120): 'FLIR Lepton 3',
    (80, 60): 'FLIR Lepton 2',
}


def _telemetry_hint(recorded: tuple[int, int], cam: Intrinsics) -> str | None:
    """The ``--crop`` for images a few rows taller than their calibration, or None.

    FLIR Boson and Lepton cores can send telemetry (frame counter, FPA temperature...)
    as extra rows of the frame: Boson 640x512 images arrive as 640x514, Lepton 3 160x120
    as 160x122; whether the rows come first or last is the camera's setting.
    """
    width, height = recorded
    extra = height - cam.height
    if width != cam.width or not 1 <= extra <= 4:
        return None
    core = _TELEMETRY_CORES.get((cam.width, cam.height), 'the thermal camera')
    return (
        f'the {extra} extra {"rows look" if extra > 1 else "row looks"} like {core} telemetry: '
        f'cut them with --crop {extra},0,0,0 if they are at the top of the frame or '
        f'--crop 0,{extra},0,0 if at the bottom (look at a raw frame to check; the '
        'calibration then applies as it is)'
    )


def _depth_geometry(
    bag: Bag,
    choice: TopicChoice,
    image_topic: str,
    opts: ConvertOptions,
    tf: StaticTransforms,
    *,
    chain: _KalibrCameras | None = None,
) -> tuple[Intrinsics | None, FloatArray]:
    if opts.depth == 'none' or choice.depth is None:
        return None, np.eye(4)
    from_chain = chain.camera('depth') if chain is not None else None
    if opts.depth_intrinsics is not None:
        depth_cam = read_intrinsics(Path(opts.depth_intrinsics), flag='--depth-intrinsics')
    elif from_chain is not None:
        depth_cam = from_chain
    elif choice.depth_info is None:
        msg = (
            f'depth topic {choice.depth} has no camera_info beside it; pass '
            f'--depth-intrinsics FILE ({FORMATS}) or --kalibr FILE'
        )
        raise InputError(msg)
    else:
        depth_cam = camera_info_to_intrinsics(
            _first_message(bag, choice.depth_info),
            topic=choice.depth_info,
            flag='--depth-intrinsics',
        )
    info = bag.topics[choice.depth]
    if info.width is not None and (info.width, info.height) != (depth_cam.width, depth_cam.height):
        msg = (
            f'depth images on {choice.depth} are {info.width}x{info.height} but the depth '
            f'intrinsics say {depth_cam.width}x{depth_cam.height}; pass matching '
            '--depth-intrinsics'
        )
        raise InputError(msg)
    t_chain = chain.t_image_depth(opts.image) if chain is not None else None
    if t_chain is not None:
        return depth_cam, t_chain
    if opts.extrinsics is not None:
        return depth_cam, read_extrinsics(opts.extrinsics)
    image_frame = bag.topics[image_topic].frame_id or ''
    depth_frame = bag.topics[choice.depth].frame_id or ''
    if image_frame == depth_frame:
        return depth_cam, np.eye(4)
    try:
        return depth_cam, tf.lookup(target=image_frame, source=depth_frame)
    except InputError as err:
        msg = (
            f'no transform from the depth frame {depth_frame!r} to the {opts.image} frame '
            f'{image_frame!r} in tf_static ({err}); pass --extrinsics FILE'
        )
        raise InputError(msg) from None


def _cropped(raw: npt.NDArray[Any], crop: str | None) -> npt.NDArray[Any]:
    """A view of ``raw`` without the ``--crop`` margins."""
    if not crop:
        return raw
    top, bottom, left, right = parse_crop(crop)
    height, width = raw.shape[:2]
    return raw[top : height - bottom, left : width - right]


def _check_thermal(
    raw: npt.NDArray[Any], topic: str, cam: Intrinsics, crop: str | None = None
) -> None:
    if raw.ndim != 2:
        msg = f'thermal topic {topic} carries colour images; thermbench needs mono16 or mono8'
        raise InputError(msg)
    if raw.shape != (cam.height, cam.width):
        after = f' after --crop {crop}' if crop else ''
        msg = (
            f'a thermal frame on {topic} is {raw.shape[1]}x{raw.shape[0]}{after}, the camera '
            f'{cam.width}x{cam.height}; the stream changed size'
        )
        raise InputError(msg)


def _colour_bgr(msg: Any, topic: str, cam: Intrinsics) -> npt.NDArray[np.uint8]:
    encoding = image_encoding(msg)
    image = decode_image(msg, topic=topic)
    if image.ndim != 3 or image.dtype != np.uint8:
        msg_ = f'colour topic {topic} has encoding {encoding}; expected rgb8, bgr8, rgba8 or bgra8'
        raise InputError(msg_)
    if image.shape[:2] != (cam.height, cam.width):
        msg_ = (
            f'a colour frame on {topic} is {image.shape[1]}x{image.shape[0]}, the camera '
            f'{cam.width}x{cam.height}; the stream changed size'
        )
        raise InputError(msg_)
    return np.ascontiguousarray(to_rgb(image, encoding)[..., ::-1])  # PNGs are written BGR


def _depth_metres(msg: Any, topic: str) -> npt.NDArray[np.float32]:
    encoding = image_encoding(msg)
    depth = decode_image(msg, topic=topic)
    if depth.ndim != 2:
        msg_ = f'depth topic {topic} has encoding {encoding}; expected 16UC1 (mm) or 32FC1 (m)'
        raise InputError(msg_)
    if depth.dtype == np.uint16:
        metres = depth.astype(np.float32) * np.float32(0.001)
    else:
        metres = depth.astype(np.float32)
        # REP 118: NaN and infinities mean "no return", not an error.
        metres[~np.isfinite(metres)] = 0.0
        if np.any(metres < 0):
            msg_ = (
                f'depth topic {topic} holds negative depth (min {metres.min():.3f} m); '
                'depth must be metres in front of the camera'
            )
            raise InputError(msg_)
    return metres


def _frame_rate(stamps: list[float]) -> float:
    if len(stamps) < 2:
        return 30.0
    return float(round(1.0 / float(np.median(np.diff(stamps))), 1))


def _why_empty(report: ConvertReport, dropped: dict[str, int]) -> str:
    if report.thermal_frames == 0:
        return 'no thermal message in the selected time window'
    if dropped['no_depth']:
        return (
            f'none of {report.thermal_frames} thermal frames has a depth frame within '
            '--max-dt; raise --max-dt, check --stamp, or use --depth none'
        )
    return ', '.join(f'{k}: {v}' for k, v in dropped.items() if v)


def _provenance(
    report: ConvertReport, opts: ConvertOptions, cam: Intrinsics, fps: float
) -> dict[str, Any]:
    options = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(opts).items()}
    return {
        'thermbench': __version__,
        'python': platform.python_version(),
        'created_by': 'thermbench convert bag',
        'options': options,
        'image_camera': asdict(cam),
        'fps': fps,
        **json.loads(json.dumps(asdict(report))),
    }
