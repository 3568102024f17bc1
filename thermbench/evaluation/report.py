"""Results as text: Markdown tables, the ``ate`` table, and JSON/CSV of ATE results.

One home for how a result is written down, so that ``thermbench ate``, a pipeline's
``report.md``/``report.json``, a suite's comparison and ``regress``'s summary format
their numbers the same way, and a figure's title and its caption describe it in the
same words (``figure_title``). Every function here returns text or JSON-ready objects;
none writes a file (the callers write with ``io.paths.write_atomic``), and none imports
evo or numpy at import time (``cli/ate.py`` reaches it only in ``run``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from itertools import pairwise
from pathlib import PurePath
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping, Sequence
    from pathlib import Path

    from thermbench.evaluation.trajectory import AteResult, SessionAte, Spread

#: Missing values (a metric not measured, a run without tracking.csv) in every table.
MISSING = '-'


def number(value: float | None, spec: str = '{:.4f}') -> str:
    """A value with ``spec`` (a ``str.format`` field), or ``-`` when there is none."""
    return MISSING if value is None else spec.format(value)


def seconds(value: float) -> str:
    """A duration as reports say it: ``12.3 s``."""
    return f'{value:.1f} s'


def markdown_row(cells: Iterable[str]) -> str:
    """``| a | b |``; cells are written as they are (no escaping)."""
    return '| ' + ' | '.join(cells) + ' |'


def markdown_table(head: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A Markdown table: the head, the ``|---|`` rule, a line per row; no final newline."""
    rule = '|' + '---|' * len(head)
    return '\n'.join([markdown_row(head), rule, *(markdown_row(r) for r in rows)])


# --- thermbench ate ----------------------------------------------------------------------

#: The printed table's columns: ``AteResult.summary`` key, heading, format.
ATE_COLUMNS = (
    ('matched', 'poses', '{:.0f}'),
    ('coverage', 'cover', '{:.0%}'),
    ('ok_fraction', 'OK', '{:.0%}'),
    ('maps', 'maps', ''),  # _maps_cell
    ('map_share', 'in map', '{:.0%}'),
    ('rmse_x', 'x rmse', '{:.3f}'),
    ('rmse_y', 'y rmse', '{:.3f}'),
    ('rmse_z', 'z rmse', '{:.3f}'),
    ('rmse', 'rmse', '{:.3f}'),
    ('mean', 'mean', '{:.3f}'),
    ('median', 'median', '{:.3f}'),
    ('max', 'max', '{:.3f}'),
    ('rot_rmse_deg', 'rot deg', '{:.2f}'),
    ('rpe_rmse', 'rpe', '{:.3f}'),
)


def ate_table(rows: Sequence[AteResult], sessions: Sequence[tuple[str, SessionAte]]) -> str:
    """The printed table: one row per estimate (metres), then each session's median [min, max]."""
    head = ['estimate', *(h for _, h, _ in ATE_COLUMNS)]
    body = [[r.label, *(_cell(r, k, f) for k, _, f in ATE_COLUMNS)] for r in rows]
    for name, s in sessions:
        prefix = f'{name}: ' if len(sessions) > 1 or len(rows) > len(s.runs) else ''
        over = f' ({len(s.headline or s.runs)} of {s.runs_total} runs{_which_maps(s)})'
        body.append(
            [f'{prefix}median{over}', *(_median(s.summary.get(k), f) for k, _, f in ATE_COLUMNS)]
        )
        body.append(
            [f'{prefix}min..max', *(_range(s.summary.get(k), f) for k, _, f in ATE_COLUMNS)]
        )
    widths = [max(len(row[c]) for row in [head, *body]) for c in range(len(head))]
    lines = [
        '  '.join(
            cell.ljust(w) if c == 0 else cell.rjust(w)
            for c, (cell, w) in enumerate(zip(row, widths, strict=True))
        )
        for row in [head, *body]
    ]
    notes = [
        f'{name}: {len(s.failed)} run(s) not evaluated: '
        + '; '.join(f'{p.name}: {why}' for p, why in s.failed)
        for name, s in sessions
        if s.failed
    ]
    align = ', '.join(dict.fromkeys(r.alignment.method for r in rows))
    delta, unit = rows[0].rpe_delta if rows else (0.0, 'm')
    footer = f'errors in metres, alignment {align}, RPE over {delta:g} {unit}'
    cover = (
        "cover: share of the ground truth's time span with matched poses (below 100% where "
        'the estimate does not span it: a late start, tracking lost, frames dropped at FFC)'
    )
    states = [
        f'{name}: a {s.state} session (--allow-partial): {len(s.headline or s.runs)} of '
        f'{s.runs_total} '
        'runs evaluated, not a complete result'
        for name, s in sessions
        if s.state != 'complete'
    ]
    sources = []
    if any((r.maps or 0) > 1 for r in rows):
        sources.append(
            "maps: ORB-SLAM3's maps in the run (a new one after each reset, in its own frame); "
            "'N (map k)': the row is map k alone, aligned alone; 'N merged': N maps aligned as "
            'one, numbers that mean little; in map: share of the frames tracked in that map'
        )
    if any(_from_stamps(r) for r in rows):
        sources.append(
            f"OK{STAMPS_MARK}: from the trajectory's stamps against the sequence's frames (a "
            "binary run: a frame with a pose counts), not ORB-SLAM3's per-frame state"
        )
    said: dict[str, list[str]] = {}
    for r in rows:
        for note in r.notes:
            said.setdefault(note, []).append(r.label)
    remarks = [f'{", ".join(labels)}: {note}' for note, labels in said.items()]
    return '\n'.join([*lines, footer, cover, *sources, *remarks, *states, *notes])


#: Marks a tracked share counted from a trajectory's stamps, not from ``tracking.csv``.
STAMPS_MARK = '*'


def _from_stamps(r: AteResult) -> bool:
    """Whether the tracked share was counted from a trajectory's stamps."""
    from thermbench.slam.runs import STAMPS_SOURCE

    return r.ok_source == STAMPS_SOURCE and r.ok_fraction is not None


def _maps_cell(r: AteResult) -> str:
    """``1``; ``2 (map 1)``: one of two maps, measured alone; ``2 merged``: aligned as one."""
    if r.maps is None:
        return MISSING
    if r.merged:
        return f'{r.maps} merged'
    if r.maps > 1 and r.map_id is not None:
        return f'{r.maps} (map {r.map_id})'
    return str(r.maps)


def _which_maps(s: SessionAte) -> str:
    """``; largest map of run_02``: what the median is of, where runs had several maps."""
    several = [r for r in s.headline or s.runs if (r.maps or 0) > 1]
    split = [r.label.split(' map ')[0] for r in several if not r.merged]
    merged = [r.label for r in several if r.merged]
    said = [f'largest map of {", ".join(split)}'] if split else []
    said += [f'maps merged in {", ".join(merged)}'] if merged else []
    return ''.join(f'; {x}' for x in said)


def _cell(r: AteResult, key: str, spec: str) -> str:
    if key == 'maps':
        return _maps_cell(r)
    text = number(r.summary()[key], spec)
    return text + STAMPS_MARK if key == 'ok_fraction' and _from_stamps(r) else text


def _median(s: Spread | None, fmt: str) -> str:
    fmt = fmt or '{:g}'
    return MISSING if s is None else fmt.format(s.median)


def _range(s: Spread | None, fmt: str) -> str:
    fmt = fmt or '{:g}'
    return MISSING if s is None else f'{fmt.format(s.min)}..{fmt.format(s.max)}'


def ate_result_json(r: AteResult) -> dict[str, Any]:
    """Every number of one result (per axis, rotation, RPE, coverage, the alignment)."""
    return {
        'label': r.label,
        'estimate': None if r.estimate is None else str(r.estimate),
        'x': asdict(r.x),
        'y': asdict(r.y),
        'z': asdict(r.z),
        'translation': asdict(r.translation),
        'rotation_deg': asdict(r.rotation_deg),
        'rpe': None if r.rpe is None else asdict(r.rpe),
        'rpe_delta': {'value': r.rpe_delta[0], 'unit': r.rpe_delta[1]},
        'coverage': asdict(r.coverage),
        'ok_fraction': r.ok_fraction,
        'ok_source': r.ok_source,
        'notes': list(r.notes),
        'maps': r.maps,
        'map_id': r.map_id,
        'map_share': r.map_share,
        'merged': r.merged,
        'alignment': {
            'method': r.alignment.method,
            'rotation': r.alignment.rotation.tolist(),
            'translation': r.alignment.translation.tolist(),
            'scale': r.alignment.scale,
            'poses_used': r.alignment.poses_used,
        },
    }


def session_json(name: str, s: SessionAte) -> dict[str, Any]:
    """A session's state, its k of n runs, the spread of each number and the failed runs."""
    return {
        'name': name,
        'session': str(s.session),
        'state': s.state,
        'runs_evaluated': len(s.headline or s.runs),
        'runs_total': s.runs_total,
        'runs_note': f'{len(s.headline or s.runs)} of {s.runs_total} runs{_which_maps(s)}',
        'maps_per_run': [r.maps for r in s.headline or s.runs],
        'summary': {k: asdict(v) for k, v in s.summary.items()},
        'failed': [{'run': str(p), 'error': why} for p, why in s.failed],
    }


def ate_json(
    groundtruth: Path,
    options: Mapping[str, Any],
    rows: Sequence[AteResult],
    sessions: Sequence[tuple[str, SessionAte]],
) -> dict[str, Any]:
    """``thermbench ate --json``: the ground truth, the options, each estimate and session."""
    return {
        'groundtruth': str(groundtruth),
        'options': dict(options),
        'estimates': [ate_result_json(r) for r in rows],
        'sessions': [session_json(name, s) for name, s in sessions],
    }


def errors_csv(rows: Sequence[AteResult]) -> str:
    """Per-pose errors in metres, ``label,stamp,ex,ey,ez,e`` (``thermbench ate --csv``)."""
    lines = ['label,stamp,ex,ey,ez,e']
    for r in rows:
        err = r.errors
        for t, x, y, z, e in zip(err.stamps_s, err.ex, err.ey, err.ez, err.e, strict=True):
            lines.append(f'{r.label},{t:.6f},{x:.6f},{y:.6f},{z:.6f},{e:.6f}')
    return '\n'.join(lines) + '\n'


# --- pipeline and suite reports -----------------------------------------------------------


@dataclass(frozen=True)
class Metric:
    """One number a report shows: its key, its name, its unit and how it is written.

    Attributes:
        key: The ``AteResult.summary`` key (a pipeline's metric key for depth).
        label: Its name in the report.
        unit: ``m``, ``deg``, ``s``, ``%`` (a share, written times 100), ``count`` or
            ``ratio``.
        spec: A ``str.format`` field for the value (not used for ``%``).

    """

    key: str
    label: str
    unit: str
    spec: str = '{:.4f}'

    def cell(self, value: float | None) -> str:
        """The value as the report writes it, without its unit (``-`` when missing)."""
        if value is None or value != value:  # noqa: PLR0124 - NaN is not equal to itself
            return MISSING
        return f'{100 * value:.1f}' if self.unit == '%' else self.spec.format(value)

    @property
    def heading(self) -> str:
        """``X RMSE (m)``: the name with its unit, for a column head."""
        return f'{self.label} ({self.unit})'


#: The per-run numbers of a pipeline's report, in its order (each with min..max over runs).
ATE_METRICS = (
    Metric('rmse_x', 'X RMSE', 'm'),
    Metric('rmse_y', 'Y RMSE', 'm'),
    Metric('rmse_z', 'Z RMSE', 'm'),
    Metric('rmse', 'Euclidean RMSE', 'm'),
    Metric('mean', 'Euclidean mean', 'm'),
    Metric('max', 'Euclidean max', 'm'),
    Metric('rot_rmse_deg', 'rotation RMSE', 'deg', '{:.2f}'),
    Metric('rpe_rmse', 'RPE RMSE', 'm'),
    Metric('coverage', 'coverage', '%'),
    Metric('longest_gap_s', 'longest gap', 's', '{:.2f}'),
    Metric('ok_fraction', 'frames tracked OK', '%'),
    Metric('maps', 'ORB-SLAM3 maps', 'count', '{:g}'),
    Metric('map_share', 'frames tracked in the map measured', '%'),
    Metric('matched', 'poses matched', 'count', '{:g}'),
)
#: Predicted depth against the sensor's (``[convert] depth = "model"``): one value each.
DEPTH_METRICS = (
    Metric('depth_abs_rel', 'predicted depth AbsRel', 'ratio'),
    Metric('depth_rmse', 'predicted depth RMSE', 'm'),
    Metric('depth_a1', 'predicted depth within 1.25x (a1)', '%'),
)
#: The per-run table's columns (a subset of ``ATE_METRICS``, to stay readable).
RUN_COLUMNS = ('matched', 'coverage', 'ok_fraction', 'maps', 'rmse_x', 'rmse_y', 'rmse_z',
               'rmse', 'mean', 'max', 'rot_rmse_deg')  # fmt: skip
#: What each alignment does, in words.
ALIGN_WORDS = {
    'se3': 'rotation and translation fitted to the ground truth (Umeyama), scale kept',
    'sim3': 'rotation, translation and scale fitted to the ground truth (Umeyama)',
    'origin': 'the first poses made to coincide, nothing fitted',
    'none': 'not aligned: the estimate as ORB-SLAM3 wrote it',
}
#: A figure's caption by its name (``plots.FIGURES``); ``{subject}``: whose estimates.
CAPTIONS = {
    'trajectory_top': 'Top view (x-y plane, metres, equal scales): the ground truth (dashed, '
    'start marked) and {subject} after alignment.',
    'trajectory_3d': '3D view (metres): the ground truth (dashed) and {subject} after alignment.',
    'xyz': 'Position x, y and z (metres) against time (seconds from the first ground-truth '
    'pose): the ground truth (dashed) and {subject} after alignment.',
    'axis_errors': 'Error per axis, |e_x|, |e_y|, |e_z| (metres), against time (seconds) for '
    "{subject}; each dashed line and its legend entry ('mean ... m') is that estimate's mean "
    'absolute error on that axis.',
    # thermbench sweep's figures
    'ate_per_cell': 'ATE RMSE (metres) of {subject} over its runs: the line is the median, the '
    'box the quartiles, the whiskers reach 1.5 IQR, circles are runs beyond them.',
    'tracked_per_cell': 'Share of frames ORB-SLAM3 tracked OK (0 to 1), the median over the '
    'runs of {subject}.',
}
_STATE_WORDS = {'partial': 'interrupted', 'failed': 'marked failed'}
_ALIGNED = {
    'se3': 'SE(3)-aligned',
    'sim3': 'Sim(3)-aligned (with scale)',
    'origin': 'aligned at the first pose',
    'none': 'not aligned',
}
_MODES = {'rgbd': 'RGB-D', 'mono': 'monocular'}


def slam_name(mode: str, image: str | None = None) -> str:
    """ORB-SLAM3 and its mode (``rgbd``, ``mono``) in a reader's words, with the image fed.

    >>> slam_name('rgbd', 'thermal 160x128')
    'ORB-SLAM3 RGB-D on thermal 160x128'
    """
    name = f'ORB-SLAM3 {_MODES.get(mode, mode)}'
    return f'{name} on {image}' if image else name


def figure_title(sequence: str, pipeline: str, results: Sequence[AteResult]) -> str:
    """What a figure shows, in one wording: its title, and how its caption begins.

    Args:
        sequence: The sequence's name (``bright_line``).
        pipeline: What made the estimates (``demo: ORB-SLAM3 RGB-D, 3 runs``).
        results: The results drawn; their alignment is read from them. Results aligned
            in different ways say each one's.

    Returns:
        ``sequence | pipeline | alignment``, e.g.
        ``bright_line | demo: ORB-SLAM3 RGB-D | SE(3)-aligned``.
    """
    methods = list(dict.fromkeys(r.alignment.method for r in results))
    aligned = ', '.join(_ALIGNED.get(m, f'aligned by {m}') for m in methods)
    partial = {
        r.alignment.poses_used for r in results if r.alignment.poses_used < r.coverage.matched
    }
    if len(partial) == 1 and methods and methods[0] in {'se3', 'sim3'}:
        aligned += f' on the first {partial.pop()} poses'
    return ' | '.join(part for part in (sequence, pipeline, aligned) if part)


@dataclass(frozen=True)
class PipelineReport:
    """What a pipeline's report says: what was run, each run's numbers, their spread.

    Attributes:
        name: The pipeline's name (the heading).
        description: ``[pipeline] description`` (left out when empty).
        setup: What was run, as (item, value in words): bag, pipeline file, image, refiner,
            depth, model, SLAM and so on, in order.
        versions: Package versions (``thermbench``, ``pyorbslam3``, ``python``).
        evaluate: ``[evaluate]`` as given (alignment, map, max_dt, ...).
        session: The ATE of every run; None where none was measured.
        metrics: The pipeline's metrics (``<number>_median``, ``_max``, depth).
        figures: Figure paths relative to the report.
        stages_s: Seconds per stage, in order.
        groundtruth_s: The first and last ground-truth stamp (seconds).
        image: The image ORB-SLAM3 saw, e.g. ``thermal 160x128``.
        image_px: Its width and height in pixels (None: not known).
        ffc_dropped: Frames the converter dropped, frozen by a flat-field correction.
        sequence: The recording's name (the bag's stem, or the simulated scenario and
            seed); a suite draws only members of one sequence in one figure.
        title: The title its figures carry (``figure_title``); their captions begin with
            it. Empty: made from the name, the sequence and the results.

    """

    name: str
    description: str = ''
    setup: Sequence[tuple[str, str]] = ()
    versions: Mapping[str, str] = field(default_factory=dict)
    evaluate: Mapping[str, Any] = field(default_factory=dict)
    session: SessionAte | None = None
    metrics: Mapping[str, float | None] = field(default_factory=dict)
    figures: Sequence[str] = ()
    stages_s: Mapping[str, float] = field(default_factory=dict)
    groundtruth_s: tuple[float, float] | None = None
    image: str = ''
    image_px: tuple[int, int] | None = None
    ffc_dropped: int = 0
    sequence: str = ''
    title: str = ''

    @property
    def results(self) -> list[AteResult]:
        """The result per run the summary is over."""
        return [] if self.session is None else list(self.session.headline or self.session.runs)

    @property
    def alignments(self) -> list[str]:
        """The alignments the runs were measured with (a monocular run's sim3 by default)."""
        made = dict.fromkeys(r.alignment.method for r in self.results)
        return list(made) or [str(self.evaluate.get('align') or 'se3')]


def unit_of(metric: str) -> str:
    """The unit of a pipeline metric (``rmse_median``: ``m``; ``runs_failed``: ``count``)."""
    if metric == 'runs_failed':
        return 'count'
    for m in (*ATE_METRICS, *DEPTH_METRICS):
        if metric in {m.key, f'{m.key}_median', f'{m.key}_max'}:
            return m.unit
    return ''


def spread(report: PipelineReport, metric: Metric) -> Spread | None:
    """Median, min and max over the runs of one number; for depth, its one value."""
    if report.session is not None and metric.key in report.session.summary:
        return report.session.summary[metric.key]
    value = report.metrics.get(metric.key)
    if value is None or metric.key not in {m.key for m in DEPTH_METRICS}:
        return None
    from thermbench.evaluation.trajectory import Spread

    return Spread(value, value, value, 1)


def report_metrics(*reports: PipelineReport) -> list[Metric]:
    """The rows of the summary: the depth ones only where depth was predicted."""
    depth = any(r.metrics.get('depth_abs_rel') is not None for r in reports)
    return [*ATE_METRICS, *(DEPTH_METRICS if depth else ())]


def runs_said(report: PipelineReport) -> str:
    """``3 of 3 runs``: what the median is over."""
    s = report.session
    if s is None:
        return 'no runs'
    return f'{len(report.results)} of {s.runs_total or len(report.results)} runs{_which_maps(s)}'


def alignment_said(report: PipelineReport) -> str:
    """The alignment in words, with the map measured and the stamp tolerance."""
    methods = '; '.join(f'{m}: {ALIGN_WORDS.get(m, m)}' for m in report.alignments)
    ev = report.evaluate
    from thermbench.evaluation.choices import MAX_DT_S

    extra = (
        f'; map {ev.get("map", "largest")}; poses matched within {ev.get("max_dt", MAX_DT_S):g} s'
    )
    if ev.get('t_offset'):
        extra += f', estimate shifted by {ev["t_offset"]:g} s'
    return methods + extra


def versions_said(versions: Mapping[str, str]) -> str:
    """``thermbench 0.1.0, pyorbslam3 0.1.1, python 3.11.7``."""
    return ', '.join(f'{k} {v}' for k, v in versions.items()) or MISSING


def _setup_rows(report: PipelineReport) -> list[tuple[str, str]]:
    return [
        *report.setup,
        ('alignment', alignment_said(report)),
        ('runs', runs_said(report)),
        ('versions', versions_said(report.versions)),
    ]


def _uncovered(r: AteResult, first_s: float, last_s: float) -> tuple[float, float, float, int]:
    """Seconds of ground truth without a pose: before, after, in gaps (and how many gaps)."""
    from statistics import median

    from thermbench.evaluation.trajectory import GAP_PERIODS

    t = sorted(set(r.errors.stamps_s.tolist()))
    if not t:
        return last_s - first_s, 0.0, 0.0, 0
    steps = [b - a for a, b in pairwise(t)]
    limit = GAP_PERIODS * median(steps) if steps else 0.0
    gaps = [s for s in steps if s > limit]
    return max(t[0] - first_s, 0.0), max(last_s - t[-1], 0.0), sum(gaps), len(gaps)


def coverage_said(report: PipelineReport) -> str:
    """What coverage and tracked mean, and why they differ here (the median run's)."""
    said = (
        "Coverage is the share of the ground truth's time span that has matched poses; "
        '"frames tracked OK" is the share of the sequence\'s frames ORB-SLAM3 tracked. '
        'Coverage is lower where the camera delivered no frames (before the first, after '
        'the last, frames dropped at a flat-field correction) or tracking was lost.'
    )
    runs = [r for r in report.results if r.coverage.matched]
    if not runs or report.groundtruth_s is None:
        return said
    r = sorted(runs, key=lambda x: x.coverage.fraction)[(len(runs) - 1) // 2]
    before, after, gaps, count = _uncovered(r, *report.groundtruth_s)
    span = r.coverage.groundtruth_span_s
    parts = [f'{before:.2f} s before the first pose', f'{after:.2f} s after the last']
    if count:
        parts.append(f'{gaps:.2f} s in {count} gap(s) between poses')
    ffc = (
        f' (the converter dropped {report.ffc_dropped} frames frozen by flat-field corrections)'
        if report.ffc_dropped and count
        else ''
    )
    tracked = Metric('ok_fraction', '', '%').cell(r.ok_fraction)
    return (
        f'{said} Here ({r.label}): coverage {100 * r.coverage.fraction:.1f} % and tracked '
        f"{tracked} %: of the ground truth's {span:.2f} s, {', '.join(parts)}{ffc} have no "
        'pose.'
    )


def _percent_of(part: float, whole: float) -> str:
    return f'{100 * part / whole:.0f} %' if whole > 0 else MISSING


def reading(report: PipelineReport) -> str:
    """One paragraph: the result, its spread, and what would make it tighter."""
    runs = report.results
    s = report.session
    if s is None or not runs:
        failed = '' if s is None else f' ({len(s.failed)} runs failed: see the runs table)'
        return f'No run could be evaluated{failed}: there is no result.'
    rmse = s.summary['rmse']
    ok = s.summary.get('ok_fraction')
    cov = s.summary['coverage']
    where = f' on {report.image}' if report.image else ''
    text = (
        f'Over {runs_said(report)}{where}, the median ATE (Euclidean RMSE after '
        f'{"/".join(report.alignments)} alignment) is {rmse.median:.3f} m'
    )
    if len(runs) > 1:
        text += (
            f'; the runs range from {rmse.min:.3f} to {rmse.max:.3f} m, a spread of '
            f'{_percent_of(rmse.max - rmse.min, rmse.median)} of the median'
        )
    tracked = '' if ok is None else f'{100 * ok.median:.0f} % of the frames tracked OK and '
    text += f', with {tracked}{100 * cov.median:.0f} % of the ground truth covered. '
    if len(runs) > 1:
        few = (
            f' {len(runs)} runs are few: the range is a rough bound, and a rerun can give a '
            'median outside it.'
            if len(runs) < 5
            else ''
        )
        text += (
            'ORB-SLAM3 is not deterministic (its threads interleave differently each time), so '
            'identical runs differ: a difference smaller than this spread is noise, not a '
            f'result.{few} More runs give a steadier median (`--set slam.runs=10`)'
        )
    else:
        text += (
            'One run: how much ORB-SLAM3 varies from run to run (it is not deterministic) is '
            'not measured; set `slam.runs` to 3 or more (`--set slam.runs=5`) for a median '
            'and a spread'
        )
    if report.image_px is not None and report.image_px[0] * report.image_px[1] <= 320 * 256:
        w, h = report.image_px
        text += (
            f'; at {w}x{h} pixels ORB-SLAM3 finds few features per frame, so the error is '
            'larger and varies more than at a higher resolution'
        )
    text += '.'
    if s.failed:
        text += f' {len(s.failed)} run(s) failed and are left out of the median.'
    if s.state != 'complete':
        text += f' The session was {_STATE_WORDS.get(s.state, s.state)}: not a complete result.'
    return text


def maps_said(report: PipelineReport) -> str:
    """Map resets: how many runs started new maps, and what the numbers are of."""
    counts = [r.maps for r in report.results if r.maps is not None]
    most = max(counts) if counts else report.metrics.get('maps_max')
    if most is None:
        return ''
    if most <= 1:
        return 'No map resets: ORB-SLAM3 kept one map in every run.'
    several = sum(c > 1 for c in counts)
    head = (
        f'Map resets: {several} of {len(counts)} runs lost tracking and started new maps (up '
        f'to {most:g} in a run). '
        if counts
        else ''
    )
    return head + _maps_said(report.metrics).strip()


def _maps_said(metrics: Mapping[str, float | None]) -> str:
    """What the numbers are of where a run had several maps (a paragraph), or ''."""
    most = metrics.get('maps_max')
    if most is None or most <= 1:
        return ''
    if metrics.get('merged_max'):
        return (
            f'A run had {most:g} ORB-SLAM3 maps, aligned as one (`[evaluate] map = "all"`): '
            'each map has its own frame, so these numbers mean little.\n\n'
        )
    return (
        f'A run had {most:g} ORB-SLAM3 maps (tracking was lost and a new map started): '
        "each run's numbers are of its largest map, aligned alone, never of its maps "
        'merged.\n\n'
    )


def caption(figure: str, subject: str) -> str:
    """The caption of a figure (a path; its stem names it, as ``plots.FIGURES`` does)."""
    stem = PurePath(figure).stem
    text = CAPTIONS.get(stem, f'{stem.replace("_", " ")} of {{subject}}.')
    return text.format(subject=subject)


def figures_markdown(figures: Sequence[str], subject: str, title: str) -> str:
    """Each figure with ``Figure N. <title>: <caption>`` under it."""
    blocks = []
    for n, f in enumerate(figures, 1):
        stem = PurePath(f).stem
        blocks.append(f'![{stem}]({f})\n\n*Figure {n}. {title}: {caption(f, subject)}*')
    return '\n\n'.join(blocks)


def caption_subject(report: PipelineReport) -> str:
    """How a pipeline's captions begin: the title its figures carry, word for word."""
    return report.title or figure_title(report.sequence, report.name, report.results)


def _summary_table(reports: Sequence[PipelineReport], *, split: bool) -> str:
    """Metric rows with units; ``split``: median and min..max columns (one pipeline)."""
    rows = []
    for m in report_metrics(*reports):
        cells = []
        for r in reports:
            s = spread(r, m)
            median = MISSING if s is None else m.cell(s.median)
            span = MISSING if s is None or s.n < 2 else f'{m.cell(s.min)}..{m.cell(s.max)}'
            cells += (
                [median, span] if split else [median if span == MISSING else f'{median} ({span})']
            )
        rows.append([m.label, m.unit, *cells])
    if split:
        head = ['metric', 'unit', f'median over {runs_said(reports[0])}', 'min..max']
    else:
        head = ['metric', 'unit', *(f'{r.name}: median (min..max)' for r in reports)]
    return markdown_table(head, rows)


def _runs_table(report: PipelineReport) -> str:
    """One row per run (each map of it with ``map = "each"``), then failed runs."""
    s = report.session
    columns = [m for key in RUN_COLUMNS for m in ATE_METRICS if m.key == key]
    rows = []
    for r in [] if s is None else s.runs:
        summary = r.summary()
        maps = _maps_cell(r)
        rows.append(
            [r.label, *(maps if m.key == 'maps' else m.cell(summary[m.key]) for m in columns)]
        )
    for path, why in [] if s is None else s.failed:
        rows.append([PurePath(path).name, f'failed: {why}', *([''] * (len(columns) - 1))])
    return markdown_table(['run', *(m.heading for m in columns)], rows)


def pipeline_markdown(report: PipelineReport) -> str:
    """A pipeline's ``report.md``: what was run, the result read, its runs, the figures."""
    parts = [f'# {report.name}']
    if report.description.strip():
        parts.append(report.description.strip())
    parts += [
        '## What was run',
        markdown_table(['item', 'value'], _setup_rows(report)),
        '## Result',
        reading(report),
        _summary_table([report], split=True),
        coverage_said(report),
    ]
    if said := maps_said(report):
        parts.append(said)
    parts += ['## Runs', _runs_table(report)]
    times = ', '.join(f'{k} {seconds(v)}' for k, v in report.stages_s.items())
    if times:
        parts.append(f'Stage times: {times}.')
    if shown := [f for f in report.figures if PurePath(f).suffix != '.pdf']:
        # The PDFs (for a paper) are listed in report.json; Markdown shows the PNGs.
        parts += [
            '## Figures',
            figures_markdown(shown, 'each run (its own colour)', caption_subject(report)),
        ]
    return '\n\n'.join(parts) + '\n'


def _spread_json(s: Spread | None) -> dict[str, Any] | None:
    return None if s is None else asdict(s)


def pipeline_json(report: PipelineReport, **extra: Any) -> dict[str, Any]:
    """``report.json``: what ``report.md`` says, as data (units, runs, spread, alignment).

    Args:
        report: The report.
        **extra: Further keys, written last (``reused_sequence``...).

    """
    s = report.session
    metrics = report_metrics(report)
    title = caption_subject(report)
    return {
        'pipeline': report.name,
        'description': report.description,
        'sequence': report.sequence,
        'figure_title': title,
        'setup': dict(report.setup),
        'alignment': {
            'methods': report.alignments,
            'words': alignment_said(report),
            'options': dict(report.evaluate),
        },
        'versions': dict(report.versions),
        'runs_evaluated': len(report.results),
        'runs_total': 0 if s is None else s.runs_total,
        'session_state': None if s is None else s.state,
        'units': {m.key: m.unit for m in metrics},
        'summary': {
            m.key: {'label': m.label, 'unit': m.unit, **(_spread_json(spread(report, m)) or {})}
            for m in metrics
        },
        'runs': [
            {'run': r.label, **{m.key: r.summary()[m.key] for m in ATE_METRICS}}
            for r in ([] if s is None else s.runs)
        ],
        'failed': [] if s is None else [{'run': str(p), 'error': w} for p, w in s.failed],
        'reading': reading(report),
        'coverage_note': coverage_said(report),
        'maps_note': maps_said(report),
        'metrics': dict(report.metrics),
        'stages_s': dict(report.stages_s),
        'figures': [
            {'path': f, 'caption': f'{title}: {caption(f, "each run")}'} for f in report.figures
        ],
        **extra,
    }


def _compare_said(reports: Sequence[PipelineReport]) -> str:
    """Whether the pipelines' RMSE ranges overlap: a difference, or noise."""
    ranges = [(r.name, r.session.summary['rmse']) for r in reports if r.session and r.results]
    if len(ranges) < 2:
        return ''
    said = '; '.join(
        f'{n} {s.median:.3f} m ({s.min:.3f}..{s.max:.3f} m, {s.n} runs)' for n, s in ranges
    )
    lo = min(ranges, key=lambda x: x[1].median)
    apart = all(lo[1].max < s.min for n, s in ranges if n != lo[0])
    verdict = (
        f"{lo[0]} is lower and its runs never reach the others': a difference larger than "
        'run-to-run noise.'
        if apart
        else "The ranges overlap: at these run counts the difference is within ORB-SLAM3's "
        'run-to-run spread, not a result (more runs: `--set slam.runs=10`).'
    )
    return f'Median ATE RMSE: {said}. {verdict}'


def suite_markdown(
    name: str,
    *,
    description: str,
    source: str,
    members: Sequence[PipelineReport],
    links: Sequence[tuple[str, str]],
    figures: Sequence[str],
    title: str = '',
) -> str:
    """A suite's ``report.md``: the members side by side, with the rows of their reports.

    Args:
        name: The suite's name (the heading).
        description: ``[pipeline] description`` (left out when empty).
        source: The line under it (the suite file, the version).
        members: Each member's report, in order.
        links: Each member's name and its report's path relative to the suite's folder's
            parent.
        figures: Figure paths relative to the report.
        title: The title the figures carry (``figure_title``); their captions begin with it.

    """
    items = list(dict.fromkeys(k for m in members for k, _ in _setup_rows(m)))
    setups = [dict(_setup_rows(m)) for m in members]
    setup = markdown_table(
        ['item', *(m.name for m in members)],
        ([k, *(s.get(k, MISSING) for s in setups)] for k in items),
    )
    parts = [f'# {name}']
    if description.strip():
        parts.append(description.strip())
    parts += [source, '## What was run', setup, '## Result']
    if said := _compare_said(members):
        parts.append(said)
    parts += [_summary_table(members, split=False)]
    parts += [f'{m.name}: {reading(m)}' for m in members]
    listed = '\n'.join(f'- {n}: [{link}](../{link})' for n, link in links)
    parts += ['Per-pipeline reports (each run, coverage, map resets):\n' + listed]
    if figures:
        subject = "each pipeline's median run (by RMSE)"
        parts += ['## Figures', figures_markdown(figures, subject, title or name)]
    return '\n\n'.join(parts) + '\n'


def suite_json(
    name: str,
    members: Sequence[PipelineReport],
    figures: Sequence[str],
    title: str = '',
    **extra: Any,
) -> dict[str, Any]:
    """A suite's ``report.json``: each member's report as data, the comparison, captions."""
    subject = "each pipeline's median run (by RMSE)"
    return {
        'suite': name,
        'comparison': _compare_said(members),
        'pipelines': {m.name: dict(m.metrics) for m in members},
        'members': {m.name: pipeline_json(m) for m in members},
        'figure_title': title,
        'figures': [
            {'path': f, 'caption': f'{title or name}: {caption(f, subject)}'} for f in figures
        ],
        **extra,
    }
