"""Small ONNX models built with the ``onnx`` package's helpers, for the runner's tests.

Each one's output is a known function of its input, so what the runner does around the
model (normalising, resizing both ways, carrying and resetting state) can be checked
exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

FLOAT = TensorProto.FLOAT
Shape = list[int | str]


def _save(
    path: Path,
    nodes: list[onnx.NodeProto],
    inputs: list[onnx.ValueInfoProto],
    outputs: list[onnx.ValueInfoProto],
    *,
    metadata: dict[str, str] | None = None,
    initializers: list[onnx.TensorProto] | None = None,
) -> Path:
    graph = helper.make_graph(nodes, 'fixture', inputs, outputs, initializer=initializers or [])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid('', 17)])
    model.ir_version = 8
    for key, value in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def _tensor(name: str, shape: Shape) -> onnx.ValueInfoProto:
    return helper.make_tensor_value_info(name, FLOAT, shape)


def _const(name: str, value: float) -> onnx.TensorProto:
    return numpy_helper.from_array(np.array(value, np.float32), name)


def affine(
    path: Path,
    *,
    width: int = 40,
    height: int = 32,
    gain: float = 2.0,
    offset: float = 0.5,
    output: str = 'depth',
    metadata: dict[str, str] | None = None,
    refined: bool = True,
) -> Path:
    """Stateless: ``depth = gain * thermal + offset``, ``refined = thermal``."""
    shape: Shape = [1, 1, height, width]
    nodes = [
        helper.make_node('Mul', ['thermal', 'gain'], ['scaled']),
        helper.make_node('Add', ['scaled', 'offset'], [output]),
    ]
    outputs = [_tensor(output, shape)]
    if refined:
        nodes.append(helper.make_node('Identity', ['thermal'], ['refined']))
        outputs.append(_tensor('refined', shape))
    return _save(
        path,
        nodes,
        [_tensor('thermal', shape)],
        outputs,
        metadata=metadata,
        initializers=[_const('gain', gain), _const('offset', offset)],
    )


def accumulating(
    path: Path,
    *,
    width: int = 40,
    height: int = 32,
    dynamic: bool = False,
    metadata: dict[str, str] | None = None,
) -> Path:
    """``state_out = state_in + thermal``, ``depth = 1 + state_out``: the depth remembers.

    With ``dynamic`` every spatial size (input and state) is symbolic, so the runner has
    to work the state's shape out for the frames it gets.
    """
    shape: Shape = [1, 1, 'h', 'w'] if dynamic else [1, 1, height, width]
    state: Shape = ['batch', 1, 'h', 'w'] if dynamic else shape
    nodes = [
        helper.make_node('Add', ['state_in_sum', 'thermal'], ['state_out_sum']),
        helper.make_node('Add', ['state_out_sum', 'one'], ['depth']),
    ]
    return _save(
        path,
        nodes,
        [_tensor('thermal', shape), _tensor('state_in_sum', state)],
        [_tensor('depth', shape), _tensor('state_out_sum', state)],
        metadata=metadata,
        initializers=[_const('one', 1.0)],
    )


def broken(path: Path, flaw: str) -> Path:
    """A model that breaks the contract in one way (``flaw``)."""
    s: Shape = [1, 1, 32, 40]
    ident = [helper.make_node('Identity', ['thermal'], ['depth'])]
    if flaw == 'no_thermal':
        return _save(
            path,
            [helper.make_node('Identity', ['image'], ['depth'])],
            [_tensor('image', s)],
            [_tensor('depth', s)],
        )
    if flaw == 'unpaired_state':
        return _save(
            path,
            [helper.make_node('Add', ['thermal', 'state_in_h'], ['depth'])],
            [_tensor('thermal', s), _tensor('state_in_h', s)],
            [_tensor('depth', s)],
        )
    if flaw == 'mismatched_state':
        return _save(
            path,
            [
                helper.make_node('Add', ['thermal', 'state_in_h'], ['depth']),
                helper.make_node(
                    'MaxPool', ['state_in_h'], ['state_out_h'], kernel_shape=[2, 2], strides=[2, 2]
                ),
            ],
            [_tensor('thermal', s), _tensor('state_in_h', s)],
            [_tensor('depth', s), _tensor('state_out_h', [1, 1, 16, 20])],
        )
    if flaw == 'two_channels':
        return _save(
            path,
            [helper.make_node('Concat', ['thermal', 'thermal'], ['depth'], axis=1)],
            [_tensor('thermal', s)],
            [_tensor('depth', [1, 2, 32, 40])],
        )
    if flaw == 'bad_input_metadata':
        return _save(
            path,
            ident,
            [_tensor('thermal', s)],
            [_tensor('depth', s)],
            metadata={'thermbench.input': 'zscore'},
        )
    if flaw == 'bad_output_metadata':
        return _save(
            path,
            ident,
            [_tensor('thermal', s)],
            [_tensor('depth', s)],
            metadata={'thermbench.output': 'disparity'},
        )
    if flaw == 'nan':
        # sqrt(-1 - thermal): NaN for every input in [0, 1].
        nodes = [
            helper.make_node('Add', ['thermal', 'one'], ['shifted']),
            helper.make_node('Neg', ['shifted'], ['negative']),
            helper.make_node('Sqrt', ['negative'], ['depth']),
        ]
        return _save(
            path,
            nodes,
            [_tensor('thermal', s)],
            [_tensor('depth', s)],
            initializers=[_const('one', 1.0)],
        )
    msg = f'unknown flaw {flaw!r}'
    raise ValueError(msg)


FLAWS = {
    'no_thermal': 'no input named "thermal"',
    'unpaired_state': "state input 'state_in_h' has no output 'state_out_h'",
    'mismatched_state': "state 'h': input [1,1,32,40] and output [1,1,16,20] differ in shape",
    'two_channels': "output 'depth' must be 1x1xHxW, not [1,2,32,40]",
    'bad_input_metadata': "thermbench.input 'zscore' is not minmax",
    'bad_output_metadata': "thermbench.output 'disparity' is not depth or inverse_depth",
}


def counter(path: Path, *, width: int = 40, height: int = 32) -> Path:
    """``depth = 1 + 0.01 * n``: n counts the frames since the last reset (input ignored)."""
    shape: Shape = [1, 1, height, width]
    nodes = [
        helper.make_node('Add', ['state_in_n', 'one'], ['state_out_n']),
        helper.make_node('Mul', ['thermal', 'zero'], ['nothing']),
        helper.make_node('Mul', ['state_out_n', 'step'], ['scaled']),
        helper.make_node('Add', ['scaled', 'nothing'], ['shifted']),
        helper.make_node('Add', ['shifted', 'one'], ['depth']),
    ]
    return _save(
        path,
        nodes,
        [_tensor('thermal', shape), _tensor('state_in_n', shape)],
        [_tensor('depth', shape), _tensor('state_out_n', shape)],
        initializers=[_const('one', 1.0), _const('zero', 0.0), _const('step', 0.01)],
    )
