"""The ONNX model runner: the contract, state carried and reset, resizing, convert --depth model."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip('onnx', reason='the dev extra builds the fixture models with onnx')

import onnx_fixtures as fx

from thermbench.cli.main import main
from thermbench.convert import ConvertOptions, convert_bag
from thermbench.depth.contract import ModelError, check_model
from thermbench.depth.runner import DepthModel
from thermbench.sim import SimOptions, simulate

FIXED = {'thermbench.input': 'fixed:0,1000', 'thermbench.max_depth': '100'}


def _frame(width: int = 160, height: int = 128, level: float = 100.0) -> np.ndarray:
    return np.full((height, width), level, np.uint16)


def test_state_is_carried_frame_to_frame_and_reset_on_request(tmp_path: Path) -> None:
    model = DepthModel(
        fx.accumulating(tmp_path / 'acc.onnx', metadata=FIXED), frame_size=(160, 128)
    )
    depths = [float(np.median(model.step(_frame()).depth)) for _ in range(3)]  # type: ignore[arg-type]
    assert depths == pytest.approx([1.1, 1.2, 1.3], abs=1e-5)
    model.reset()
    assert float(np.median(model.step(_frame()).depth)) == pytest.approx(1.1, abs=1e-5)  # type: ignore[arg-type]


def test_a_gap_in_time_resets_the_state(tmp_path: Path) -> None:
    model = DepthModel(
        fx.accumulating(tmp_path / 'acc.onnx', metadata=FIXED),
        frame_size=(160, 128),
        max_gap_s=0.5,
    )
    stamps = [10.0, 10.033, 10.067, 11.0, 11.033, 10.5]  # a gap, then a stamp going back
    depths = [float(np.median(model.step(_frame(), t).depth)) for t in stamps]  # type: ignore[arg-type]
    assert depths == pytest.approx([1.1, 1.2, 1.3, 1.1, 1.2, 1.1], abs=1e-5)


def test_a_dynamic_state_dimension_is_zero_initialised_at_the_frame_size(tmp_path: Path) -> None:
    path = fx.accumulating(tmp_path / 'dyn.onnx', dynamic=True, metadata=FIXED)
    assert check_model(path).size is None
    model = DepthModel(path, frame_size=(96, 64))
    assert model.size == (96, 64)
    first = model.step(_frame(96, 64)).depth
    second = model.step(_frame(96, 64)).depth
    assert first is not None and second is not None and first.shape == (64, 96)
    assert float(first.mean()) == pytest.approx(1.1, abs=1e-5)
    assert float(second.mean()) == pytest.approx(1.2, abs=1e-5)


def test_frames_and_predictions_are_resized_both_ways(tmp_path: Path) -> None:
    # The model sees 40x32; the camera is 160x128. Inverse depth = 2 x + 0.5 with x the
    # normalised input: a ramp with different slopes across and down survives area
    # down-sampling and linear up-sampling, so the camera-size prediction is known.
    path = fx.affine(
        tmp_path / 'affine.onnx',
        metadata={**FIXED, 'thermbench.output': 'inverse_depth', 'thermbench.min_depth': '0.01'},
    )
    model = DepthModel(path, frame_size=(160, 128))
    v, u = np.mgrid[0:128, 0:160].astype(np.float64)
    raw = (2 * u + 3 * v).astype(np.uint16)
    pred = model.step(raw)
    assert pred.depth is not None and pred.refined is not None
    assert pred.depth.shape == (128, 160) and pred.refined.shape == (128, 160)
    expected_inverse = 2 * raw / 1000.0 + 0.5
    inner = (slice(4, -4), slice(4, -4))  # half a model pixel of border is extrapolated
    np.testing.assert_allclose(1 / pred.depth[inner], expected_inverse[inner], rtol=1e-4)
    # The refined image reaches the camera's size by a guided fit of the model's tone
    # mapping on the equalised frame: within 8 grey levels of this ramp (measured) away
    # from the 4-model-pixel band, which takes its neighbours' fit (28 at the corners).
    expected_refined = np.rint(raw / 1000.0 * 255)
    fitted = (slice(16, -16), slice(16, -16))
    assert np.abs(pred.refined[fitted].astype(float) - expected_refined[fitted]).max() <= 10
    # A depth output (not inverse) is clamped to the model's range.
    clamped = DepthModel(
        fx.affine(
            tmp_path / 'big.onnx', gain=500.0, metadata={**FIXED, 'thermbench.max_depth': '5'}
        ),
        frame_size=(160, 128),
    ).step(raw)
    assert clamped.depth is not None and float(clamped.depth.max()) == pytest.approx(5.0)


@pytest.mark.parametrize('flaw', sorted(fx.FLAWS))
def test_each_contract_violation_is_named(
    tmp_path: Path, flaw: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = fx.broken(tmp_path / f'{flaw}.onnx', flaw)
    with pytest.raises(ModelError) as err:
        DepthModel(path, frame_size=(160, 128))
    assert str(path) in str(err.value) and fx.FLAWS[flaw] in str(err.value)
    # thermbench model info says the same, and exits 2.
    assert main(['model', 'info', str(path)]) == 2
    assert fx.FLAWS[flaw] in capsys.readouterr().out


def test_model_info_prints_the_contract(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = fx.accumulating(
        tmp_path / 'acc.onnx', metadata={**FIXED, 'thermbench.architecture': 'sum'}
    )
    assert main(['model', 'info', str(path)]) == 0
    out = capsys.readouterr().out
    assert 'thermal [1,1,32,40] (40x32)' in out
    assert 'state:         sum [1,1,32,40]' in out
    assert 'normalisation: fixed:0,1000' in out
    assert 'parameters:    1' in out
    assert 'thermbench.architecture = sum' in out
    assert 'contract:      ok' in out


def test_not_an_onnx_file_and_nan_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    junk = tmp_path / 'junk.onnx'
    junk.write_bytes(b'\x00not a model at all' * 10)
    assert main(['model', 'info', str(junk)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'is not an ONNX file' in err and str(junk) in err
    nan = fx.broken(tmp_path / 'nan.onnx', 'nan')
    with pytest.raises(ModelError, match='holds NaN or infinity at frame 0'):
        DepthModel(nan, frame_size=(160, 128)).step(_frame())
    assert main(['model', 'info', str(tmp_path / 'missing.onnx')]) == 2
    assert 'no such file' in capsys.readouterr().err


def test_model_bench_prints_latency(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = fx.accumulating(tmp_path / 'acc.onnx')
    assert main(['model', 'bench', str(path), '--frames', '5', '--threads', '1']) == 0
    head, row = capsys.readouterr().out.strip().splitlines()
    assert 'ms/frame' in head and 'frames/s' in head
    assert row.split()[1:3] == ['40x32', '40x32']
    assert float(row.split()[-1]) > 0


# -- convert --depth model -------------------------------------------------------------------


@pytest.fixture(scope='module')
def ffc_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """bright_line, 3 s at 160x128, an FFC at 1 s (frozen frames, then a jump)."""
    path = tmp_path_factory.mktemp('onnx_bag') / 'line.mcap'
    simulate(
        path,
        SimOptions(
            'bright_line',
            duration_s=3.0,
            thermal_size=(160, 128),
            color_size=(128, 96),
            seed=5,
            ffc_interval_s=1.0,
        ),
        fmt='mcap',
    )
    return path


def _depth_values(seq: Path) -> list[float]:
    names = [
        line.split()[1] for line in (seq / 'rgb.txt').read_text().splitlines() if line[0] != '#'
    ]
    return [
        float(np.median(cv2.imread(str(seq / 'depth' / Path(n).name), cv2.IMREAD_UNCHANGED))) / 5000
        for n in names
    ]


def test_convert_resets_the_state_exactly_after_each_ffc(ffc_bag: Path, tmp_path: Path) -> None:
    seq = tmp_path / 'seq'
    report = convert_bag(
        ffc_bag,
        seq,
        ConvertOptions(depth='model', model=str(fx.counter(tmp_path / 'counter.onnx'))),
    )
    assert len(report.nuc_events) >= 1
    depth = np.array(_depth_values(seq))
    # depth = 1 + 0.01 n, n = frames since the last reset: 1.01 marks a reset.
    resets = np.flatnonzero(np.isclose(depth, 1.01, atol=2e-4))
    stamps = [
        float(line.split()[0])
        for line in (seq / 'rgb.txt').read_text().splitlines()
        if line[0] != '#'
    ]
    first_after_ffc = [
        int(np.argmin(np.abs(np.subtract(stamps, e['end_s'])))) for e in report.nuc_events
    ]
    assert all(
        abs(stamps[i] - e['end_s']) < 1e-5
        for i, e in zip(first_after_ffc, report.nuc_events, strict=True)
    )
    assert resets[0] == 0
    assert list(resets[1:]) == first_after_ffc
    # Between resets the count goes up by one per frame.
    steps = np.diff(depth)
    keep = np.ones(len(steps), bool)
    keep[resets[1:] - 1] = False
    np.testing.assert_allclose(steps[keep], 0.01, atol=2e-4)
    assert report.model is not None and report.model['depth']['resets'] == 1 + len(
        report.nuc_events
    )


def test_convert_depth_model_gives_a_sequence_run_slam_accepts(
    ffc_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip('pyorbslam3', reason='the orbslam3 extra is part of the test install')
    model = fx.affine(tmp_path / 'affine.onnx', width=80, height=64, gain=3.0, offset=1.0)
    seq = tmp_path / 'seq'
    argv = ['convert', 'bag', str(ffc_bag), str(seq), '--depth', 'model', '--model', str(model)]
    assert main(argv) == 0
    meta = json.loads((seq / 'thermbench.json').read_text())
    assert meta['options']['depth'] == 'model' and meta['model']['depth']['size'] == [80, 64]
    rgb = [n for n in (seq / 'rgb.txt').read_text().splitlines() if n[0] != '#']
    # Every thermal frame has predicted depth; sensor depth (15 Hz) sits beside it.
    assert len(list((seq / 'depth').glob('*.png'))) == len(rgb)
    gt = sorted((seq / 'depth_gt').glob('*.png'))
    assert 0.3 * len(rgb) < len(gt) < len(rgb)
    capsys.readouterr()
    assert main(['depth-eval', str(seq), str(seq)]) == 0
    row = capsys.readouterr().out.strip().splitlines()[-1]
    assert int(row.split()[0]) == len(gt)
    assert main(['run-slam', str(seq), '--runs', '1', '--out', str(tmp_path / 'runs')]) == 0


def test_model_options_that_cannot_work_are_one_line(
    ffc_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'seq'
    stateless = fx.affine(tmp_path / 'norefined.onnx', refined=False)
    cases = [
        (['--depth', 'model', '--model', str(tmp_path / 'nothere.onnx')], 'no such file'),
        (
            ['--depth', 'model', '--model', str(stateless), '--refine', 'model'],
            "no 'refined' output",
        ),
        (['--depth', 'model', '--model', str(stateless), '--model-provider', 'cuda'], 'cuda'),
        (['--depth', 'model', '--model', str(fx.broken(tmp_path / 'nan.onnx', 'nan'))], 'NaN'),
        (['--image', 'rgb', '--depth', 'model', '--model', str(stateless)], '--depth model'),
    ]
    for extra, needle in cases:
        assert main(['convert', 'bag', str(ffc_bag), str(out), *extra]) == 2, extra
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err, err
        assert not out.exists() and not out.with_name('seq.partial').exists()


def test_refine_model_plus_steps_applies_them_to_the_models_image(
    ffc_bag: Path, tmp_path: Path
) -> None:
    # refined = the normalised frame (fixed 21000..22000 counts), then equalize on it;
    # the offset keeps depth positive where counts fall below 21000.
    model = fx.affine(
        tmp_path / 'affine.onnx',
        width=160,
        height=128,
        offset=2.0,
        metadata={'thermbench.input': 'fixed:21000,22000', 'thermbench.max_depth': '100'},
    )
    plain, steps = tmp_path / 'plain', tmp_path / 'steps'
    for out, spec in ((plain, 'model'), (steps, 'model+equalize')):
        convert_bag(ffc_bag, out, ConvertOptions(depth='model', model=str(model), refine=spec))
    name = sorted((plain / 'rgb').iterdir())[10].name
    before = cv2.imread(str(plain / 'rgb' / name), cv2.IMREAD_UNCHANGED)
    after = cv2.imread(str(steps / 'rgb' / name), cv2.IMREAD_UNCHANGED)
    assert not np.array_equal(before, after)
    np.testing.assert_array_equal(after, cv2.equalizeHist(before))
