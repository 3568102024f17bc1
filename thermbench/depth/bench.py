"""``thermbench model info|bench``: a model's latency per frame, and its contract as text.

Deliberately not here: the contract's rules (``contract``) and the runner (``runner``);
this module only measures and presents them.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from thermbench.depth.contract import (
    INPUT_KEY,
    MAX_DEPTH_KEY,
    MIN_DEPTH_KEY,
    OUTPUT_KEY,
    ModelContract,
    shape_text,
)

if TYPE_CHECKING:
    import numpy.typing as npt

    from thermbench.depth.runner import DepthModel


def time_steps(model: DepthModel, *, frames: int, warmup: int = 5) -> npt.NDArray[np.float64]:
    """Milliseconds of each of ``frames`` steps (after ``warmup``), on Boson-like raw frames.

    The frames are synthetic: a level near 21,000 counts, a gradient and noise, at the
    model's camera size; the state is carried as in ``convert``.
    """

    width, height = model.frame_size
    rng = np.random.default_rng(0)
    base = 21000 + 300 * np.linspace(0, 1, width)[np.newaxis, :] * np.ones((height, 1))
    times = []
    for i in range(warmup + frames):
        raw = (base + rng.normal(0, 3, base.shape)).astype(np.uint16)
        start = time.perf_counter()
        model.step(raw)
        if i >= warmup:
            times.append((time.perf_counter() - start) * 1e3)
    return np.asarray(times, np.float64)


def describe(contract: ModelContract) -> str:
    """``thermbench model info``: the contract as text, problems last."""
    c = contract
    lines = [
        f'model:         {c.path}',
        f'producer:      {c.producer or "-"} (opset {c.opset})',
        f'parameters:    {c.parameters:,}',
        f'input:         thermal {shape_text(c.input_shape)}'
        + (
            f' ({c.size[0]}x{c.size[1]})'
            if c.size
            else ' (dynamic size: frames go in at their own)'
        ),
        f'normalisation: {c.normalisation}'
        + ('' if INPUT_KEY in c.metadata else ' (default; not in metadata)'),
        'outputs:       '
        + ', '.join(n for n, have in (('depth', c.depth), ('refined', c.refined)) if have),
        f'depth:         {c.output_kind}, clamped to {c.min_depth:g}..{c.max_depth:g} m'
        if c.depth
        else 'depth:         - (a refinement-only model)',
        'state:         '
        + (', '.join(f'{s.name} {shape_text(s.shape)}' for s in c.states) or 'none (stateless)'),
    ]
    extra = {
        k: v
        for k, v in c.metadata.items()
        if k not in (INPUT_KEY, OUTPUT_KEY, MIN_DEPTH_KEY, MAX_DEPTH_KEY)
    }
    for key, value in extra.items():
        shown = value if len(value) <= 100 else value[:97] + '...'
        lines.append(f'metadata:      {key} = {shown}')
    lines.append('contract:      ' + ('ok' if not c.problems else f'{len(c.problems)} problem(s)'))
    lines.extend(f'  - {p}' for p in c.problems)
    return '\n'.join(lines)
