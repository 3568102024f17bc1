"""A stage's options as one dataclass: flags, pipeline keys and checks come from its fields.

Each field of an options dataclass carries ``meta(...)`` metadata (help text, flag name,
pipeline key, metavar, a rule), and its type gives the rest: a ``Literal`` is the choices,
``bool`` a switch, ``list`` a repeatable flag, ``X | None`` an optional value. There is one
per stage: ``ConvertOptions`` (here), ``slam.options.SlamOptions`` and
``evaluation.choices.EvaluateOptions``. From each, ``cli/flags.py`` builds the command's
flags, ``schema`` the pipeline table (``pipeline.SCHEMA``), ``from_table`` the options of
a table, ``check_fields`` the per-value checks (in the flags' or the keys' words) and
``markdown_table`` the table of keys in ``docs/pipelines.md``: a new option is one field.

``ConvertOptions`` lives here, not in ``convert.py``, because the CLI reads it to register
its flags and ``convert.py`` imports numpy, OpenCV, rosbags and scipy: ``--help`` must not
pay for them. This module imports nothing beyond the standard library and ``errors``; it
knows no stage but convert, and checks no rule that spans two fields (the stages do).
"""

from __future__ import annotations

import inspect
import json
import math
import re
import types
import typing
from dataclasses import MISSING, Field, dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin

from thermbench.errors import InputError

if typing.TYPE_CHECKING:
    from collections.abc import Callable

DepthSource = Literal['sensor', 'model', 'none']
ImageSource = Literal['thermal', 'rgb']
Stamp = Literal['header', 'bag']
Provider = Literal['cpu', 'cuda', 'auto']
T = TypeVar('T')
#: ``Option.table_default`` when the key's default is the field's.
FIELD_DEFAULT: Any = type('FieldDefault', (), {'__repr__': lambda _: 'FIELD_DEFAULT'})()


@dataclass(frozen=True)
class Option:
    """What a field shows and requires beyond its type and default.

    Attributes:
        help: The flag's help text (argparse's ``%(default)s`` and friends expand).
        flag: The CLI flag; None: ``--`` and the field's name with dashes.
        key: The pipeline key; None: the field's name.
        metavar: The flag's metavar; None: argparse's own.
        rule: ``(test, words)``: a value (not None) the test refuses is one error,
            ``FLAG words, got VALUE`` (or ``KEY words, got VALUE``).
        table_default: The pipeline key's default where it differs from the field's (the
            command's and the library's); FIELD_DEFAULT: the field's.

    """

    help: str | None = None
    flag: str | None = None
    key: str | None = None
    metavar: str | None = None
    rule: tuple[Callable[[Any], bool], str] | None = None
    table_default: Any = FIELD_DEFAULT


def meta(**option: Any) -> dict[str, Option]:
    """A field's metadata: ``field(default=..., metadata=meta(help=...))``."""
    return {'option': Option(**option)}


@dataclass(frozen=True)
class Spec:
    """One field, resolved: everything a flag, a pipeline key and a check need."""

    name: str
    flag: str
    key: str
    kind: type  # str, int, float, bool, Path or list: the value's type without None
    choices: tuple[str, ...] | None
    default: Any
    table_default: Any
    option: Option


def specs(cls: type) -> list[Spec]:
    """Every field of an options dataclass, in field order."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in fields(cls):
        meta: Option = f.metadata.get('option', Option())
        kind, choices = _kind(hints[f.name])
        default = _default(f)
        out.append(
            Spec(
                name=f.name,
                flag=meta.flag or '--' + f.name.replace('_', '-'),
                key=meta.key or f.name,
                kind=kind,
                choices=choices,
                default=default,
                table_default=default
                if meta.table_default is FIELD_DEFAULT
                else meta.table_default,
                option=meta,
            )
        )
    return out


def schema(cls: type) -> dict[str, tuple[type, ...]]:
    """The pipeline table of an options dataclass: key -> accepted TOML value types."""
    toml: dict[type, tuple[type, ...]] = {float: (int, float), Path: (str,)}
    return {s.key: toml.get(s.kind, (s.kind,)) for s in specs(cls)}


def from_table(cls: type[T], table: dict[str, Any]) -> T:
    """``cls`` from a pipeline table already checked against ``schema(cls)``.

    Keys are mapped to fields, paths become ``Path`` and numbers ``float`` where the field
    is a float; an absent key takes the key's default (``Option.table_default``, else the
    field's).
    """
    convert: dict[type, Callable[[Any], Any]] = {Path: Path, float: float, list: list}
    return cls(
        **{
            s.name: convert.get(s.kind, _same)(table[s.key]) if s.key in table else s.table_default
            for s in specs(cls)
            if s.key in table or s.table_default is not s.default
        }
    )


def _same(value: Any) -> Any:
    return value


def arguments(options: object) -> dict[str, Any]:
    """Field name -> value, in field order: the keyword arguments the options stand for."""
    return {f.name: getattr(options, f.name) for f in fields(options)}  # type: ignore[arg-type]


def check_fields(options: object, *, words: Literal['flag', 'key'] = 'flag') -> None:
    """Refuse a value outside its field's choices or against its rule.

    Args:
        options: An options dataclass.
        words: Name a field by its flag (``--every 0: ...``, ``--depth 'x': choose a, b or
            c``: the command's words) or by its pipeline key (``every must be ...``,
            ``depth 'x': one of a, b, c``: a table's).

    Raises:
        InputError: The first field (in field order) whose value is refused.

    """
    for s in specs(type(options)):
        value = getattr(options, s.name)
        name = s.flag if words == 'flag' else s.key
        if value is None:
            continue
        if s.choices is not None and value not in s.choices:
            *head, last = s.choices
            listed = (
                f'choose {", ".join(head)} or {last}'
                if words == 'flag'
                else f'one of {", ".join(s.choices)}'
            )
            msg = f'{name} {value!r}: {listed}'
            raise InputError(msg)
        if s.option.rule is not None and not s.option.rule[0](value):
            msg = f'{name} {s.option.rule[1]}, got {value}'
            raise InputError(msg)


#: How ``docs/pipelines.md`` names a key's TOML types (``schema``'s values).
_TYPE_WORDS = {
    (str,): 'string',
    (int,): 'integer',
    (int, float): 'integer or float',
    (bool,): 'boolean',
    (list,): 'list of strings',
}


def markdown_table(cls: type) -> str:
    """The Markdown table of a stage's pipeline keys: key, type, default, meaning.

    The meaning is the field's entry under ``Attributes:`` in the class docstring (its
    help text where it has none), with its rule; None, which a table cannot hold, is
    said ``unset`` (a key left out), other defaults are TOML.
    """
    meanings = attribute_docs(cls)
    lines = ['| key | type | default | meaning |', '|---|---|---|---|']
    for s, toml in zip(specs(cls), schema(cls).values(), strict=True):
        kind = _TYPE_WORDS[toml] + (' (path)' if s.kind is Path else '')
        if s.choices is not None:
            kind += ': ' + ', '.join(f'`{c}`' for c in s.choices)
        default = 'unset' if s.table_default is None else f'`{json.dumps(s.table_default)}`'
        meaning = meanings.get(s.name) or (s.option.help or '').replace('%(default)s', '')
        if s.option.rule is not None:
            words = s.option.rule[1]
            meaning += f' {words[0].upper()}{words[1:]}.'
        meaning = meaning.replace('|', r'\|')  # a bar would end the cell
        lines.append(f'| `{s.key}` | {kind} | {default} | {meaning} |')
    return '\n'.join(lines) + '\n'


def attribute_docs(cls: type) -> dict[str, str]:
    """Field name -> its ``Attributes:`` entry in ``cls``'s docstring, as one Markdown line.

    ``None`` is said ``unset``: in a pipeline table, the key left out.
    """
    out: dict[str, str] = {}
    inside, name = False, None
    for line in (inspect.getdoc(cls) or '').splitlines():
        if line.strip() == 'Attributes:':
            inside = True
        elif inside and (entry := re.fullmatch(r' {4}(\w+): (.*)', line)):
            name = entry.group(1)
            out[name] = entry.group(2)
        elif inside and name and line.startswith(' ' * 8):
            out[name] += ' ' + line.strip()
        elif inside and line.strip():
            break  # the next section
    return {
        k: re.sub(r'\bNone\b', 'unset', re.sub(r'``([^`]+)``', r'`\1`', v)) for k, v in out.items()
    }


_GENERATED = re.compile(
    r'(<!-- generated from the (\w+) options: .*? -->\n)(.*?)(<!-- end of the generated table -->)',
    flags=re.S,
)


def fill_tables(text: str, tables: dict[str, type]) -> str:
    """``text`` with each generated key table (between its two markers) made afresh.

    A table starts after ``<!-- generated from the NAME options: ... -->`` and ends at
    ``<!-- end of the generated table -->``; ``tables`` maps NAME to its dataclass.

    Raises:
        KeyError: A marker names a table ``tables`` does not have.

    """
    return _GENERATED.sub(lambda m: m[1] + markdown_table(tables[m[2]]) + m[4], text)


def _kind(hint: Any) -> tuple[type, tuple[str, ...] | None]:
    if get_origin(hint) in (Union, types.UnionType):
        (hint,) = [a for a in get_args(hint) if a is not type(None)]
    if get_origin(hint) is Literal:
        return str, tuple(get_args(hint))
    if get_origin(hint) is list:
        return list, None
    return hint, None


def _default(f: Field[Any]) -> Any:
    if f.default_factory is not MISSING:
        return f.default_factory()
    if f.default is MISSING:
        msg = f'option {f.name} has no default'
        raise TypeError(msg)
    return f.default


def _positive(value: float) -> bool:
    return value > 0  # False for NaN


def _at_least_one(value: int) -> bool:
    return value >= 1


def _finite(value: float) -> bool:
    return math.isfinite(value)


def _finite_positive(value: float) -> bool:
    return math.isfinite(value) and value > 0


#: Rules the stages share (``meta(rule=...)``).
ONE_OR_MORE = (_at_least_one, 'must be 1 or more')
POSITIVE = (_finite_positive, 'must be positive')  # and finite
FINITE = (_finite, 'must be finite')
POSITIVE_SECONDS = (_finite_positive, 'must be a positive number of seconds')
#: A time limit: above 0, and ``inf`` for none.
LIMIT_SECONDS = (_positive, 'must be more than 0 seconds (inf: no limit)')


def _not_negative(value: float) -> bool:
    return value >= 0  # False for NaN


_FROM_START = (_not_negative, 'must be seconds from the bag start (0 or more)')
_SECONDS = (_positive, 'must be a positive number of seconds')


def parse_crop(text: str) -> tuple[int, int, int, int]:
    """``--crop TOP,BOTTOM,LEFT,RIGHT``: the pixels cut from each side of the thermal image.

    Raises:
        InputError: Not four whole numbers, 0 or more.

    """
    parts = [p.strip() for p in text.split(',')]
    if len(parts) != 4 or not all(p.isdecimal() for p in parts):
        msg = f'--crop {_CROP_RULE}, got {text}'
        raise InputError(msg)
    top, bottom, left, right = (int(p) for p in parts)
    return top, bottom, left, right


def _is_crop(text: object) -> bool:
    if not isinstance(text, str):
        return False
    try:
        parse_crop(text)
    except InputError:
        return False
    return True


_CROP_RULE = 'must be TOP,BOTTOM,LEFT,RIGHT: four pixel counts, 0 or more (e.g. 2,0,0,0)'

#: ``thermal.refine.DEFAULT_REFINE`` (io sits below thermal; tests/test_stage_schema pins it).
DEFAULT_REFINE = 'temporal'


@dataclass(frozen=True)
class ConvertOptions:
    """How to convert a bag: ``thermbench convert bag``'s flags and ``[convert]``'s keys.

    Each field is the flag of the same name with dashes (``--start`` for ``start_s``,
    ``--model-reset-gap`` for ``model_reset_gap_s``) and the ``[convert]`` key of the
    same name.

    Attributes:
        image: The stream ORB-SLAM3 sees: ``thermal`` (refined to 8 bit) or ``rgb`` (the
            colour camera as recorded, for the RGB-D baseline the thermal run is compared
            with; depth, ground truth and settings then follow the colour camera).
        thermal_topic: Thermal image topic; None picks it automatically.
        rgb_topic: Colour image topic (``image = rgb``); None picks it automatically.
        depth_topic: Depth image topic; None picks it automatically.
        gt_topic: Ground-truth topic; None picks it (never an odometry topic), ``none``
            leaves it out, ``/tf:PARENT.CHILD`` reads a tf chain.
        gt_frame: The frame a PoseStamped ground truth (or ``gt_file``) describes; None
            takes the root of the tf_static tree the image camera hangs from (the body).
        stamp: ``header`` (the message's header stamp) or ``bag`` (receive time).
        start_s: Skip what comes before this many seconds from the bag's start.
        end_s: Stop this many seconds from the bag's start.
        every: Keep every N-th thermal frame.
        max_dt: Largest thermal-depth stamp difference of a pair (seconds).
        refine: Refiner chain (``thermbench.thermal.refine``), or ``model``: the refined
            output (T-RefNet) of ``refine_model``, else of ``model``; ``model+STEPS``
            applies classical 8-bit steps (``clahe``, ``gaussian``...) after it.
        colormap: Colour-map the refined image (e.g. ``inferno``); None keeps it gray.
        depth: ``sensor`` (re-projected RGB-D depth), ``model`` (predicted from thermal by
            ``model``; sensor depth, when the bag has it, goes to ``depth_gt/``) or ``none``.
        model: ONNX depth model: a file or a bundled model's name; None: the bundled default.
        refine_model: A separate model for ``refine = model`` (None: ``model``).
        model_provider: onnxruntime provider: ``cpu``, ``cuda`` or ``auto``.
        model_threads: onnxruntime threads (None: its default).
        model_reset_gap_s: A gap between frames longer than this resets the model's state.
        depth_factor: Depth PNG value per metre.
        intrinsics: The thermal camera's calibration file (overrides camera_info): ROS
            camera_calibration, OpenCV FileStorage or one-camera Kalibr camchain YAML.
        extrinsics: ``T_thermal_depth`` (YAML/JSON), overriding tf_static.
        gt_extrinsics: ``T_body_camera``, the image camera in the tracked body's frame (a
            file as ``extrinsics``, or ``identity``), overriding tf_static.
        gt_file: Ground truth from a TUM, EuRoC/ASL, ``rostopic echo -p`` or headed CSV
            file (the tracked body in the world) instead of a topic of the bag.
        gt_time_offset_s: Seconds added to the ground-truth stamps (any source).
        keep_raw: Also write the 16-bit raw frames (``thermal_raw/``).
        salvage: Read a truncated MCAP up to the break.
        workers: Threads that register and encode frames, each taking whole frames (its
            depth registered, its PNGs encoded); 0 runs everything in the calling thread.
        crop: ``TOP,BOTTOM,LEFT,RIGHT`` pixels cut from every thermal frame before
            anything else sees it (NUC detection, refinement, models, ``thermal_raw/``),
            e.g. a Boson's telemetry rows. Intrinsics of the cropped size are used as they
            are; intrinsics of the recorded size get their principal point moved by the
            crop. None (or ``0,0,0,0``): the frames as recorded.
        depth_intrinsics: The depth camera's calibration file (overrides camera_info).
        rgb_intrinsics: The colour camera's calibration file (``image = rgb``).
        kalibr: A Kalibr camchain giving every camera's intrinsics and the depth camera's
            pose in the image camera (instead of camera_info, tf_static and
            ``extrinsics``).
        kalibr_cameras: The camchain entries of the thermal, depth and colour cameras,
            comma-separated (None: cam0, cam1, cam2 as present; an empty name: not in
            the camchain).

    """

    image: ImageSource = field(
        default='thermal',
        metadata=meta(
            help='the stream ORB-SLAM3 sees: thermal, refined (default), or the colour camera '
            'as recorded (the RGB-D baseline; depth and ground truth follow that camera)',
        ),
    )
    thermal_topic: str | None = field(
        default=None,
        metadata=meta(
            metavar='TOPIC', help='thermal image topic (default: picked, see thermbench inspect)'
        ),
    )
    rgb_topic: str | None = field(
        default=None, metadata=meta(metavar='TOPIC', help='colour topic (with --image rgb)')
    )
    depth_topic: str | None = field(
        default=None,
        metadata=meta(
            metavar='TOPIC',
            help="depth image topic (default: picked, the colour camera's aligned depth first)",
        ),
    )
    gt_topic: str | None = field(
        default=None,
        metadata=meta(
            metavar='TOPIC',
            help="ground truth (odometry only when named); 'none' leaves it out; "
            '/tf:PARENT.CHILD reads the tf chain to the tracked frame CHILD',
        ),
    )
    gt_frame: str | None = field(
        default=None,
        metadata=meta(
            metavar='FRAME',
            help='the tf frame a PoseStamped ground truth (or --gt-file) tracks (default: '
            'the root of the tf_static tree above the image camera)',
        ),
    )
    stamp: Stamp = field(
        default='header', metadata=meta(help='header stamps (default) or bag receive times')
    )
    start_s: float | None = field(
        default=None,
        metadata=meta(
            flag='--start', metavar='S', help='seconds from the bag start', rule=_FROM_START
        ),
    )
    end_s: float | None = field(
        default=None,
        metadata=meta(
            flag='--end', metavar='S', help='seconds from the bag start', rule=_FROM_START
        ),
    )
    every: int = field(
        default=1,
        metadata=meta(
            metavar='N',
            help='keep every N-th thermal frame',
            rule=(_at_least_one, 'must be 1 or more'),
        ),
    )
    max_dt: float = field(
        default=0.02,
        metadata=meta(
            metavar='S',
            help='largest thermal-depth stamp difference (default %(default)s)',
            rule=_SECONDS,
        ),
    )
    refine: str = field(
        default=DEFAULT_REFINE,
        metadata=meta(
            metavar='METHOD[+METHOD]',
            help="refinement chain (default %(default)s), or model: the ONNX model's "
            'refined output (T-RefNet).',  # cli/convert.py appends the methods
        ),
    )
    colormap: str | None = field(
        default=None, metadata=meta(metavar='NAME', help='colour-map the refined image')
    )
    depth: DepthSource = field(
        default='sensor',
        metadata=meta(
            help='sensor: RGB-D depth re-projected into the thermal camera; model: predicted '
            'from thermal by an ONNX model (the sensor depth, if recorded, goes to depth_gt/)',
        ),
    )
    model: str | None = field(
        default=None,
        metadata=meta(
            metavar='FILE|NAME',
            help='the ONNX model for --depth model / --refine model: a file or a bundled '
            "model's name (default: the bundled default; see thermbench model list)",
        ),
    )
    refine_model: str | None = field(
        default=None,
        metadata=meta(
            metavar='FILE|NAME', help='a separate refinement-only model for --refine model'
        ),
    )
    model_provider: Provider = field(
        default='cpu',
        metadata=meta(
            help='onnxruntime provider (default %(default)s; auto takes CUDA when offered)'
        ),
    )
    model_threads: int | None = field(
        default=None, metadata=meta(metavar='N', help='onnxruntime threads (default: its own)')
    )
    model_reset_gap_s: float = field(
        default=0.5,
        metadata=meta(
            flag='--model-reset-gap',
            metavar='S',
            help='a gap between frames longer than this resets the recurrent state '
            '(default %(default)s)',
            rule=_SECONDS,
        ),
    )
    depth_factor: float = field(
        default=5000.0,
        metadata=meta(
            help='depth PNG value per metre (default %(default)g, as TUM)',
            rule=(_positive, 'must be positive'),
        ),
    )
    intrinsics: Path | None = field(
        default=None,
        metadata=meta(
            metavar='FILE',
            help='thermal camera calibration, instead of camera_info: ROS '
            'camera_calibration, OpenCV FileStorage or Kalibr camchain YAML',
        ),
    )
    extrinsics: Path | None = field(
        default=None,
        metadata=meta(
            metavar='FILE',
            help='T_thermal_depth (YAML/JSON translation + rotation), instead of tf_static',
        ),
    )
    gt_extrinsics: str | None = field(
        default=None,
        metadata=meta(
            metavar='FILE|identity',
            help='T_body_camera: the pose of the image camera (the thermal one; the colour one '
            'with --image rgb) in the frame of the body the ground truth tracks (YAML/JSON '
            'translation + rotation, or a 4x4 matrix), instead of tf_static; identity: the '
            'tracker tracks the camera itself',
        ),
    )
    gt_file: Path | None = field(
        default=None,
        metadata=meta(
            metavar='FILE',
            help='ground truth from a file instead of the bag: TUM, EuRoC/ASL CSV, rostopic '
            'echo -p CSV, or a CSV whose header names timestamp,x,y,z,qx,qy,qz,qw (the '
            'tracked body in the world)',
        ),
    )
    gt_time_offset_s: float = field(
        default=0.0,
        metadata=meta(
            flag='--gt-time-offset',
            metavar='S',
            help='seconds added to the ground-truth stamps, of --gt-file or a topic (a '
            "tracker's clock offset; default %(default)s)",
        ),
    )
    keep_raw: bool = field(
        default=False, metadata=meta(help='also write the 16-bit frames to thermal_raw/')
    )
    salvage: bool = field(
        default=False, metadata=meta(help='read a truncated MCAP up to the break')
    )
    workers: int = field(
        default=2,
        metadata=meta(
            help='threads registering and encoding frames, each taking whole frames '
            '(default %(default)s); 0: one thread does all the work'
        ),
    )
    crop: str | None = field(
        default=None,
        metadata=meta(
            metavar='TOP,BOTTOM,LEFT,RIGHT',
            help='pixels cut from each side of the thermal image before everything else '
            '(e.g. 2,0,0,0: two telemetry rows at the top); intrinsics of the recorded size '
            'get their principal point moved',
            rule=(_is_crop, _CROP_RULE),
        ),
    )
    depth_intrinsics: Path | None = field(
        default=None,
        metadata=meta(
            metavar='FILE',
            help='depth camera calibration, instead of camera_info (formats as --intrinsics)',
        ),
    )
    rgb_intrinsics: Path | None = field(
        default=None,
        metadata=meta(
            metavar='FILE',
            help='colour camera calibration for --image rgb, instead of camera_info '
            '(formats as --intrinsics)',
        ),
    )
    kalibr: Path | None = field(
        default=None,
        metadata=meta(
            metavar='FILE',
            help="a Kalibr camchain YAML: every camera's intrinsics and the depth camera's "
            'pose (T_cn_cnm1), instead of camera_info, tf_static and --extrinsics',
        ),
    )
    kalibr_cameras: str | None = field(
        default=None,
        metadata=meta(
            metavar='THERMAL[,DEPTH[,RGB]]',
            help='the --kalibr entries of the thermal, depth and colour cameras (default: '
            'cam0,cam1,cam2 as present; leave a name empty for a camera not in it)',
        ),
    )
