"""``--workers``: however many threads register and encode, the sequence is the same bytes.

Also the failure paths of the frame workers: a failed registration stops the
conversion with its own error and leaves nothing behind.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from thermbench import convert as convert_module
from thermbench.convert import ConvertOptions, convert_bag
from thermbench.sim import SimOptions, simulate


@pytest.fixture(scope='module')
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A simulated uav_corridor bag: 2 s, thermal 160x128, RGB-D 128x96, mocap."""
    path = tmp_path_factory.mktemp('workers') / 'uav.mcap'
    options = SimOptions(
        'uav_corridor', duration_s=2.0, thermal_size=(160, 128), color_size=(128, 96), seed=3
    )
    simulate(path, options, fmt='mcap')
    return path


def _files(seq: Path) -> dict[str, bytes]:
    out = {}
    for path in sorted(p for p in seq.rglob('*') if p.is_file()):
        data = path.read_bytes()
        if path.name == 'thermbench.json':
            doc = json.loads(data)
            for key in ('wall_s', 'sequence'):
                doc.pop(key)
            doc['options'].pop('workers')
            data = json.dumps(doc, sort_keys=True).encode()
        out[str(path.relative_to(seq))] = data
    return out


def test_every_worker_count_writes_the_same_bytes(bag: Path, tmp_path: Path) -> None:
    seqs = {}
    for workers in (0, 1, 2, 3):
        out = tmp_path / f'w{workers}'
        report = convert_bag(bag, out, ConvertOptions(workers=workers))
        assert report.frames_written > 40
        assert report.groundtruth_poses > 0
        seqs[workers] = _files(out)
    assert any(name.startswith('depth/') for name in seqs[0])
    for workers in (1, 2, 3):
        assert seqs[workers] == seqs[0], workers


def test_a_failed_registration_thread_stops_the_conversion_and_leaves_nothing(
    bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = []

    def failing(depth: np.ndarray, **kwargs: object) -> np.ndarray:
        calls.append(1)
        if len(calls) == 5:
            msg = 'registration failed on the fifth frame'
            raise RuntimeError(msg)
        return np.zeros((128, 160), np.float32)

    monkeypatch.setattr(convert_module, 'register_depth', failing)
    out = tmp_path / 'seq'
    with pytest.raises(RuntimeError, match='fifth frame'):
        convert_bag(bag, out, ConvertOptions(workers=2))
    assert not out.exists()
    assert not out.with_name('seq.partial').exists()
