"""Trajectory files and topics as evo reads them, or refused with the flag that reads them.

``read_trajectory`` reads what real ground truth comes as: TUM files (``timestamp tx ty
tz qx qy qz qw``: ORB-SLAM3's output, the TUM RGB-D benchmark's ground truth), CSV files
whose header names the columns (EuRoC/ASL ``#timestamp [ns], p_RS_R_x [m], ..., q_RS_w
[], ...``: quaternion w first), ``rostopic echo -p`` CSV files of a pose topic (header
``%time,field.header.seq,field.header.stamp,...,field.pose.position.x,...``: how labs
often export motion capture), KITTI pose files (12 numbers per line, no stamps) and
pose topics inside bags (``BAG:/topic``, ``BAG:/tf:parent.child``).

Each file is read on its own terms: stamps in nanoseconds are recognised per file (two
files in different units are each scaled), stamps out of order are sorted, and repeated
stamps with different poses (the TUM benchmark has them) are kept, as evo keeps them;
each with one warning line. What cannot be read without guessing is refused with the
remedy: an 8-column CSV without a header says nothing of its quaternion order, a
12-column file is KITTI only when said so.
A refusal is a ``TrajectoryError`` (an ``InputError``: exit code 2); a damaged bag is
the ``BagError`` of ``thermbench.io.bags``.

Deliberately not here: matching, aligning and measuring (``thermbench.evaluation
.trajectory``), and writing trajectories.
"""

from __future__ import annotations

import csv
import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from thermbench.errors import TrajectoryError
from thermbench.evaluation.choices import TrajectoryFormat
from thermbench.io.tum import finite_values, read_plain, read_table, table_values, tum_values
from thermbench.slam.runs import CAMERA_TRAJECTORY

if TYPE_CHECKING:
    import numpy.typing as npt
    from evo.core.trajectory import PoseTrajectory3D

    Array = npt.NDArray[np.float64]

log = logging.getLogger(__name__)

#: Stamps above this are not seconds since 1970 (that is ~1.7e9) but nanoseconds.
NS_STAMP = 1e12
#: evo's ``tf_cache_lookup_frequency`` default: a ``/tf`` chain is sampled at this rate.
TF_LOOKUP_HZ = 10
_UNIT = re.compile(r'\[([^\]]*)\]')
_STAMP_NAMES = {'timestamp', 'time', 't', 'stamp', 'ts', 'timestamp_ns', 'time_ns', 'time_s'}
_POINT = 'geometry_msgs/msg/PointStamped'
_BAG_SUFFIXES = {'.bag', '.mcap', '.db3'}
#: ``rostopic echo -p``'s first column: the receive time in nanoseconds.
ROSTOPIC_TIME = '%time'
#: The pose fields ``rostopic echo -p`` names, by suffix: PoseStamped and Odometry
#: (``.position``, ``.orientation``), TransformStamped (``.translation``, ``.rotation``).
_ROSTOPIC_POSE = (('position', 'orientation'), ('translation', 'rotation'))


class UnknownLayoutError(TrajectoryError):
    """A file whose column layout cannot be known without guessing (``auto`` refuses it)."""


@dataclass(frozen=True)
class Trajectory:
    """Stamped camera-to-world poses, as a TUM file holds them.

    Attributes:
        stamps_s: (N,) float64 stamps in seconds, non-decreasing (a stamp repeats where
            the file repeats it with another pose, as in the TUM benchmark's ground truth).
        xyz: (N, 3) float64 positions in metres.
        quat_xyzw: (N, 4) float64 unit quaternions, TUM order (qx qy qz qw).
        name: What the trajectory is called in tables and legends.
        path: The file it was read from, if any.
        indexed: The file had no stamps (KITTI): ``stamps_s`` is the pose index, and it
            can only be matched index by index with another such trajectory.

    """

    stamps_s: Array
    xyz: Array
    quat_xyzw: Array
    name: str = ''
    path: Path | None = None
    indexed: bool = False

    def __len__(self) -> int:
        return len(self.stamps_s)

    def to_evo(self, *, stamp_offset_s: float = 0.0) -> PoseTrajectory3D:
        """The trajectory as evo's ``PoseTrajectory3D`` (quaternions in evo's wxyz order)."""
        from evo.core.trajectory import PoseTrajectory3D  # evo costs 0.1 s to import

        return PoseTrajectory3D(
            positions_xyz=self.xyz,
            orientations_quat_wxyz=self.quat_xyzw[:, [3, 0, 1, 2]],
            timestamps=self.stamps_s + stamp_offset_s,
        )


@dataclass(frozen=True)
class _Table:
    """The numbers of a text file: rows of fields, their line numbers, the header's names.

    A plain file (``thermbench.io.tum.read_plain``) comes as ``values`` at once, with
    ``rows`` empty: every line has ``width`` numbers.
    """

    rows: list[list[str]]
    numbers: list[int]
    header: list[str] | None
    commas: bool
    values: Array | None = None

    @property
    def width(self) -> int:
        """The number of fields of the first line."""
        return self.values.shape[1] if self.values is not None else len(self.rows[0])


# --- the common part: checks, units, order ---------------------------------------------


def _finish(
    where: Path | str,
    raw_stamps: Array,
    xyz: Array,
    quat_xyzw: Array,
    numbers: list[int] | None,
    *,
    stamp_scale: float | None,
    unit_ns: bool | None,
    name: str,
    path: Path | None,
    flag: str,
) -> Trajectory:
    """Check values, put stamps in seconds and in order; see the module docstring.

    ``unit_ns`` is what the format says of its stamps (None: nothing, detect); an
    explicit ``stamp_scale`` overrides both.
    """

    def at(i: int) -> str:
        return f'{where}:{numbers[i]}' if numbers is not None else f'{where} (pose {i + 1})'

    values = np.c_[raw_stamps, xyz, quat_xyzw]
    finite = np.isfinite(values).all(axis=1)
    if not finite.all():
        msg = f'{at(int(np.argmin(finite)))}: NaN or infinite value'
        raise TrajectoryError(msg)
    norms = np.linalg.norm(quat_xyzw, axis=1)
    if (norms < 1e-6).any():
        msg = f'{at(int(np.argmax(norms < 1e-6)))}: zero quaternion'
        raise TrajectoryError(msg)
    notes: list[str] = []
    big = float(np.abs(raw_stamps).max()) > NS_STAMP
    if stamp_scale is not None:
        stamps = _scaled(raw_stamps, float(stamp_scale))
        if float(np.abs(stamps).max()) > NS_STAMP:
            msg = (
                f'{where}: stamps look like nanoseconds, but {flag} {stamp_scale:g} keeps them '
                f'so; pass {flag} 1e-9, or leave it out to detect the unit per file'
            )
            raise TrajectoryError(msg)
    elif unit_ns or (unit_ns is None and big):
        stamps = _scaled(raw_stamps, 1e-9)
        if unit_ns is None:
            notes.append('stamps read as nanoseconds')
    else:
        stamps = raw_stamps.astype(np.float64, copy=True)
    order = np.argsort(stamps, kind='stable')
    back = int((np.diff(stamps) < 0).sum())
    if back:
        # evo matches unsorted stamps by a linear search in file order; the pairs (and the
        # APE after se3/sim3 alignment) are the same as after sorting.
        notes.append(f'{back} stamp(s) step back: sorted')
        stamps, xyz, quat_xyzw, norms = stamps[order], xyz[order], quat_xyzw[order], norms[order]
    same_stamp = np.diff(stamps) == 0
    same_pose = (xyz[1:] == xyz[:-1]).all(axis=1) & (quat_xyzw[1:] == quat_xyzw[:-1]).all(axis=1)
    repeated = np.r_[False, same_stamp & same_pose]
    if repeated.any():
        # ORB-SLAM3 writes the same line again for frames after a map reset; a repeat
        # carries nothing, and a pose at a stamp counts once.
        notes.append(f'{int(repeated.sum())} repeated lines (same stamp, same pose) ignored')
        keep = ~repeated
        stamps, xyz, quat_xyzw, norms = stamps[keep], xyz[keep], quat_xyzw[keep], norms[keep]
    if (twins := int((np.diff(stamps) == 0).sum())) > 0:
        notes.append(f'{twins} stamp(s) repeat with another pose: kept, as evo keeps them')
    if notes:
        log.warning('%s: %s', where, '; '.join(notes))
    return Trajectory(
        stamps_s=stamps,
        xyz=np.ascontiguousarray(xyz, dtype=np.float64),
        quat_xyzw=quat_xyzw / norms[:, None],
        name=name,
        path=path,
    )


def _scaled(stamps: Array, scale: float) -> Array:
    # Dividing by 1e9, as evo's EuRoC reader does, rounds once where multiplying by 1e-9
    # rounds twice: stamps equal to evo's give evo's matches.
    return stamps / 1e9 if scale == 1e-9 else stamps * scale


def _default_name(path: Path) -> str:
    return path.parent.name if path.name == CAMERA_TRAJECTORY and path.parent.name else path.stem


# --- text files ------------------------------------------------------------------------


def _read_table(path: Path) -> _Table:
    if (plain := read_plain(path)) is not None:
        header = None if plain.comment is None else _header_names(plain.comment)
        return _Table([], plain.numbers, header, commas=False, values=plain.values)
    return _read_lines(path)


def _lines(path: Path) -> tuple[list[list[str]], list[int]]:
    """The rows and line numbers of a file ``_read_table`` read as plain values."""
    table = _read_lines(path)
    return table.rows, table.numbers


def _read_lines(path: Path) -> _Table:
    text = read_table(path, error=TrajectoryError, what=' the trajectory')
    if not text.rows:
        msg = f'{path}: no poses (an empty trajectory: did tracking never start?)'
        raise TrajectoryError(msg)
    header = None if text.comment is None else _header_names(text.comment)
    rows, numbers = text.rows, text.numbers
    if header is None and not _numeric(rows[0]):
        # pandas and most CSV writers put the column names on a line without '#'
        line = path.read_text(encoding='utf-8-sig').splitlines()[numbers[0] - 1]
        header, rows, numbers = _header_names(line.strip()), rows[1:], numbers[1:]
        if not rows:
            msg = f'{path}: no poses, only the header line'
            raise TrajectoryError(msg)
    return _Table(rows=rows, numbers=numbers, header=header, commas=text.commas)


def _numeric(fields: list[str]) -> bool:
    try:
        [float(f) for f in fields]
    except ValueError:
        return False
    return True


def _header_names(comment: str) -> list[str]:
    if ',' in comment:
        return [f.strip() for f in comment.split(',')]
    names: list[str] = []
    for token in comment.split():
        if names and _UNIT.fullmatch(token):
            names[-1] += f' {token}'  # 'timestamp [ns]' spelt with spaces
        else:
            names.append(token)
    return names


def _numbers(path: Path, table: _Table, columns: int | None) -> Array:
    if table.values is not None:
        if columns is not None and table.width != columns:
            msg = f'{path}:{table.numbers[0]}: expected {columns} columns, got {table.width}'
            raise TrajectoryError(msg)
        return table.values
    if columns is not None:
        for fields, number in zip(table.rows, table.numbers, strict=True):
            if len(fields) != columns:
                msg = f'{path}:{number}: expected {columns} columns, got {len(fields)}'
                raise TrajectoryError(msg)
    width = len(table.rows[0])
    for fields, number in zip(table.rows, table.numbers, strict=True):
        if len(fields) != width:
            msg = f'{path}:{number}: {len(fields)} columns where the first line has {width}'
            raise TrajectoryError(msg)
    return table_values(path, table.rows, table.numbers)


@dataclass(frozen=True)
class _Columns:
    """Where a header puts the stamp, position and quaternion (x, y, z, w)."""

    stamp: int
    xyz: tuple[int, int, int]
    quat_xyzw: tuple[int, int, int, int]
    unit_ns: bool | None


def _header_columns(header: list[str] | None) -> _Columns | None:
    """The columns a header names, or None when it does not name all eight."""
    if not header:
        return None
    stamp: int | None = None
    unit_ns: bool | None = None
    pos: dict[str, int] = {}
    quat: dict[str, int] = {}
    for i, raw in enumerate(header):
        unit = _UNIT.search(raw)
        name = _UNIT.sub('', raw).strip().lower().lstrip('#').strip()
        if not name:
            continue
        if stamp is None and (name in _STAMP_NAMES or name.startswith('timestamp')):
            stamp = i
            if unit is not None:
                unit_ns = unit.group(1).strip().lower() == 'ns'
            elif name.endswith('_ns'):
                unit_ns = True
            continue
        axis = name[-1]
        if name[0] == 'q' and axis in 'wxyz':
            quat.setdefault(axis, i)
        elif (name[0] in 'pt' or name in {'x', 'y', 'z'}) and axis in 'xyz':
            pos.setdefault(axis, i)
    if stamp is None or len(pos) < 3 or len(quat) < 4:
        return None
    return _Columns(
        stamp=stamp,
        xyz=(pos['x'], pos['y'], pos['z']),
        quat_xyzw=(quat['x'], quat['y'], quat['z'], quat['w']),
        unit_ns=unit_ns,
    )


def read_tum(
    path: Path,
    *,
    stamp_scale: float | None = None,
    name: str | None = None,
    flag: str = '--stamp-scale',
) -> Trajectory:
    """Read a TUM trajectory file strictly.

    Args:
        path: ``timestamp tx ty tz qx qy qz qw`` lines; ``#`` comments, blank lines, commas
            and tabs allowed (as the TUM tools).
        stamp_scale: Multiply the stamps by this (1e-9 for nanoseconds); None: seconds,
            or nanoseconds where the stamps are too large for seconds (with a warning).
        name: Its name in tables (default: the file name, or the run directory's name
            for ``CameraTrajectory.txt``).
        flag: The option that sets ``stamp_scale``, for messages.

    Raises:
        TrajectoryError: Unreadable or empty file, a line without eight numbers, NaN or
            infinite values, zero quaternions, or nanosecond stamps kept so by an
            explicit ``stamp_scale``; the message names the file (and line). Stamps out
            of order are sorted, a line repeating the previous one exactly (as ORB-SLAM3
            writes after a map reset) is skipped, a stamp repeated with another pose is
            kept (as evo keeps it): each with a warning.

    """
    path = Path(path)
    table = _read_table(path)
    return _tum(path, table, stamp_scale=stamp_scale, name=name, flag=flag)


def _tum(
    path: Path, table: _Table, *, stamp_scale: float | None, name: str | None, flag: str
) -> Trajectory:
    twelve = '; 12 numbers without a stamp are KITTI poses: pass --format kitti'
    if table.values is None:
        values = tum_values(path, table.rows, table.numbers, twelve=twelve)
    elif table.width == 8:
        values = finite_values(path, table.values, table.numbers)
    else:  # the line reader's rows say what is wrong with the line
        values = tum_values(path, *_lines(path), twelve=twelve)
    return _finish(
        path,
        values[:, 0],
        values[:, 1:4],
        values[:, 4:8],
        table.numbers,
        stamp_scale=stamp_scale,
        unit_ns=None,
        name=_default_name(path) if name is None else name,
        path=path,
        flag=flag,
    )


def _by_header(
    path: Path,
    table: _Table,
    columns: _Columns,
    *,
    stamp_scale: float | None,
    name: str | None,
    flag: str,
) -> Trajectory:
    values = _numbers(path, table, None)
    need = max(columns.stamp, *columns.xyz, *columns.quat_xyzw) + 1
    if values.shape[1] < need:
        msg = f'{path}: the header names {need} columns, the lines have {values.shape[1]}'
        raise TrajectoryError(msg)
    return _finish(
        path,
        values[:, columns.stamp],
        values[:, list(columns.xyz)],
        values[:, list(columns.quat_xyzw)],
        table.numbers,
        stamp_scale=stamp_scale,
        unit_ns=columns.unit_ns,
        name=_default_name(path) if name is None else name,
        path=path,
        flag=flag,
    )


def _euroc(
    path: Path, table: _Table, *, stamp_scale: float | None, name: str | None, flag: str
) -> Trajectory:
    """evo's EuRoC layout: stamp [ns], p xyz, q wxyz, then anything (velocities, biases)."""
    values = _numbers(path, table, None)
    if values.shape[1] < 8:
        msg = (
            f'{path}: EuRoC ground truth has at least 8 columns (timestamp [ns], p x y z, '
            f'q w x y z), this has {values.shape[1]}'
        )
        raise TrajectoryError(msg)
    return _finish(
        path,
        values[:, 0],
        values[:, 1:4],
        values[:, [5, 6, 7, 4]],
        table.numbers,
        stamp_scale=stamp_scale,
        unit_ns=True,
        name=_default_name(path) if name is None else name,
        path=path,
        flag=flag,
    )


def _kitti(
    path: Path,
    table: _Table,
    *,
    times: Path | None,
    stamp_scale: float | None,
    name: str | None,
    flag: str,
) -> Trajectory:
    values = _numbers(path, table, 12)
    mats = values.reshape(-1, 3, 4)
    rot = mats[:, :, :3]
    # A KITTI rotation is written to a few digits: take the nearest rotation matrix.
    u, _, vt = np.linalg.svd(rot)
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    from scipy.spatial.transform import Rotation  # 0.25 s: only where needed

    quat = Rotation.from_matrix(u @ vt).as_quat()
    label = _default_name(path) if name is None else name
    if times is None:
        traj = _finish(
            path,
            np.arange(len(values), dtype=np.float64),
            mats[:, :, 3],
            quat,
            table.numbers,
            stamp_scale=1.0,
            unit_ns=False,
            name=label,
            path=path,
            flag=flag,
        )
        return Trajectory(traj.stamps_s, traj.xyz, traj.quat_xyzw, label, path, indexed=True)
    stamps = read_times(times)
    if len(stamps) != len(values):
        msg = f'{times} has {len(stamps)} stamps but {path} has {len(values)} poses; one each'
        raise TrajectoryError(msg)
    return _finish(
        path,
        stamps,
        mats[:, :, 3],
        quat,
        table.numbers,
        stamp_scale=stamp_scale,
        unit_ns=None,
        name=label,
        path=path,
        flag=flag,
    )


def read_times(path: Path) -> Array:
    """One stamp per line (KITTI's ``times.txt``); ``#`` comments allowed.

    Raises:
        TrajectoryError: Unreadable, empty, or a line that is not one number.

    """
    table = _read_table(Path(path))
    if table.values is not None and table.width != 1:
        msg = f'{path}:{table.numbers[0]}: expected one stamp per line'
        raise TrajectoryError(msg)
    if any(len(r) != 1 for r in table.rows):
        bad = next(i for i, r in enumerate(table.rows) if len(r) != 1)
        msg = f'{path}:{table.numbers[bad]}: expected one stamp per line'
        raise TrajectoryError(msg)
    return _numbers(Path(path), table, 1)[:, 0]


def read_trajectory(
    path: Path | str,
    *,
    fmt: TrajectoryFormat = 'auto',
    stamp_scale: float | None = None,
    times: Path | None = None,
    name: str | None = None,
    flag: str = '--stamp-scale',
    format_flag: str = '--format',
) -> Trajectory:
    """A trajectory from a file of any format, or from a bag (``BAG:/topic``).

    Args:
        path: A trajectory file, or ``BAG:/topic`` / ``BAG:/tf:parent.child``.
        fmt: ``tum``, ``euroc`` (evo's layout, or the columns the header names),
            ``kitti`` (12 numbers per pose), or ``auto``: a header naming the columns is
            read by its names, eight space-separated numbers are TUM.
        stamp_scale: Multiply the stamps by this; None: detect nanoseconds per file.
        times: For KITTI: a file with one stamp per pose (else poses carry their index).
        name: Its name in tables.
        flag: The option that sets ``stamp_scale``, for messages.
        format_flag: The option that sets ``fmt``, for messages.

    Raises:
        TrajectoryError: Unreadable or malformed; a file whose layout cannot be known
            without guessing (names the flag that says it).

    """
    spec = str(path)
    if (bag := split_bag_spec(spec)) is not None:
        return read_bag_trajectory(bag[0], bag[1], name=name)
    path = Path(path)
    if path.suffix in _BAG_SUFFIXES or (path / 'metadata.yaml').is_file():
        msg = f'{path} is a bag: name the topic, {path}:/TOPIC ({_pose_topics(path)})'
        raise TrajectoryError(msg)
    if not path.is_file():
        msg = f'{path}: no such trajectory file'
        if ':' in spec:
            msg += '; a trajectory in a bag is BAG:/topic, with a bag that exists'
        raise TrajectoryError(msg)
    table = _read_table(path)
    if fmt != 'kitti' and table.header and table.header[0] == ROSTOPIC_TIME:
        return _rostopic(path, table.header, stamp_scale=stamp_scale, name=name, flag=flag)
    columns = _header_columns(table.header)
    layout = fmt if fmt != 'auto' else _detect(path, table, columns, format_flag)
    if layout == 'kitti':
        return _kitti(path, table, times=times, stamp_scale=stamp_scale, name=name, flag=flag)
    if layout == 'tum' or (layout == 'euroc' and columns is None):
        reader = _tum if layout == 'tum' else _euroc
        return reader(path, table, stamp_scale=stamp_scale, name=name, flag=flag)
    assert columns is not None  # _detect and the line above say so
    return _by_header(path, table, columns, stamp_scale=stamp_scale, name=name, flag=flag)


def _rostopic_columns(path: Path, header: list[str]) -> tuple[int, list[int]]:
    """Where a ``rostopic echo -p`` header puts the stamp and x y z qx qy qz qw."""
    where = {name: i for i, name in reversed(list(enumerate(header)))}  # the first of a name
    for position, orientation in _ROSTOPIC_POSE:
        xyz = [n for n in header if n.endswith(f'.{position}.x')][:1]
        quat = [n for n in header if n.endswith(f'.{orientation}.x')][:1]
        if xyz and quat:
            names = [xyz[0][:-1] + a for a in 'xyz'] + [quat[0][:-1] + a for a in 'xyzw']
            if all(n in where for n in names):
                # The message's own stamp; rostopic's receive time only where it has none.
                stamp = next((n for n in header if n.endswith('.header.stamp')), ROSTOPIC_TIME)
                return where[stamp], [where[n] for n in names]
    msg = (
        f'{path}: a rostopic echo -p CSV without a pose (no field...position.x/y/z with '
        '.orientation.x/y/z/w, nor .translation with .rotation): export a PoseStamped, '
        'Odometry or TransformStamped topic, or convert it to TUM (timestamp tx ty tz qx qy '
        'qz qw)'
    )
    raise TrajectoryError(msg)


def _rostopic(
    path: Path, header: list[str], *, stamp_scale: float | None, name: str | None, flag: str
) -> Trajectory:
    """A ``rostopic echo -p`` CSV of a pose topic: the message stamps (ns) and poses."""
    stamp, pose = _rostopic_columns(path, header)
    text = path.read_text(encoding='utf-8-sig')  # read_table read it just before
    values: list[list[float]] = []
    numbers: list[int] = []
    # csv, not read_table's split: an empty field (a frame_id '') is a column too.
    seen_header = False
    for number, fields in enumerate(csv.reader(text.splitlines()), start=1):
        if not seen_header or not ''.join(fields).strip() or fields[0].startswith('#'):
            seen_header = seen_header or fields[:1] == [ROSTOPIC_TIME]
            continue
        if len(fields) != len(header):
            msg = f'{path}:{number}: {len(fields)} fields where the header names {len(header)}'
            raise TrajectoryError(msg)
        row = []
        for i in (stamp, *pose):
            try:
                row.append(float(fields[i]))
            except ValueError:
                msg = f'{path}:{number}: {header[i]} is not a number ({fields[i]!r})'
                raise TrajectoryError(msg) from None
        values.append(row)
        numbers.append(number)
    if not values:
        msg = f'{path}: no poses, only the header line'
        raise TrajectoryError(msg)
    array = np.array(values)
    return _finish(
        path,
        array[:, 0],
        array[:, 1:4],
        array[:, 4:8],
        numbers,
        stamp_scale=stamp_scale,
        unit_ns=True,  # rostopic writes ROS times as integer nanoseconds
        name=_default_name(path) if name is None else name,
        path=path,
        flag=flag,
    )


def _detect(
    path: Path, table: _Table, columns: _Columns | None, format_flag: str
) -> TrajectoryFormat:
    """The layout of a file read with ``auto``: by its header, else TUM, else refused."""
    if columns is not None:
        return 'euroc'  # read by the header's names, whatever their order
    ncols = table.width
    if ncols == 12:
        msg = (
            f'{path}: 12 numbers per line and no stamps: KITTI poses? pass {format_flag} kitti '
            '(--format kitti for both files), with --times FILE for their stamps or poses '
            'matched by index'
        )
        raise UnknownLayoutError(msg)
    if table.commas and ncols >= 8:
        msg = (
            f'{path}: {ncols} comma-separated columns and no header naming them: the '
            'quaternion order (TUM: qx qy qz qw last; EuRoC: qw qx qy qz) cannot be known; '
            f'pass {format_flag} tum or {format_flag} euroc, or add the header line'
        )
        raise UnknownLayoutError(msg)
    return 'tum'


# --- bags ------------------------------------------------------------------------------


def split_bag_spec(spec: str) -> tuple[Path, str] | None:
    """``(bag, topic)`` for ``BAG:/topic`` where BAG exists; None for anything else.

    The first colon after an existing bag path splits; a topic may hold colons itself
    (``/tf:map.base_link``). A file whose own name holds the colon is a file.
    """
    if Path(spec).exists():
        return None
    for i, ch in enumerate(spec):
        if ch == ':' and i > 0 and Path(spec[:i]).exists() and spec[i + 1 :]:
            return Path(spec[:i]), spec[i + 1 :]
    return None


def read_bag_trajectory(bag_path: Path, topic: str, *, name: str | None = None) -> Trajectory:
    """A pose topic, or a ``/tf`` chain, of a bag, as ``evo_ape bag`` reads it.

    Message topics (``PoseStamped``, ``PoseWithCovarianceStamped``, ``Odometry``,
    ``TransformStamped``, ``PointStamped`` with identity rotation) give one pose per
    message at its header stamp. ``/tf:parent.child`` composes the ``/tf`` (and
    ``/tf_static``) chain from ``parent`` to ``child``, sampled as evo's TF cache does:
    every 1/``TF_LOOKUP_HZ`` s from the first ``/tf`` stamp to the last time every
    moving link of the chain is known, interpolated as tf2 does (linear, slerp).

    Raises:
        TrajectoryError: A damaged bag, an unknown topic or frame, a message type without a
            pose, or no message.

    """
    from thermbench.io.bags import open_bag
    from thermbench.io.messages import POSE_TYPES

    label = name or f'{Path(bag_path).name}:{topic}'
    where = f'{bag_path}:{topic}'
    _, _, chain = topic.partition(':')
    with open_bag(Path(bag_path)) as bag:
        topics = bag.topics
        if chain:
            tf_chain = TfChain(topics, topic, where=where, label=label)
            for tf_topic, _, message in bag.messages(tf_chain.topics):
                tf_chain.add(tf_topic, message)
            return tf_chain.trajectory()
        info = topics.get(topic)
        if info is None:
            msg = f'{bag_path} has no topic {topic}; {_pose_topics(bag_path)}'
            raise TrajectoryError(msg)
        if info.msgtype not in (*POSE_TYPES, _POINT):
            msg = (
                f'{where}: a {info.msgtype} topic carries no pose; give a PoseStamped, '
                'Odometry or TransformStamped topic, or /tf:parent.child'
            )
            raise TrajectoryError(msg)
        stamps: list[float] = []
        xyz: list[tuple[float, float, float]] = []
        quat: list[tuple[float, float, float, float]] = []
        for _, _, msg_ in bag.messages([topic]):
            t = msg_.header.stamp  # type: ignore[attr-defined]
            stamps.append(t.sec + t.nanosec * 1e-9)  # evo's arithmetic, for equal stamps
            p, q = _pose_of(msg_, info.msgtype)
            xyz.append(p)
            quat.append(q)
    if not stamps:
        msg = f'{where}: no messages'
        raise TrajectoryError(msg)
    return _finish(
        where,
        np.asarray(stamps, dtype=np.float64),
        np.asarray(xyz, dtype=np.float64),
        np.asarray(quat, dtype=np.float64),
        None,
        stamp_scale=1.0,
        unit_ns=False,
        name=label,
        path=None,
        flag='--stamp-scale',
    )


def _pose_topics(bag_path: Path) -> str:
    """``its pose topics: ...`` for messages that send the user back to a bag."""
    from thermbench.io.bags import open_bag
    from thermbench.io.messages import POSE_TYPES, TF_MESSAGE

    with open_bag(Path(bag_path)) as bag:
        topics = bag.topics
    poses = [t for t, i in topics.items() if i.msgtype in (*POSE_TYPES, _POINT)]
    poses += [f'{t}:PARENT.CHILD' for t, i in topics.items() if i.msgtype == TF_MESSAGE]
    return f'its pose topics: {", ".join(poses) or "none"}'


def _pose_of(
    msg: object, msgtype: str
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    from thermbench.io.messages import TRANSFORM_STAMPED

    m: object = msg
    if msgtype == TRANSFORM_STAMPED:
        tr = m.transform  # type: ignore[attr-defined]
        t, r = tr.translation, tr.rotation
        return (t.x, t.y, t.z), (r.x, r.y, r.z, r.w)
    if msgtype == _POINT:
        p = m.point  # type: ignore[attr-defined]
        return (p.x, p.y, p.z), (0.0, 0.0, 0.0, 1.0)
    pose = m.pose  # type: ignore[attr-defined]
    while not hasattr(pose, 'position'):  # Odometry, PoseWithCovarianceStamped
        pose = pose.pose
    p, q = pose.position, pose.orientation
    return (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)


@dataclass
class _Link:
    """One tf edge: ``T_parent_child`` over time (static: one sample, any time)."""

    parent: str
    stamps_ns: list[int]
    xyz: list[tuple[float, float, float]]
    quat: list[tuple[float, float, float, float]]
    static: bool


def tf_chain_trajectory(bag: object, spec: str, *, every_message: bool = False) -> Trajectory:
    """The ``TOPIC:PARENT.CHILD`` chain of an open ``thermbench.io.bags.Bag``.

    Args:
        bag: The open bag.
        spec: ``/tf:PARENT.CHILD``: ``T_parent_child`` from the tf topic and ``/tf_static``.
        every_message: Sample at the stamps of the chain's moving transforms (every mocap
            pose, for ground truth) instead of evo's ``TF_LOOKUP_HZ`` grid.

    Raises:
        TrajectoryError: No such tf topic or frame, or no moving transform in the chain.

    """
    where = f'{bag.path}:{spec}'  # type: ignore[attr-defined]
    chain = TfChain(bag.topics, spec, where=where, every_message=every_message)  # type: ignore[attr-defined]
    for topic, _, message in bag.messages(chain.topics):  # type: ignore[attr-defined]
        chain.add(topic, message)
    return chain.trajectory()


class TfChain:
    """A ``TOPIC:PARENT.CHILD`` tf chain, collected message by message from a bag's pass.

    Hand it every message of ``topics`` (the tf topic and ``/tf_static`` when the bag has
    one) in the bag's order (``add``), then take the chain (``trajectory``): a reader that
    passes over the bag for other topics anyway (a conversion) collects the chain in the
    same pass. ``tf_chain_trajectory`` is the pass of its own.

    Args:
        topics: The bag's topics (``Bag.topics``: name -> info with ``msgtype``).
        spec: ``/tf:PARENT.CHILD``.
        where: Names the chain in messages (``bag:spec``).
        label: The trajectory's name (``spec`` by default).
        every_message: Sample at the stamps of the chain's moving transforms instead of
            evo's ``TF_LOOKUP_HZ`` grid.

    Raises:
        TrajectoryError: ``spec`` is not ``TOPIC:PARENT.CHILD``, or the bag has no such tf
            topic.

    """

    def __init__(
        self,
        topics: dict[str, Any],
        spec: str,
        *,
        where: str,
        label: str | None = None,
        every_message: bool = False,
    ) -> None:
        from thermbench.io.messages import TF_MESSAGE

        tf_topic, _, chain = spec.partition(':')
        self.parent, _, self.child = chain.partition('.')
        self.where, self.label, self.tf_topic = where, label or spec, tf_topic
        self.every_message = every_message
        if not self.parent or not self.child:
            msg = f'{where}: a tf trajectory is /tf:PARENT.CHILD (e.g. /tf:map.base_link)'
            raise TrajectoryError(msg)
        if tf_topic not in topics or topics[tf_topic].msgtype != TF_MESSAGE:
            tf = ', '.join(t for t, i in topics.items() if i.msgtype == TF_MESSAGE) or 'none'
            msg = f'{where}: the bag has no tf topic {tf_topic}; its tf topics: {tf}'
            raise TrajectoryError(msg)
        #: The topics ``add`` takes, in the bag's order.
        self.topics = [tf_topic] + (['/tf_static'] if '/tf_static' in topics else [])
        self._links: dict[str, _Link] = {}
        self._first_ns: int | None = None

    def add(self, topic: str, message: Any) -> None:
        """One message of ``topics``, in the bag's order."""
        static = topic == '/tf_static'
        links = self._links
        for tf in message.transforms:
            stamp = int(tf.header.stamp.sec) * 1_000_000_000 + int(tf.header.stamp.nanosec)
            if not static and self._first_ns is None:
                self._first_ns = stamp
            key = tf.child_frame_id.lstrip('/')
            t, r = tf.transform.translation, tf.transform.rotation
            link = links.get(key)
            if link is None or static:
                link = links[key] = _Link(tf.header.frame_id.lstrip('/'), [], [], [], static)
            link.stamps_ns.append(stamp)
            link.xyz.append((t.x, t.y, t.z))
            link.quat.append((r.x, r.y, r.z, r.w))

    def linked(self) -> bool:
        """Whether the messages so far link PARENT to CHILD with a moving transform."""
        try:
            path_up = _tf_path(self._links, self.parent.lstrip('/'), self.child.lstrip('/'), '')
        except TrajectoryError:
            return False
        return any(not self._links[c].static for c, _ in path_up)

    def trajectory(self) -> Trajectory:
        """``T_parent_child`` over time, from the messages added.

        Raises:
            TrajectoryError: No such frame, or no moving transform in the chain.

        """
        links, where, parent, child = self._links, self.where, self.parent, self.child
        path_up = _tf_path(links, parent.lstrip('/'), child.lstrip('/'), where)
        moving = [links[c] for c, _ in path_up if not links[c].static]
        if self._first_ns is None or not moving:
            msg = f'{where}: no moving transform between {parent} and {child} on {self.tf_topic}'
            raise TrajectoryError(msg)
        grid = self._grid(moving, self._first_ns)
        total = np.tile(np.eye(4), (len(grid), 1, 1))
        for frame, sign in path_up:
            link = links[frame]
            if link.static:
                one = _matrix(np.asarray(link.xyz[-1:]), np.asarray(link.quat[-1:]))
                mats = np.repeat(one, len(grid), axis=0)
            else:
                idx = np.argsort(np.asarray(link.stamps_ns), kind='stable')
                mats = _interpolate(
                    np.asarray(link.stamps_ns, dtype=np.int64)[idx],
                    np.asarray(link.xyz, dtype=np.float64)[idx],
                    np.asarray(link.quat, dtype=np.float64)[idx],
                    grid,
                )
            total = total @ (mats if sign > 0 else np.linalg.inv(mats))
        from scipy.spatial.transform import Rotation  # 0.25 s: only where needed

        rot = Rotation.from_matrix(total[:, :3, :3])
        return _finish(
            where,
            # evo's arithmetic (sec + nanosec * 1e-9), for equal stamps
            (grid // 1_000_000_000).astype(np.float64) + (grid % 1_000_000_000) * 1e-9,
            total[:, :3, 3],
            rot.as_quat(),
            None,
            stamp_scale=1.0,
            unit_ns=False,
            name=self.label,
            path=None,
            flag='--stamp-scale',
        )

    def _grid(self, moving: list[_Link], first_ns: int) -> npt.NDArray[np.int64]:
        """The lookup times: every moving stamp, or evo's grid, where every link is known."""
        latest = min(max(link.stamps_ns) for link in moving)
        earliest = max(min(link.stamps_ns) for link in moving)
        if self.every_message:
            grid = np.unique(np.concatenate([np.asarray(link.stamps_ns) for link in moving]))
            grid = grid[(grid >= earliest) & (grid <= latest)].astype(np.int64)
        else:
            step = 1_000_000_000 // TF_LOOKUP_HZ
            grid = np.arange(first_ns, latest + 1, step, dtype=np.int64)
            grid = grid[grid >= earliest]  # tf2 cannot extrapolate back: evo skips those times
        if not len(grid):
            msg = (
                f'{self.where}: the chain {self.parent} -> {self.child} is never known at a '
                'lookup time'
            )
            raise TrajectoryError(msg)
        return grid


def _tf_path(links: dict[str, _Link], parent: str, child: str, where: str) -> list[tuple[str, int]]:
    """The links from ``parent`` down to ``child``: (child frame of the link, +1 or -1).

    +1 multiplies ``T_link.parent_link.child``, -1 its inverse (walking up).
    """

    def up(frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in links and links[chain[-1]].parent not in chain:
            chain.append(links[chain[-1]].parent)
        return chain

    from_parent, from_child = up(parent), up(child)
    common = next((f for f in from_child if f in from_parent), None)
    if common is None:
        frames = sorted(set(links) | {link.parent for link in links.values()})
        msg = (
            f'{where}: no tf chain from {parent} to {child}; frames: {", ".join(frames) or "none"}'
        )
        raise TrajectoryError(msg)
    # T_parent_child = inv(T_common_parent) @ T_common_child
    ups = [(f, -1) for f in from_parent[: from_parent.index(common)]]
    downs = [(f, 1) for f in reversed(from_child[: from_child.index(common)])]
    return ups + downs


def _matrix(xyz: Array, quat_xyzw: Array) -> Array:
    out = np.tile(np.eye(4), (len(xyz), 1, 1))
    from scipy.spatial.transform import Rotation  # 0.25 s: only where needed

    out[:, :3, :3] = Rotation.from_quat(quat_xyzw).as_matrix()
    out[:, :3, 3] = xyz
    return out


def _interpolate(
    stamps_ns: npt.NDArray[np.int64], xyz: Array, quat: Array, at_ns: npt.NDArray[np.int64]
) -> Array:
    """tf2's lookup at ``at_ns``: the sample itself, or lerp and slerp between neighbours."""
    # tf2 keeps one transform per stamp (a later one replaces it).
    last = np.r_[np.diff(stamps_ns) != 0, True]
    stamps_ns, xyz, quat = stamps_ns[last], xyz[last], quat[last]
    if len(stamps_ns) == 1:
        return np.repeat(_matrix(xyz, quat), len(at_ns), axis=0)
    t = stamps_ns.astype(np.float64)
    at = at_ns.astype(np.float64)
    out = np.tile(np.eye(4), (len(at), 1, 1))
    from scipy.spatial.transform import Rotation, Slerp  # 0.25 s: only here

    out[:, :3, :3] = Slerp(t, Rotation.from_quat(quat))(at).as_matrix()
    out[:, :3, 3] = np.stack([np.interp(at, t, xyz[:, k]) for k in range(3)], axis=1)
    return out
