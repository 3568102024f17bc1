"""A training checkpoint rebuilt from an exported model, so that a run can fine-tune it.

    python benchmarks/onnx_checkpoint.py MODEL.onnx OUT.pt SEQ_DIR [SEQ_DIR ...]

The export folds each BatchNorm into the convolution before it, so the ONNX file holds
the fused weights and biases under anonymous names. This script builds the network its
``thermbench.config`` metadata describes, matches the ONNX ``Conv`` nodes to the
network's convolutions in the order they run (checking every shape), loads the fused
weights and makes each BatchNorm carry the fused bias. It then runs the network over the
converted sequences given (``--keep-raw --depth sensor``), sets each BatchNorm's running
statistics to what its input shows there and its scale and shift so that it still adds
only the fused bias: in eval mode the network is the ONNX model (the largest |difference|
in depth over 10 frames is printed) and in training mode its batch statistics start near
those statistics, so fine-tuning starts from the model rather than from a distorted copy.

The checkpoint is what ``[train] init`` reads. Deliberately not here: training.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import onnxruntime as ort
import torch
from onnx import numpy_helper

from thermbench.train.config import ModelConfig
from thermbench.train.data import load_sequence, minmax
from thermbench.train.models import DepthNet, build_model


def call_order(net: DepthNet, mc: ModelConfig) -> list[tuple[torch.nn.Conv2d, Any]]:
    """(conv, the BatchNorm run right after it or None), in the order a frame runs them."""
    order: list[torch.nn.Module] = []
    hooks = [
        mod.register_forward_hook(lambda mo, _i, _o: order.append(mo))
        for mod in net.modules()
        if isinstance(mod, torch.nn.Conv2d | torch.nn.BatchNorm2d)
    ]
    with torch.no_grad():
        net(torch.rand(1, 1, mc.height, mc.width_px), *net.initial_state(1))
    for h in hooks:
        h.remove()
    pairs: list[tuple[torch.nn.Conv2d, Any]] = []
    for i, mo in enumerate(order):
        if isinstance(mo, torch.nn.Conv2d) and all(mo is not c for c, _ in pairs):
            after = order[i + 1] if i + 1 < len(order) else None
            pairs.append((mo, after if isinstance(after, torch.nn.BatchNorm2d) else None))
    return pairs


def rollout_diff(net: DepthNet, sess: Any, frames: np.ndarray) -> float:
    """Largest |torch - ONNX| depth over a rollout of ``frames`` (state fed back)."""
    ins = {i.name: i.shape for i in sess.get_inputs()}
    outs = [o.name for o in sess.get_outputs()]
    feed = {n: np.zeros(s, np.float32) for n, s in ins.items() if n != 'thermal'}
    states = net.initial_state(1)
    worst = 0.0
    for frame in frames:
        x = minmax(frame)[None, None]
        feed['thermal'] = x
        res = dict(zip(outs, sess.run(outs, feed), strict=True))
        for n in ins:
            if n.startswith('state_in_'):
                feed[n] = res['state_out_' + n.removeprefix('state_in_')]
        with torch.no_grad():
            out = net(torch.from_numpy(x), *states)
        states = list(out[2:])
        worst = max(worst, float(np.abs(out[0].numpy() - res['depth']).max()))
    return worst


def main() -> int:
    """Rebuild, calibrate, check and save."""
    src, dst, *calib = sys.argv[1:]
    m = onnx.load(src)
    cfg = json.loads({p.key: p.value for p in m.metadata_props}['thermbench.config'])
    mc = ModelConfig.from_dict(cfg['model'])
    net = build_model(mc).eval()
    inits = {i.name: numpy_helper.to_array(i) for i in m.graph.initializer}
    state = net.state_dict()
    with torch.no_grad():
        for k, v in state.items():  # tensors the export kept under their own names
            if k in inits and tuple(inits[k].shape) == tuple(v.shape):
                v.copy_(torch.from_numpy(inits[k].copy()))
    convs = [n for n, mo in net.named_modules() if isinstance(mo, torch.nn.Conv2d)]
    conv_weights = {f'{n}.weight' for n in convs}
    # Convolutions with a fixed buffer as weight (the reservoir's) are not modules.
    nodes = [
        n
        for n in m.graph.node
        if n.op_type == 'Conv' and (n.input[1] in conv_weights or n.input[1] not in state)
    ]
    pairs = call_order(net, mc)
    if len(nodes) != len(pairs):
        print(f'{src}: {len(nodes)} Conv nodes, {len(pairs)} convolutions', file=sys.stderr)
        return 1
    folded: list[tuple[torch.nn.BatchNorm2d, torch.Tensor]] = []
    with torch.no_grad():
        for (conv, bn), node in zip(pairs, nodes, strict=True):
            w = torch.from_numpy(inits[node.input[1]].copy())
            if w.shape != conv.weight.shape:
                print(f'{src}: {node.input[1]} {tuple(w.shape)} for {conv}', file=sys.stderr)
                return 1
            conv.weight.copy_(w)
            b = torch.from_numpy(inits[node.input[2]].copy()) if len(node.input) > 2 else None
            if bn is not None and b is not None:
                folded.append((bn, b))
                bn.weight.fill_(1.0)
                bn.bias.copy_(b)
                bn.running_mean.zero_()
                bn.running_var.fill_(1.0 - bn.eps)
            elif b is not None and conv.bias is not None:
                conv.bias.copy_(b)
    seqs = [load_sequence(Path(c), size=(mc.width_px, mc.height)) for c in calib]
    sess = ort.InferenceSession(src, providers=['CPUExecutionProvider'])
    print(f'folded: max |torch - onnx| depth {rollout_diff(net, sess, seqs[0].raw[:10]):.1e}')
    seen: dict[torch.nn.Module, list[torch.Tensor]] = {bn: [] for bn, _ in folded}
    hooks = [
        bn.register_forward_hook(lambda mo, i, _o: seen[mo].append(i[0].detach()))
        for bn, _ in folded
    ]
    with torch.no_grad():
        for seq in seqs:
            states = net.initial_state(1)
            for frame in seq.raw[:60:3]:
                states = list(net(torch.from_numpy(minmax(frame)[None, None]), *states)[2:])
    for h in hooks:
        h.remove()
    with torch.no_grad():
        for bn, b in folded:
            a = torch.cat([t.transpose(0, 1).reshape(t.shape[1], -1) for t in seen[bn]], dim=1)
            mean, var = a.mean(1), a.var(1)
            bn.running_mean.copy_(mean)
            bn.running_var.copy_(var)
            bn.weight.copy_(torch.sqrt(var + bn.eps))
            bn.bias.copy_(b + mean)
    print(f'calibrated: max |torch - onnx| depth {rollout_diff(net, sess, seqs[0].raw[:10]):.1e}')
    payload = {
        'model_config': mc.to_dict(),
        'model_state': net.state_dict(),
        'config': cfg,
        'step': 0,
        'wall_s': 0.0,
        'train_sequences': [],
        'val_sequences': [],
        'rebuilt_from': src,
    }
    torch.save(payload, dst)
    return 0


if __name__ == '__main__':
    sys.exit(main())
