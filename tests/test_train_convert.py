"""A network trained for a few steps, exported and run through ``convert --depth model``.

The whole path a user takes with the train extra, through the CLI: ``thermbench train``
(a tiny configuration, a few steps on a tiny simulated sequence), ``thermbench export``,
``thermbench model info``, then ``thermbench convert bag --depth model --refine model``.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip('torch')
pytest.importorskip('onnx')

from thermbench.cli.main import main
from thermbench.sim import SimOptions, simulate

CONFIG = """
[model]
encoder = 'resnet8'
recurrent = 'convgru'
width = 0.25
decoder_width = 0.25
trn_channels = 4
height = 48
width_px = 64

[data.simulate]
dir = '{sim}'
scenarios = ['dark_circle']
seeds = [100]
val_seeds = [101]
duration_s = 1.5

[optim]
batch = 2
clip_length = 3
steps = 3
warmup = 1

[train]
output = '{out}'
log_every = 1
val_every = 3
checkpoint_every = 3
"""


def test_a_trained_and_exported_model_runs_through_convert(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / 'tiny.toml'
    config.write_text(CONFIG.format(sim=tmp_path / 'sim', out=tmp_path / 'run'))
    assert main(['train', str(config)]) == 0
    model = tmp_path / 'tiny.onnx'
    export = ['export', str(tmp_path / 'run' / 'best.pt'), '-o', str(model)]
    assert main(export) == 0
    capsys.readouterr()
    # Before: written over silently, and not atomically.
    made = model.stat().st_mtime_ns
    assert main(export) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f'thermbench export: error: {model} exists; pass --force to replace it']
    assert model.stat().st_mtime_ns == made
    assert main([*export, '--force']) == 0
    assert model.stat().st_mtime_ns != made and not list(tmp_path.glob('.tiny.onnx*'))
    capsys.readouterr()
    assert main(['model', 'info', str(model)]) == 0
    info = capsys.readouterr().out
    assert 'contract:      ok' in info and 'thermal [1,1,48,64] (64x48)' in info

    bag = tmp_path / 'test.mcap'  # a held-out seed at another size: resized both ways
    simulate(
        bag,
        SimOptions('dark_circle', duration_s=1.5, thermal_size=(80, 64), color_size=(64, 48)),
        fmt='mcap',
    )
    seq = tmp_path / 'seq'
    argv = ['convert', 'bag', str(bag), str(seq), '--depth', 'model', '--refine', 'model']
    assert main([*argv, '--model', str(model)]) == 0
    depth = [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted((seq / 'depth').glob('*'))]
    rgb = [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted((seq / 'rgb').glob('*'))]
    assert len(depth) == len(rgb) >= 25
    assert depth[0].shape == rgb[0].shape == (64, 80)
    metres = np.stack(depth) / 5000.0
    assert metres.min() >= 0.1 - 1e-3 and metres.max() <= 10.0 + 1e-3  # the model's range
    assert len(list((seq / 'depth_gt').glob('*.png'))) > 10
    assert main(['depth-eval', str(seq), str(seq)]) == 0
    meta = json.loads((seq / 'thermbench.json').read_text())
    assert meta['model']['depth']['resets'] == 1 + len(meta['nuc_events'])  # start + FFC
