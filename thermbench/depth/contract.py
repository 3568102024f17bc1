"""The ONNX model contract: what a depth (or refinement) model file must expose, checked.

The contract (docs/model-contract.md), which ``check_model`` reads off a file and
``thermbench.depth.runner.DepthModel`` relies on:

- one input ``thermal``, float32 ``[1, 1, H, W]``, normalised as the metadata key
  ``thermbench.input`` says (``minmax``, the default: each frame's min-max to [0, 1];
  ``fixed:LO,HI``: raw counts LO..HI to 0..1; ``none``: raw counts as float);
- recurrent state as pairs ``state_in_<name>`` / ``state_out_<name>`` of equal shape:
  zeros at the first frame and after a reset, each frame's outputs fed back;
- outputs ``depth`` ``[1, 1, H', W']`` (metres, or ``inverse_depth`` when
  ``thermbench.output`` says so; clamped to ``thermbench.min_depth``..``max_depth``) and
  ``refined`` ``[1, 1, H', W']`` in [0, 1] (the T-RefNet image); a model may have only one
  of them (a refinement-only model has no ``depth``).

Deliberately not here: running a model (``runner``), finding the bundled models
(``registry``), timing and describing one (``bench``). ``onnx`` is imported only when a
file is read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from thermbench.errors import InputError

if TYPE_CHECKING:
    import numpy.typing as npt

INPUT_KEY = 'thermbench.input'
OUTPUT_KEY = 'thermbench.output'
MAX_DEPTH_KEY = 'thermbench.max_depth'
MIN_DEPTH_KEY = 'thermbench.min_depth'
STATE_IN = 'state_in_'
STATE_OUT = 'state_out_'
OutputKind = Literal['depth', 'inverse_depth']

Dim = int | str | None  # a fixed size, a symbolic name, or unknown


class ModelError(InputError):
    """A model file that breaks the contract (or produces non-finite predictions)."""


@dataclass(frozen=True)
class Normalisation:
    """How raw counts become the model's ``thermal`` input."""

    kind: Literal['minmax', 'fixed', 'none']
    lo: float = 0.0
    hi: float = 1.0

    def __str__(self) -> str:
        return f'fixed:{self.lo:g},{self.hi:g}' if self.kind == 'fixed' else self.kind

    def apply(self, raw: npt.NDArray[Any]) -> npt.NDArray[np.float32]:
        """The frame as float32 model input (before resizing)."""
        x = raw.astype(np.float32, copy=False)
        if self.kind == 'none':
            return x.copy()
        if self.kind == 'fixed':
            lo, hi = self.lo, self.hi
        else:
            lo, hi = float(x.min()), float(x.max())
        span = hi - lo
        if span <= 0:
            return np.zeros_like(x)
        return ((x - np.float32(lo)) * np.float32(1.0 / span)).astype(np.float32)


def parse_normalisation(text: str) -> Normalisation:
    """``minmax``, ``fixed:LO,HI`` or ``none``.

    Raises:
        ValueError: Anything else (the caller names the model).

    """
    text = text.strip()
    if text in ('minmax', 'none'):
        return Normalisation(text)  # type: ignore[arg-type]
    if text.startswith('fixed:'):
        parts = text.removeprefix('fixed:').split(',')
        try:
            lo, hi = (float(p) for p in parts)
        except ValueError:
            lo = hi = math.nan
        if len(parts) == 2 and math.isfinite(lo) and math.isfinite(hi) and hi > lo:
            return Normalisation('fixed', lo, hi)
    msg = f'{INPUT_KEY} {text!r} is not minmax, fixed:LO,HI (LO < HI) or none'
    raise ValueError(msg)


@dataclass(frozen=True)
class StateSpec:
    """One recurrent state: its input and output names and shape (as declared)."""

    name: str
    input: str
    output: str
    shape: tuple[Dim, ...]


@dataclass(frozen=True)
class ModelContract:
    """What a model file exposes, and what is wrong with it (``problems``, empty = fine).

    Attributes:
        path: The file.
        input_shape: The ``thermal`` input's declared shape.
        size: Its (width, height) when fixed; None when dynamic (frames go in at their
            own size).
        states: The recurrent states.
        depth: Whether it has a ``depth`` output; ``depth_shape`` its declared shape.
        refined: Whether it has a ``refined`` output.
        normalisation: How frames are normalised (``thermbench.input``).
        output_kind: ``depth`` (metres) or ``inverse_depth``.
        min_depth, max_depth: The range predictions are clamped to (metres).
        metadata: Every ``metadata_props`` entry.
        parameters: Values in the model's initializers.
        opset: The default-domain opset.
        producer: Who wrote the file.

    """

    path: Path
    input_shape: tuple[Dim, ...] = ()
    size: tuple[int, int] | None = None
    states: tuple[StateSpec, ...] = ()
    depth: bool = False
    depth_shape: tuple[Dim, ...] = ()
    refined: bool = False
    normalisation: Normalisation = field(default_factory=lambda: Normalisation('minmax'))
    output_kind: OutputKind = 'depth'
    min_depth: float = 0.1
    max_depth: float = 10.0
    metadata: dict[str, str] = field(default_factory=dict)
    parameters: int = 0
    opset: int | None = None
    producer: str = ''
    problems: tuple[str, ...] = ()

    def require(self, *, depth: bool = False, refined: bool = False) -> None:
        """Raise the first problem, or a missing output the caller needs.

        Raises:
            ModelError: The model breaks the contract or lacks ``depth``/``refined``.

        """
        if self.problems:
            raise ModelError(f'model {self.path}: {self.problems[0]}')
        for wanted, have, name, use in (
            (depth, self.depth, 'depth', '--depth model'),
            (refined, self.refined, 'refined', '--refine model'),
        ):
            if wanted and not have:
                msg = f'model {self.path} has no {name!r} output, which {use} needs'
                raise ModelError(msg)


def _dims(value_info: Any) -> tuple[Dim, ...]:
    dims: list[Dim] = []
    for d in value_info.type.tensor_type.shape.dim:
        if d.HasField('dim_value'):
            dims.append(int(d.dim_value))
        elif d.HasField('dim_param'):
            dims.append(str(d.dim_param))
        else:
            dims.append(None)
    return tuple(dims)


def _elem_type(value_info: Any) -> int:
    return int(value_info.type.tensor_type.elem_type)


def _load_proto(path: Path) -> Any:
    import onnx

    if not path.is_file():
        msg = f'model {path} does not exist'
        raise ModelError(msg)
    try:
        return onnx.load(str(path), load_external_data=False)
    except Exception as err:
        msg = (
            f'model {path} is not an ONNX file ({type(err).__name__}); export one with '
            'torch.onnx.export'
        )
        raise ModelError(msg) from None


def check_model(path: Path) -> ModelContract:
    """Read a model's contract and list what breaks it (see the module docstring).

    Raises:
        ModelError: The file is missing or is not ONNX at all.

    """
    import onnx

    path = Path(path)
    proto = _load_proto(path)
    problems: list[str] = []
    graph = proto.graph
    init_names = {i.name for i in graph.initializer}
    inputs = {i.name: i for i in graph.input if i.name not in init_names}
    outputs = {o.name: o for o in graph.output}
    meta = {p.key: p.value for p in proto.metadata_props}
    float32 = onnx.TensorProto.FLOAT

    input_shape: tuple[Dim, ...] = ()
    size = None
    thermal = inputs.get('thermal')
    if thermal is None:
        problems.append(f'no input named "thermal" (inputs: {", ".join(inputs) or "none"})')
    else:
        input_shape = _dims(thermal)
        if _elem_type(thermal) != float32:
            problems.append('input "thermal" must be float32')
        if (
            len(input_shape) != 4
            or input_shape[1] != 1
            or (input_shape[0] not in (1, None) and not isinstance(input_shape[0], str))
        ):
            problems.append(f'input "thermal" must be [1,1,H,W], not {shape_text(input_shape)}')
        elif isinstance(input_shape[2], int) and isinstance(input_shape[3], int):
            size = (input_shape[3], input_shape[2])

    states: list[StateSpec] = []
    for name, value in inputs.items():
        if name == 'thermal':
            continue
        if not name.startswith(STATE_IN):
            problems.append(f'input {name!r} is neither "thermal" nor a state_in_* state')
            continue
        suffix = name.removeprefix(STATE_IN)
        out = outputs.get(STATE_OUT + suffix)
        if out is None:
            problems.append(f'state input {name!r} has no output {STATE_OUT + suffix!r}')
            continue
        shape_in, shape_out = _dims(value), _dims(out)
        if not _same_shape(shape_in, shape_out):
            problems.append(
                f'state {suffix!r}: input {shape_text(shape_in)} and output '
                f'{shape_text(shape_out)} differ in shape'
            )
            continue
        if _elem_type(value) != float32 or _elem_type(out) != float32:
            problems.append(f'state {suffix!r} must be float32')
            continue
        states.append(StateSpec(suffix, name, out.name, shape_in))
    for name in outputs:
        if name.startswith(STATE_OUT) and STATE_IN + name.removeprefix(STATE_OUT) not in inputs:
            problems.append(
                f'state output {name!r} has no input {STATE_IN + name.removeprefix(STATE_OUT)!r}'
            )

    shapes = {}
    for name in ('depth', 'refined'):
        if name in outputs:
            shape = _dims(outputs[name])
            shapes[name] = shape
            if len(shape) != 4 or shape[1] != 1 or (isinstance(shape[0], int) and shape[0] != 1):
                problems.append(f'output {name!r} must be 1x1xHxW, not {shape_text(shape)}')
            elif _elem_type(outputs[name]) != float32:
                problems.append(f'output {name!r} must be float32')
    if not shapes:
        problems.append(f'no output named "depth" or "refined" (outputs: {", ".join(outputs)})')

    normalisation = Normalisation('minmax')
    if INPUT_KEY in meta:
        try:
            normalisation = parse_normalisation(meta[INPUT_KEY])
        except ValueError as err:
            problems.append(str(err))
    kind: OutputKind = 'depth'
    if OUTPUT_KEY in meta:
        if meta[OUTPUT_KEY] in ('depth', 'inverse_depth'):
            kind = meta[OUTPUT_KEY]
        else:
            problems.append(f'{OUTPUT_KEY} {meta[OUTPUT_KEY]!r} is not depth or inverse_depth')
    depth_range = []
    for key, default in ((MIN_DEPTH_KEY, 0.1), (MAX_DEPTH_KEY, 10.0)):
        try:
            value = float(meta.get(key, default))
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            problems.append(f'{key} {meta.get(key)!r} is not a positive number of metres')
            value = default
        depth_range.append(value)
    if depth_range[0] >= depth_range[1]:
        problems.append(
            f'{MIN_DEPTH_KEY} {depth_range[0]} is not below {MAX_DEPTH_KEY} {depth_range[1]}'
        )

    opset = next((o.version for o in proto.opset_import if o.domain in ('', 'ai.onnx')), None)
    parameters = sum(math.prod(i.dims) for i in graph.initializer)
    return ModelContract(
        path=path,
        input_shape=input_shape,
        size=size,
        states=tuple(states),
        depth='depth' in shapes,
        depth_shape=shapes.get('depth', ()),
        refined='refined' in shapes,
        normalisation=normalisation,
        output_kind=kind,
        min_depth=depth_range[0],
        max_depth=depth_range[1],
        metadata=meta,
        parameters=int(parameters),
        opset=opset,
        producer=f'{proto.producer_name} {proto.producer_version}'.strip(),
        problems=tuple(problems),
    )


def _same_shape(a: tuple[Dim, ...], b: tuple[Dim, ...]) -> bool:
    if len(a) != len(b):
        return False
    return all(
        not (isinstance(x, int) and isinstance(y, int)) or x == y for x, y in zip(a, b, strict=True)
    )


def shape_text(shape: tuple[Dim, ...]) -> str:
    """A shape as the messages print it: ``[1,1,128,160]``, ``?`` for unknown."""
    return '[' + ','.join('?' if d is None else str(d) for d in shape) + ']'


def state_shapes(
    path: Path, contract: ModelContract, size: tuple[int, int]
) -> dict[str, tuple[int, ...]]:
    """Concrete state shapes for frames of ``size`` (model input), resolving dynamic dims."""
    shapes: dict[str, tuple[int, ...]] = {}
    unresolved = []
    for state in contract.states:
        dims = list(state.shape)
        if dims and not isinstance(dims[0], int):
            dims[0] = 1  # the batch
        if all(isinstance(d, int) for d in dims):
            shapes[state.input] = tuple(int(d) for d in dims)  # type: ignore[arg-type]
        else:
            unresolved.append(state)
    if unresolved:
        inferred = _infer_output_shapes(path, size)
        for state in unresolved:
            found = inferred.get(state.output)
            if found is None or not all(isinstance(d, int) and d > 0 for d in found[1:]):
                msg = (
                    f'model {path}: the shape of state {state.name!r} '
                    f'{shape_text(state.shape)} depends on dimensions thermbench cannot '
                    'infer for this input size; export it with fixed state shapes'
                )
                raise ModelError(msg)
            shapes[state.input] = (1, *(int(d) for d in found[1:]))  # type: ignore[arg-type]
    return shapes


def _infer_output_shapes(path: Path, size: tuple[int, int]) -> dict[str, tuple[Dim, ...]]:
    import onnx

    proto = _load_proto(path)
    for value in proto.graph.input:
        if value.name == 'thermal':
            dims = value.type.tensor_type.shape.dim
            for d, v in zip(dims, (1, 1, size[1], size[0]), strict=True):
                d.ClearField('dim_param')
                d.dim_value = v
    try:
        inferred = onnx.shape_inference.infer_shapes(proto, data_prop=True)
    except Exception:
        return {}
    return {o.name: _dims(o) for o in inferred.graph.output}
