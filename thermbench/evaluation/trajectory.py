"""Absolute trajectory error with per-axis errors, rotation, RPE and coverage.

``ate`` associates an estimate with the ground truth by nearest stamp (``max_dt``, an
optional ``t_offset``), aligns it with evo's Umeyama (``se3``, ``sim3``), evo's origin
alignment or not at all, and reports what evo's APE reports (the Euclidean statistics
equal ``evo_ape``'s translation part for the same alignment) plus what evo does not: the
error per axis, the share of the ground-truth time the estimate covers, the longest gap,
and the share of frames ORB-SLAM3 tracked OK (from ``tracking.csv``). An ATE over a tenth
of the trajectory must not look like success.

Inputs are trajectories of any format ``thermbench.evaluation.formats`` reads (TUM,
EuRoC, KITTI, bag topics; ORB-SLAM3's ``CameraTrajectory.txt``), ``run-slam`` run
directories, and, through ``ate_session``, a whole session of runs, summarised by median
and spread: a session ``run-slam`` did not finish (``.partial``, ``.failed``) only when
asked, and then said to be over k of n runs.

A monocular run leaves only ``KeyFrameTrajectory.txt`` (ORB-SLAM3's monocular savers
write keyframes), which is then the estimate; its scale is unknown, so a run that
``run.json`` says was monocular is aligned ``sim3`` unless another alignment is asked
for. Both are said in ``AteResult.notes``. The tracked share comes from ``tracking.csv``,
else from the counts ``run.json`` holds (a binary's, from its trajectory's stamps), and
``AteResult.ok_source`` says which.

After a reset ORB-SLAM3's trajectory holds the poses of several maps, each in its own
frame; aligned together they give a number that means nothing. Where ``tracking.csv``
has ORB-SLAM3's map id per frame, each map is measured alone (``map``: the largest, each,
or all as one, which is then flagged), and ``AteResult`` says how many maps the run had,
which one a number is of, and its share of the frames.

Deliberately not here: plotting (``thermbench.evaluation.plots``), writing files,
association by interpolation (poses are matched, never resampled, as in the TUM tools),
and where ``run-slam`` puts its sessions and what ``tracking.csv`` says
(``thermbench.slam.runs``, whose paths and tallies this module receives).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from thermbench.errors import InputError
from thermbench.evaluation import rotations
from thermbench.evaluation.choices import (
    ALIGNMENTS,
    MAX_DT_S,
    Align,
    DeltaUnit,
    EvaluateOptions,
    MapChoice,
)
from thermbench.evaluation.formats import (
    Trajectory,
    read_trajectory,
    read_tum,
    split_bag_spec,
)
from thermbench.io.options import check_fields
from thermbench.slam.runs import (
    CAMERA_TRAJECTORY,
    KEYFRAME_TRAJECTORY,
    STAMP_MATCH_S,
    TRACKING_CSV,
    FrameState,
    SessionState,
    is_run_dir,
    is_session,
    read_ok_fraction,
    read_tracking,
    recorded_tracking,
    run_directories,
    run_record,
    runs_listed,
    session_state,
    trajectory_of,
    unfinished,
    unfinished_sessions,
)

__all__ = [
    'ALIGNMENTS',
    'CAMERA_TRAJECTORY',
    'GAP_PERIODS',
    'MAX_DT_S',
    'TRACKING_CSV',
    'Alignment',
    'AteResult',
    'AxisStats',
    'Coverage',
    'PoseErrors',
    'SessionAte',
    'Spread',
    'Stats',
    'Trajectory',
    'ate',
    'ate_maps',
    'ate_session',
    'check_session_state',
    'coverage',
    'is_session',
    'read_ok_fraction',
    'read_tum',
    'resolve_estimate',
    'resolve_groundtruth',
    'run_directories',
    'runs_listed',
    'session_state',
    'summarise',
]

if TYPE_CHECKING:
    import numpy.typing as npt

    Array = npt.NDArray[np.float64]


#: A gap between consecutive matched poses longer than this many median periods is
#: counted as not covered.
GAP_PERIODS = 3.0
_MIN_POSES: dict[str, int] = {'se3': 3, 'sim3': 3, 'origin': 1, 'none': 1}


@dataclass(frozen=True)
class AxisStats:
    """Error statistics of one axis of e = p_est_aligned - p_gt (metres)."""

    mean_abs: float
    rmse: float
    max_abs: float


@dataclass(frozen=True)
class Stats:
    """evo's statistics of a per-pose error: rmse, mean, median, std, min, max."""

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float


@dataclass(frozen=True)
class Coverage:
    """How much of the ground truth the estimate covers.

    Attributes:
        fraction: Share of the ground truth's time span lying between consecutive matched
            poses no more than ``GAP_PERIODS`` median periods apart (0..1).
        longest_gap_s: The longest stretch of ground truth without a matched pose,
            including before the first and after the last.
        matched: Matched pose pairs.
        estimate_poses: Poses in the estimate.
        groundtruth_span_s: The ground truth's time span.

    """

    fraction: float
    longest_gap_s: float
    matched: int
    estimate_poses: int
    groundtruth_span_s: float


@dataclass(frozen=True)
class PoseErrors:
    """Per matched pose: the stamp (ground truth's clock), positions and error vector.

    All arrays have length M (matched poses); ``gt_xyz`` and ``est_xyz`` are (M, 3), the
    estimate after alignment.
    """

    stamps_s: Array
    gt_xyz: Array
    est_xyz: Array
    ex: Array
    ey: Array
    ez: Array
    e: Array


@dataclass(frozen=True)
class Alignment:
    """The similarity applied to the estimate: p' = scale * rotation @ p + translation."""

    method: Align
    rotation: Array
    translation: Array
    scale: float
    poses_used: int


@dataclass(frozen=True)
class AteResult:
    """Everything ``ate`` measures for one estimate against one ground truth.

    Attributes:
        label: The estimate's name.
        estimate: The estimate's file, if it came from one.
        x, y, z: Per-axis statistics.
        translation: Euclidean statistics (metres); equal evo APE's translation part.
        rotation_deg: evo APE's rotation angle statistics (degrees).
        rpe: evo RPE translation statistics over ``rpe_delta`` (None when the estimate
            has no pose pair that far apart).
        rpe_delta: The RPE delta and its unit ('m', 's' or 'f' for frames).
        coverage: See ``Coverage``.
        ok_fraction: Share of frames tracked OK in ``tracking.csv``, else as ``run.json``
            counted it (None without either).
        alignment: The alignment applied.
        errors: Per-pose arrays for CSV files and plots.
        ok_source: Where ``ok_fraction`` comes from: ``tracking.csv`` or
            ``trajectory stamps`` (``thermbench.slam.runs.Tracking.source``).
        notes: What a reader must know of this estimate (keyframes only, sim3 by default).
        maps: ORB-SLAM3 maps among the estimate's poses (``tracking.csv``'s map ids, else
            ``run.json``'s count; None: not known, a plain trajectory file).
        map_id: The map this result is of (None: every pose).
        map_share: Share of the sequence's frames tracked in that map (all maps when
            ``map_id`` is None); None without ``tracking.csv``'s map ids.
        merged: Poses of several maps were aligned as one (``map='all'``, or a run whose
            maps are counted but not told apart per frame): the numbers mean little.

    """

    label: str
    estimate: Path | None
    x: AxisStats
    y: AxisStats
    z: AxisStats
    translation: Stats
    rotation_deg: Stats
    rpe: Stats | None
    rpe_delta: tuple[float, DeltaUnit]
    coverage: Coverage
    ok_fraction: float | None
    alignment: Alignment
    errors: PoseErrors = field(repr=False)
    ok_source: str | None = None
    notes: tuple[str, ...] = ()
    maps: int | None = None
    map_id: int | None = None
    map_share: float | None = None
    merged: bool = False

    def summary(self) -> dict[str, float | None]:
        """The headline numbers, flat, for tables and the median over runs."""
        return {
            'maps': None if self.maps is None else float(self.maps),
            'map_share': self.map_share,
            'merged': float(self.merged),
            'matched': float(self.coverage.matched),
            'coverage': self.coverage.fraction,
            'longest_gap_s': self.coverage.longest_gap_s,
            'ok_fraction': self.ok_fraction,
            'rmse_x': self.x.rmse,
            'rmse_y': self.y.rmse,
            'rmse_z': self.z.rmse,
            'rmse': self.translation.rmse,
            'mean': self.translation.mean,
            'median': self.translation.median,
            'max': self.translation.max,
            'rot_rmse_deg': self.rotation_deg.rmse,
            'rpe_rmse': None if self.rpe is None else self.rpe.rmse,
            'scale': self.alignment.scale,
        }


@dataclass(frozen=True)
class Spread:
    """One number over the runs of a session."""

    median: float
    min: float
    max: float
    n: int


@dataclass(frozen=True)
class SessionAte:
    """``ate`` over every run of a ``run-slam`` session.

    Attributes:
        session: The session directory.
        runs: The runs that could be evaluated, in run order.
        failed: (run directory, why) for the runs that could not.
        summary: Median, min and max over the runs of each ``AteResult.summary`` number:
            one result per run (with ``map='each'``, each run's largest map).
        state: ``complete``, or ``partial``/``failed`` (evaluated with ``allow_partial``).
        runs_total: The runs the session holds (``summary.json``'s list, else its
            ``run_NN`` directories): the median is over ``len(runs)`` of them.

    """

    session: Path
    runs: list[AteResult]
    failed: list[tuple[Path, str]]
    summary: dict[str, Spread]
    state: SessionState = 'complete'
    runs_total: int = 0
    #: The result per run ``summary`` is over (``runs`` less the other maps of ``each``).
    headline: list[AteResult] = field(default_factory=list)


# --- reading ----------------------------------------------------------------------------


def resolve_groundtruth(path: Path) -> Path:
    """A ground-truth file, or a sequence directory's ``groundtruth.txt``."""
    path = Path(path)
    if path.is_dir() and (path / 'metadata.yaml').is_file():
        return path  # a ROS2 bag: the reader says to name its topic
    if path.is_dir():
        gt = path / 'groundtruth.txt'
        if not gt.is_file():
            msg = f'{path}: a directory without groundtruth.txt; pass the ground-truth file'
            raise InputError(msg)
        return gt
    if not path.is_file():
        msg = f'{path}: no such ground-truth file'
        raise InputError(msg)
    return path


def check_session_state(path: Path, *, allow_partial: bool) -> SessionState:
    """Refuse a run or session that ``run-slam`` did not finish, unless allowed.

    Raises:
        InputError: ``path`` is, or lies in, a ``.partial`` or ``.failed`` session and
            ``allow_partial`` is false.

    """
    state, session = session_state(path)
    if state != 'complete' and not allow_partial:
        why = 'interrupted, or still running' if state == 'partial' else 'marked failed'
        where = 'lies in' if path != session else 'is'
        done = sum(unfinished(r) is None for r in run_directories(session))
        msg = (
            f'{path} {where} a {state} run-slam session ({why}): {done} of '
            f'{runs_listed(session)} runs finished, and their median is not the result; '
            'rerun run-slam, or pass --allow-partial to evaluate them as such'
        )
        raise InputError(msg)
    return state


def _unfinished_hint(folder: Path) -> str:
    """`` (only unfinished sessions here: ...)`` for a sequence's folder without a result."""
    if not (names := unfinished_sessions(folder)):
        return ''
    return f' (only unfinished sessions here: {", ".join(names)}; see --allow-partial)'


def resolve_estimate(path: Path) -> tuple[Path, Path | None]:
    """An estimate's trajectory file and the ``tracking.csv`` beside it (if any).

    A directory's trajectory is its ``CameraTrajectory.txt``, else (a monocular run) its
    ``KeyFrameTrajectory.txt``.

    Raises:
        InputError: A missing path, or a directory without either trajectory.

    """
    path = Path(path)
    if path.is_dir():
        traj = trajectory_of(path)
        if traj is None:
            msg = (
                f'{path}: no {CAMERA_TRAJECTORY} nor {KEYFRAME_TRAJECTORY} here; pass a TUM '
                'trajectory file, a run directory (run_NN) or a session directory'
            )
            raise InputError(msg + _unfinished_hint(path))
        path = traj
    elif not path.is_file():
        msg = f'{path}: no such estimate file'
        raise InputError(msg)
    tracking = path.parent / TRACKING_CSV
    return path, tracking if tracking.is_file() else None


# --- measuring --------------------------------------------------------------------------


def _as_trajectory(
    value: Trajectory | Path | str, what: str, stamp_scale: float | None
) -> Trajectory:
    if isinstance(value, Trajectory):
        return value
    spec = str(value)
    path = Path(value)
    bag = split_bag_spec(spec) is not None
    if what == 'ground truth':
        if path.is_dir() or not bag:
            path = resolve_groundtruth(path)
        return read_trajectory(path if path.exists() else spec, stamp_scale=stamp_scale)
    if path.is_dir() or not bag:
        file, _ = resolve_estimate(path)
        if path.is_dir():
            return read_tum(file, stamp_scale=stamp_scale, name=path.name)
    return read_trajectory(path if path.exists() else spec, stamp_scale=stamp_scale)


def _stats(err: Array) -> Stats:
    # The same formulas as evo's PE.get_statistic.
    return Stats(
        rmse=float(np.sqrt(np.mean(np.power(err, 2)))),
        mean=float(np.mean(err)),
        median=float(np.median(err)),
        std=float(np.std(err)),
        min=float(np.min(err)),
        max=float(np.max(err)),
    )


def _axis(err: Array) -> AxisStats:
    return AxisStats(
        mean_abs=float(np.mean(np.abs(err))),
        rmse=float(np.sqrt(np.mean(np.power(err, 2)))),
        max_abs=float(np.max(np.abs(err))),
    )


def coverage(groundtruth_stamps_s: Array, matched_stamps_s: Array, estimate_poses: int) -> Coverage:
    """The share of the ground truth's span covered by matched poses; see ``Coverage``."""
    gt = np.asarray(groundtruth_stamps_s, dtype=np.float64)
    # A stamp matched twice (ground truth repeating a stamp) covers no time twice.
    t = np.unique(np.asarray(matched_stamps_s, dtype=np.float64))
    span = float(gt[-1] - gt[0]) if len(gt) > 1 else 0.0
    if len(t) == 0:
        return Coverage(0.0, span, 0, estimate_poses, span)
    steps = np.diff(t)
    if span <= 0.0:
        return Coverage(1.0, 0.0, len(t), estimate_poses, span)
    covered = 0.0
    if len(steps):
        limit = GAP_PERIODS * float(np.median(steps))
        covered = float(steps[steps <= limit].sum())
    gaps = [float(t[0] - gt[0]), float(gt[-1] - t[-1])]
    if len(steps):
        gaps.append(float(steps.max()))
    return Coverage(
        fraction=min(covered / span, 1.0),
        longest_gap_s=max(*gaps, 0.0),
        matched=len(t),
        estimate_poses=estimate_poses,
        groundtruth_span_s=span,
    )


def _check_alignable(est_xyz: Array, align: Align, n: int, label: str) -> None:
    need = _MIN_POSES[align]
    if n < need:
        msg = (
            f'{label}: {n} matched pose(s), {align} alignment needs at least {need}; check '
            '--max-dt, --t-offset and that both files share a clock'
        )
        raise InputError(msg)
    if align == 'sim3':
        pts = est_xyz[:n] - est_xyz[:n].mean(axis=0)
        sv = np.linalg.svd(pts, compute_uv=False)
        if sv[0] < 1e-9:
            msg = f'{label}: every pose is at the same place; sim3 alignment (scale) is undefined'
            raise InputError(msg)
        if sv[1] < 1e-9 * sv[0]:
            msg = (
                f'{label}: the poses used for sim3 alignment are collinear; its rotation is '
                'undefined (use --align se3 or origin, or more poses with --n-align)'
            )
            raise InputError(msg)


def _associate(
    gt: Trajectory, est: Trajectory, max_dt: float, t_offset: float
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """Matched (ground truth, estimate) indices, exactly as evo's associate_trajectories."""
    # evo starts from the shorter trajectory so that none of its poses is lost.
    if len(est) > len(gt):
        ids_gt, ids_est = _matching_indices(gt.stamps_s, est.stamps_s, max_dt, t_offset)
    else:
        ids_est, ids_gt = _matching_indices(est.stamps_s, gt.stamps_s, max_dt, -t_offset)
    return ids_gt, ids_est


def _matching_indices(
    stamps_1: Array, stamps_2: Array, max_dt: float, offset_2: float
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """For each of ``stamps_1``, the nearest of ``stamps_2 + offset_2`` within ``max_dt``.

    The pairs of evo's ``sync.matching_time_indices`` on sorted stamps (``_finish`` sorts
    them), with its arithmetic and tie rule, for all stamps at once: evo's loop over the
    stamps takes most of a second on 100k poses. ``stamps_2`` must be sorted.
    """
    s2 = stamps_2 + offset_2
    after = np.searchsorted(s2, stamps_1, side='right').clip(max=len(s2) - 1)
    diff_ub = s2[after] - stamps_1
    diff_lb = np.where(after > 0, stamps_1 - s2[after - 1], np.inf)
    inside = (stamps_1 >= s2[0] - max_dt) & (stamps_1 <= s2[-1] + max_dt)
    take_ub = inside & (diff_ub <= max_dt) & (diff_ub < diff_lb)
    take_lb = inside & ~take_ub & (diff_lb <= max_dt) & (diff_lb <= diff_ub)
    ids_1 = np.flatnonzero(take_ub | take_lb)
    ids_2 = np.where(take_ub, after, after - 1)[ids_1]
    return ids_1.astype(np.intp), ids_2.astype(np.intp)


def umeyama(x: Array, y: Array, *, with_scale: bool) -> tuple[Array, Array, float]:
    """The similarity (rotation, translation, scale) taking points ``x`` onto ``y``.

    Umeyama's least-squares solution (IEEE PAMI 1991) for (3, N) point columns, with
    evo's arithmetic step for step: the same bits as ``evo.core.geometry
    .umeyama_alignment``, whose loop over the points takes half a second on 100k poses.
    The covariance is summed point after point as evo sums it (``cumsum`` adds in that
    order; numpy's ``sum`` would add pairwise and round differently).

    Raises:
        InputError: The covariance has rank below 2: no rotation is defined.

    """
    m, n = x.shape
    mean_x, mean_y = x.mean(axis=1), y.mean(axis=1)
    sigma_x = 1.0 / n * (np.linalg.norm(x - mean_x[:, np.newaxis]) ** 2)
    dy, dx = y - mean_y[:, np.newaxis], x - mean_x[:, np.newaxis]
    products = dy[:, np.newaxis, :] * dx[np.newaxis, :, :]  # (m, m, n)
    outer_sum = np.cumsum(products, axis=2)[:, :, -1] if n else np.zeros((m, m))
    cov_xy = np.multiply(1.0 / n, outer_sum)
    u, d, v = np.linalg.svd(cov_xy)
    if np.count_nonzero(d > np.finfo(d.dtype).eps) < m - 1:
        msg = 'Degenerate covariance rank, Umeyama alignment is not possible'
        raise InputError(msg)
    s = np.eye(m)
    if np.linalg.det(u) * np.linalg.det(v) < 0.0:
        s[m - 1, m - 1] = -1  # a reflection: take the nearest rotation instead
    r = u.dot(s).dot(v)
    c = 1 / sigma_x * np.trace(np.diag(d).dot(s)) if with_scale else 1.0
    t = mean_y - np.multiply(c, r.dot(mean_x))
    return r, t, float(c)


def _check_indexed(gt: Trajectory, est: Trajectory, where: str) -> None:
    """Poses without stamps (KITTI) match index by index, and only with their own kind."""
    if gt.indexed and est.indexed:
        if len(gt) != len(est):
            msg = (
                f'{where}: {len(est)} poses against {len(gt)} in the ground truth; KITTI poses '
                'without stamps match by index and need as many each (as evo_ape kitti), or '
                'pass --times FILE with their stamps'
            )
            raise InputError(msg)
    elif gt.indexed or est.indexed:
        which = gt if gt.indexed else est
        msg = (
            f'{which.path or which.name}: KITTI poses have no stamps to match the other '
            'trajectory by; pass --times FILE (one stamp per pose)'
        )
        raise InputError(msg)


def _rpe_pairs(xyz: Array, stamps_s: Array, delta: float, unit: DeltaUnit) -> npt.NDArray[np.intp]:
    """Consecutive (i, j) pairs delta apart, as evo's RPE (all_pairs=False) chooses them.

    Metres: path length of the (aligned) estimate, as evo; seconds: the same rule on
    stamps; frames: every delta-th pose.
    """
    if len(xyz) < 2:
        return np.empty((0, 2), dtype=np.intp)
    if unit == 'f':
        ids = np.arange(0, len(xyz), max(int(delta), 1), dtype=np.intp)
    else:
        steps = np.linalg.norm(np.diff(xyz, axis=0), axis=1) if unit == 'm' else np.diff(stamps_s)
        picked = [0]
        run = 0.0
        for i, step in enumerate(steps.tolist(), start=1):
            run += step
            if run >= delta:
                picked.append(i)
                run = 0.0
        ids = np.asarray(picked, dtype=np.intp)
    return np.stack([ids[:-1], ids[1:]], axis=1)


def _rpe(
    gt_xyz: Array, gt_rot: Array, est_xyz: Array, est_rot: Array, pairs: npt.NDArray[np.intp]
) -> Stats:
    # evo: E = inv(inv(Q_i) Q_j) inv(P_i) P_j; |t(E)| = |R_Pi^T (p_j - p_i) - R_Qi^T (q_j - q_i)|.
    i, j = pairs[:, 0], pairs[:, 1]
    rel_est = rotations.apply(rotations.inverse(est_rot[i]), est_xyz[j] - est_xyz[i])
    rel_gt = rotations.apply(rotations.inverse(gt_rot[i]), gt_xyz[j] - gt_xyz[i])
    return _stats(np.linalg.norm(rel_est - rel_gt, axis=1))


def ate(
    *,
    groundtruth: Trajectory | Path | str,
    estimate: Trajectory | Path | str,
    max_dt: float = MAX_DT_S,
    t_offset: float = 0.0,
    align: Align | None = None,
    n_align: int | None = None,
    tracking_csv: Path | None = None,
    delta: float = 1.0,
    delta_unit: DeltaUnit = 'm',
    stamp_scale: float | None = None,
    label: str | None = None,
    map: MapChoice = 'largest',
) -> AteResult:
    """Absolute trajectory error of one estimate; see the module docstring.

    Args:
        groundtruth: A ``Trajectory``, a trajectory file (``formats.read_trajectory``),
            ``BAG:/topic`` or a sequence directory.
        estimate: A ``Trajectory``, a trajectory file, ``BAG:/topic`` or a run directory (its
            ``CameraTrajectory.txt``; the ``tracking.csv`` beside it is read too).
        max_dt: Largest stamp difference of a matched pair (seconds).
        t_offset: Added to the estimate's stamps before matching (seconds).
        align: ``se3`` (Umeyama, no scale), ``sim3`` (with scale: monocular),
            ``origin`` (first poses made equal) or ``none``; None: ``sim3`` for a run
            directory whose ``run.json`` says mono, else ``se3``.
        n_align: Align on the first ``n_align`` matched poses only (default: all).
        tracking_csv: The per-frame log to take the OK share and the map ids from
            (default: beside the estimate file).
        delta: RPE pair distance, in ``delta_unit`` ('m', 's', 'f' = frames).
        stamp_scale: Multiply file stamps by this (1e-9 for nanoseconds); None: detect
            nanoseconds per file.
        label: Name in tables (default: the run directory's or file's name).
        map: ``largest`` (the map holding most poses, aligned alone) or ``all`` (every
            pose, aligned as one; flagged when there are several maps). ``each`` gives
            several results: ``ate_maps``.

    Raises:
        InputError: Unreadable or malformed files, bad options, no stamps in common,
            too few matched poses for the alignment, or a degenerate estimate for sim3.

    """
    if map == 'each':
        msg = "map='each' gives a result per map; call ate_maps"
        raise InputError(msg)
    (result,) = ate_maps(
        groundtruth=groundtruth,
        estimate=estimate,
        max_dt=max_dt,
        t_offset=t_offset,
        align=align,
        n_align=n_align,
        tracking_csv=tracking_csv,
        delta=delta,
        delta_unit=delta_unit,
        stamp_scale=stamp_scale,
        label=label,
        map=map,
    )
    return result


def ate_maps(
    *,
    groundtruth: Trajectory | Path | str,
    estimate: Trajectory | Path | str,
    max_dt: float = MAX_DT_S,
    t_offset: float = 0.0,
    align: Align | None = None,
    n_align: int | None = None,
    tracking_csv: Path | None = None,
    delta: float = 1.0,
    delta_unit: DeltaUnit = 'm',
    stamp_scale: float | None = None,
    label: str | None = None,
    map: MapChoice = 'largest',
) -> list[AteResult]:
    """``ate``, with ``map='each'`` one result per ORB-SLAM3 map (in map id order).

    The arguments are ``ate``'s. With one map (or no map ids) every choice gives the one
    result over every pose.

    Raises:
        InputError: As ``ate``; a map too small for the alignment too.

    """
    _check_options(max_dt, t_offset, align, n_align, delta, delta_unit, map)
    run_dir, traj_file = None, None
    if not isinstance(estimate, Trajectory) and Path(estimate).exists():
        traj_file, beside = resolve_estimate(Path(estimate))
        tracking_csv = tracking_csv or beside
        run_dir = traj_file.parent if is_run_dir(traj_file.parent) else None
    align, notes = _run_defaults(run_dir, traj_file, align)
    gt = _as_trajectory(groundtruth, 'ground truth', stamp_scale)
    est = _as_trajectory(estimate, 'estimate', stamp_scale)
    name = label or est.name or 'estimate'
    where = str(est.path) if est.path else name
    _check_indexed(gt, est, where)
    ok, ok_source = None, None
    frames: list[FrameState] = []
    if tracking_csv is not None:
        frames = read_tracking(tracking_csv)
        ok, ok_source = read_ok_fraction(tracking_csv), TRACKING_CSV
    elif run_dir is not None and (recorded := recorded_tracking(run_dir)) is not None:
        ok, ok_source = recorded
    measure = _Measure(gt, max_dt, t_offset, align, n_align, delta, delta_unit, ok, ok_source)
    ids = _pose_maps(est, frames)
    if ids is None:
        counted = run_record(run_dir).get('maps') if run_dir is not None else None
        maps = counted if isinstance(counted, int) and counted > 0 else None
        if maps is not None and maps > 1:
            notes += (
                f'{maps} maps (run.json) aligned as one: no per-frame map ids to tell '
                'them apart (a binary run), so the numbers mean little',
            )
        result = measure(est, name, where, notes)
        return [replace(result, maps=maps, merged=bool(maps and maps > 1))]
    shares = _map_shares(frames)
    present = sorted({int(i) for i in ids if i >= 0})
    # ORB-SLAM3's keyframe saver writes the last map's keyframes only (a monocular run).
    maps = max(len(present), len(shares))
    if len(present) <= 1 or map == 'all':
        several = len(present) > 1
        only = present[0] if len(present) == 1 else None
        if several:
            notes += (
                f'{len(present)} ORB-SLAM3 maps aligned as one (--map all): each map has its '
                'own frame, so the numbers mean little (--map largest or each)',
            )
        elif maps > 1:
            notes += (
                f'{maps} ORB-SLAM3 maps tracked (tracking.csv); the estimate holds poses of '
                f'map {only} only',
            )
        result = measure(est, name, where, notes)
        share = sum(shares.get(m, 0.0) for m in present)
        return [replace(result, maps=maps, map_id=only, map_share=share, merged=several)]
    sizes = {m: int(np.count_nonzero(ids == m)) for m in present}
    largest = max(present, key=lambda m: (sizes[m], shares.get(m, 0.0), -m))
    chosen = present if map == 'each' else [largest]
    out = []
    for m in chosen:
        part = replace(
            est,
            stamps_s=est.stamps_s[ids == m],
            xyz=est.xyz[ids == m],
            quat_xyzw=est.quat_xyzw[ids == m],
        )
        which = 'the largest' if m == largest else 'one'
        note = (
            f'{which} of {len(present)} ORB-SLAM3 maps ({sizes[m]} of {len(est)} poses), '
            'aligned alone'
        )
        label_m = f'{name} map {m}' if map == 'each' else name
        note = note if map == 'each' else f'map {m}: {note}'
        result = measure(part, label_m, f'{where} (map {m})', (*notes, note))
        out.append(replace(result, maps=maps, map_id=m, map_share=shares.get(m, 0.0)))
    return out


def _check_options(  # noqa: PLR0917 - the options of ate, checked in one place
    max_dt: float,
    t_offset: float,
    align: Align | None,
    n_align: int | None,
    delta: float,
    delta_unit: DeltaUnit,
    map_choice: MapChoice,
) -> None:
    """The checks of ate's flags and [evaluate]'s keys: the ``EvaluateOptions`` rules."""
    check_fields(
        EvaluateOptions(
            max_dt=max_dt,
            t_offset=t_offset,
            align=align,
            n_align=n_align,
            delta=delta,
            delta_unit=delta_unit,
            map=map_choice,
        )
    )


def _pose_maps(est: Trajectory, frames: list[FrameState]) -> npt.NDArray[np.int64] | None:
    """The map id of each estimate pose (-1: no frame at its stamp); None: no map ids."""
    if not frames or any(f.map_id is None for f in frames):
        return None
    stamps = np.asarray([f.stamp_s for f in frames], dtype=np.float64)
    order = np.argsort(stamps, kind='stable')
    stamps = stamps[order]
    maps = np.asarray([frames[i].map_id for i in order], dtype=np.int64)
    after = np.searchsorted(stamps, est.stamps_s).clip(0, len(stamps) - 1)
    before = (after - 1).clip(0)
    nearer = np.where(
        np.abs(est.stamps_s - stamps[before]) < np.abs(est.stamps_s - stamps[after]), before, after
    )
    near = np.abs(est.stamps_s - stamps[nearer]) <= STAMP_MATCH_S
    return np.where(near, maps[nearer], -1)


def _map_shares(frames: list[FrameState]) -> dict[int, float]:
    """Per map id: the share of all frames tracked in it."""
    counts: dict[int, int] = {}
    for f in frames:
        if f.tracked and f.map_id is not None:
            counts[f.map_id] = counts.get(f.map_id, 0) + 1
    return {m: n / len(frames) for m, n in counts.items()}


@dataclass(frozen=True)
class _Measure:
    """The ATE of one estimate (or one map of it) against ``gt``, with fixed options."""

    gt: Trajectory
    max_dt: float
    t_offset: float
    align: Align
    n_align: int | None
    delta: float
    delta_unit: DeltaUnit
    ok: float | None
    ok_source: str | None

    def __call__(self, est: Trajectory, name: str, where: str, notes: tuple[str, ...]) -> AteResult:
        gt, max_dt, t_offset, align, n_align = (
            self.gt,
            self.max_dt,
            self.t_offset,
            self.align,
            self.n_align,
        )
        gt_ids, est_ids = _associate(gt, est, max_dt, t_offset)
        if not len(gt_ids):
            msg = (
                f'{where}: no pose within {max_dt} s of a ground-truth pose (estimate '
                f'{est.stamps_s[0]:.3f}..{est.stamps_s[-1]:.3f} s, ground truth '
                f'{gt.stamps_s[0]:.3f}..{gt.stamps_s[-1]:.3f} s, offset {t_offset} s); do they '
                'share a clock? see --t-offset, --stamp-scale'
            )
            raise InputError(msg)
        matched = len(gt_ids)
        if n_align is not None and n_align > matched:
            msg = f'{where}: --n-align {n_align} but only {matched} poses matched'
            raise InputError(msg)
        n = matched if n_align is None else n_align
        # Rotations as (M, 4) unit quaternions (``rotations``: scipy's arithmetic).
        gt_xyz, gt_rot = gt.xyz[gt_ids], rotations.normalised(gt.quat_xyzw[gt_ids])
        est_xyz, est_rot = est.xyz[est_ids], rotations.normalised(est.quat_xyzw[est_ids])
        _check_alignable(est_xyz, align, n, where)

        # The similarity evo's PosePath3D.align / align_origin would apply, applied to
        # arrays: evo transforms 4x4 matrices one by one, which takes most of a minute on
        # 100k poses.
        rotation, translation, scale = np.eye(3), np.zeros(3), 1.0
        if align in ('se3', 'sim3'):
            try:
                rotation, translation, scale = umeyama(
                    est_xyz[:n].T, gt_xyz[:n].T, with_scale=align == 'sim3'
                )
            except InputError as err:
                msg = f'{where}: {align} alignment failed ({err}); the estimate may be degenerate'
                raise InputError(msg) from None
        elif align == 'origin':
            to_origin = rotations.compose(gt_rot[0], rotations.inverse(est_rot[0]))
            rotation = rotations.as_matrix(to_origin)
            translation = gt_xyz[0] - rotation @ est_xyz[0]
        rotation = np.asarray(rotation, dtype=np.float64)
        translation = np.asarray(translation, dtype=np.float64).reshape(3)
        aligned_xyz = (float(scale) * est_xyz) @ rotation.T + translation
        aligned_rot = rotations.compose(rotations.from_matrix(rotation), est_rot)

        diff = aligned_xyz - gt_xyz  # evo APE translation_part's E
        e = np.linalg.norm(diff, axis=1)
        # evo APE rotation_angle_deg: the angle of inv(Q) @ P.
        error_rot = rotations.compose(rotations.inverse(gt_rot), aligned_rot)
        rot_err = np.degrees(rotations.angle(error_rot))
        rpe_pairs = _rpe_pairs(aligned_xyz, gt.stamps_s[gt_ids], self.delta, self.delta_unit)
        rpe = _rpe(gt_xyz, gt_rot, aligned_xyz, aligned_rot, rpe_pairs) if len(rpe_pairs) else None
        return AteResult(
            label=name,
            estimate=est.path,
            x=_axis(diff[:, 0]),
            y=_axis(diff[:, 1]),
            z=_axis(diff[:, 2]),
            translation=_stats(e),
            rotation_deg=_stats(rot_err),
            rpe=rpe,
            rpe_delta=(self.delta, self.delta_unit),
            coverage=coverage(gt.stamps_s, gt.stamps_s[gt_ids], len(est)),
            ok_fraction=self.ok,
            alignment=Alignment(
                method=align,
                rotation=rotation,
                translation=translation,
                scale=float(scale),
                poses_used=n,
            ),
            errors=PoseErrors(
                stamps_s=gt.stamps_s[gt_ids],
                gt_xyz=gt_xyz,
                est_xyz=aligned_xyz,
                ex=diff[:, 0].copy(),
                ey=diff[:, 1].copy(),
                ez=diff[:, 2].copy(),
                e=e,
            ),
            ok_source=self.ok_source,
            notes=notes,
        )


def _run_defaults(
    run_dir: Path | None, traj_file: Path | None, align: Align | None
) -> tuple[Align, tuple[str, ...]]:
    """The alignment for an estimate (None asked: sim3 for a mono run) and the notes."""
    notes: list[str] = []
    mono = run_dir is not None and run_record(run_dir).get('mode') == 'mono'
    if traj_file is not None and traj_file.name == KEYFRAME_TRAJECTORY:
        notes.append(
            f'{KEYFRAME_TRAJECTORY}: keyframe poses only (ORB-SLAM3 writes no '
            f'{CAMERA_TRAJECTORY} in mono mode), sparser than the frames'
        )
    if align is None and mono:
        notes.append('sim3 alignment: a monocular run has no metric scale (--align to choose)')
        return 'sim3', tuple(notes)
    return align or 'se3', tuple(notes)


def summarise(results: list[AteResult]) -> dict[str, Spread]:
    """Median, min and max of each headline number over several results."""
    out: dict[str, Spread] = {}
    if not results:
        return out
    for key in results[0].summary():
        values = [v for r in results if (v := r.summary()[key]) is not None]
        if values:
            arr = np.asarray(values, dtype=np.float64)
            out[key] = Spread(float(np.median(arr)), float(arr.min()), float(arr.max()), len(arr))
    return out


def ate_session(
    *,
    groundtruth: Trajectory | Path | str,
    session: Path,
    max_dt: float = MAX_DT_S,
    t_offset: float = 0.0,
    align: Align | None = None,
    n_align: int | None = None,
    delta: float = 1.0,
    delta_unit: DeltaUnit = 'm',
    stamp_scale: float | None = None,
    allow_partial: bool = False,
    map: MapChoice = 'largest',
) -> SessionAte:
    """``ate`` for every ``run_NN`` of a ``run-slam`` session, with median and spread.

    A run without a usable trajectory is listed in ``failed`` (ORB-SLAM3 fails now and
    then; that is part of the result), not raised. ``map`` is ``ate_maps``'s; with
    ``each``, ``runs`` holds a result per map and the median is over each run's largest.

    Raises:
        InputError: Not a session, a ``.partial`` or ``.failed`` session without
            ``allow_partial``, a bad ground truth, or no run could be evaluated.

    """
    session = Path(session)
    runs = run_directories(session) if session.is_dir() else []
    if not runs:
        msg = f'{session}: no run_NN directories; pass a run-slam session directory'
        raise InputError(msg + _unfinished_hint(session))
    state = check_session_state(session, allow_partial=allow_partial)
    total = runs_listed(runs[0].parent)
    gt = _as_trajectory(groundtruth, 'ground truth', stamp_scale)
    done: list[AteResult] = []
    headline: list[AteResult] = []
    failed: list[tuple[Path, str]] = []
    for run_dir in runs:
        if state != 'complete' and (why := unfinished(run_dir)) is not None:
            failed.append((run_dir, why))
            continue
        try:
            per_map = ate_maps(
                groundtruth=gt,
                estimate=run_dir,
                max_dt=max_dt,
                t_offset=t_offset,
                align=align,
                n_align=n_align,
                delta=delta,
                delta_unit=delta_unit,
                stamp_scale=stamp_scale,
                map=map,
            )
        except InputError as err:
            failed.append((run_dir, str(err)))
            continue
        done.extend(per_map)
        headline.append(max(per_map, key=lambda r: r.coverage.estimate_poses))  # the largest
    if not done:
        msg = f'{session}: no run could be evaluated; first: {failed[0][1]}'
        raise InputError(msg)
    return SessionAte(
        session=session,
        runs=done,
        failed=failed,
        summary=summarise(headline),
        state=state,
        runs_total=max(total, len(runs)),
        headline=headline,
    )
