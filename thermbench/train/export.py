"""ONNX export of a trained network, to the contract of docs/model-contract.md, and its checks.

The exported graph has one input ``thermal`` float32 [1, 1, H, W] (the training size,
fixed), one ``state_in_<name>`` input and ``state_out_<name>`` output per recurrent state
tensor (fixed shapes, zeros at a sequence start), and the outputs ``depth`` (metres) and,
with T-RefNet, ``refined`` ([0, 1]). Metadata: ``thermbench.input`` = ``minmax``,
``thermbench.output`` = ``depth``, ``thermbench.min_depth``, ``thermbench.max_depth``,
``thermbench.architecture`` and ``thermbench.config`` (JSON). One file: the weights are
inside it (legacy TorchScript exporter, opset 17).

``compare_rollout`` runs the network and the ONNX file side by side over frames with
the state fed back and returns the largest absolute difference; ``measure_fps`` times the
ONNX file in onnxruntime.
"""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from thermbench.errors import ThermbenchError
from thermbench.train.models import DepthNet, count_parameters

if TYPE_CHECKING:
    import numpy.typing as npt

OPSET = 17


def output_names(model: DepthNet) -> list[str]:
    """The graph's outputs in the order of ``model.forward``."""
    heads = ['depth', 'refined'] if model.config.trn else ['depth']
    return heads + [f'state_out_{n}' for n in model.state_names]


def input_names(model: DepthNet) -> list[str]:
    """The graph's inputs in the order of ``model.forward``."""
    return ['thermal'] + [f'state_in_{n}' for n in model.state_names]


def architecture(model: DepthNet) -> str:
    """A one-line description for the metadata and the model card."""
    c = model.config
    rb = {
        'convgru': 'ConvGRU',
        'reservoir': f'LIF reservoir ({c.reservoir_neurons} neurons, fixed)',
        'none': 'no recurrent block',
    }[c.recurrent]
    trn = 'T-RefNet, ' if c.trn else ''
    return (
        f'{trn}{c.encoder} encoder (width {c.width}), {rb} at the bottleneck, '
        f'skip decoder (width {c.decoder_width}); {count_parameters(model)} parameters; '
        f'input {c.width_px}x{c.height}'
    )


def export_onnx(model: DepthNet, out: Path, *, config: dict[str, Any] | None = None) -> Path:
    """Write ``model`` (eval mode) as one ONNX file with the contract's names and metadata.

    Args:
        model: The network.
        out: The ``.onnx`` path.
        config: The training configuration, stored as ``thermbench.config`` (JSON);
            None stores the model configuration alone.

    Raises:
        ThermbenchError: The exporter failed.

    """
    import onnx

    model.eval()
    c = model.config
    x = torch.zeros(1, 1, c.height, c.width_px)
    states = model.initial_state(1)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            torch.onnx.export(
                model,
                (x, *states),
                str(out),
                input_names=input_names(model),
                output_names=output_names(model),
                opset_version=OPSET,
                dynamo=False,
                do_constant_folding=True,
            )
    except Exception as err:  # the exporter raises many kinds
        msg = f'ONNX export of {c.name} failed: {err}'
        raise ThermbenchError(msg) from None
    proto = onnx.load(str(out))
    meta = {
        'thermbench.input': 'minmax',
        'thermbench.output': 'depth',
        'thermbench.min_depth': repr(float(c.min_depth)),
        'thermbench.max_depth': repr(float(c.max_depth)),
        'thermbench.architecture': architecture(model),
        'thermbench.config': json.dumps(
            config if config is not None else {'model': c.to_dict()}, default=str
        ),
    }
    del proto.metadata_props[:]
    for k, v in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.checker.check_model(proto)
    onnx.save(proto, str(out))
    return out


def _session(path: Path, threads: int) -> Any:
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), opts, providers=['CPUExecutionProvider'])


@torch.no_grad()
def compare_rollout(
    model: DepthNet, onnx_path: Path, frames: npt.NDArray[np.float32], *, threads: int = 2
) -> float:
    """Largest |torch - onnxruntime| over all outputs of a rollout of (N, H, W) frames.

    Each engine feeds its own state outputs back, so differences would accumulate.
    """
    model.eval()
    sess = _session(onnx_path, threads)
    names = output_names(model)
    n_heads = 2 if model.config.trn else 1
    t_states = model.initial_state(1)
    o_states = [s.numpy() for s in t_states]
    worst = 0.0
    for frame in frames:
        x = frame[None, None].astype(np.float32)
        t_out = [o.numpy() for o in model(torch.from_numpy(x), *t_states)]
        feed = {'thermal': x} | {
            f'state_in_{n}': s for n, s in zip(model.state_names, o_states, strict=True)
        }
        o_out = sess.run(names, feed)
        worst = max(worst, *(float(np.abs(a - b).max()) for a, b in zip(t_out, o_out, strict=True)))
        t_states = [torch.from_numpy(s) for s in t_out[n_heads:]]
        o_states = list(o_out[n_heads:])
    return worst


def measure_fps(onnx_path: Path, *, threads: int = 2, frames: int = 50, warmup: int = 10) -> float:
    """Frames per second of the ONNX file in onnxruntime (CPU), state fed back."""
    sess = _session(onnx_path, threads)
    inputs = {i.name: i.shape for i in sess.get_inputs()}
    outputs = [o.name for o in sess.get_outputs()]
    rng = np.random.default_rng(0)
    feed = {
        n: (rng.random(s) if n == 'thermal' else np.zeros(s)).astype(np.float32)
        for n, s in inputs.items()
    }
    t0 = 0.0
    for i in range(warmup + frames):
        if i == warmup:
            t0 = time.perf_counter()
        res = dict(zip(outputs, sess.run(outputs, feed), strict=True))
        for n in inputs:
            if n.startswith('state_in_'):
                feed[n] = res['state_out_' + n.removeprefix('state_in_')]
    return frames / (time.perf_counter() - t0)
