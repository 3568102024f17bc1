"""The train extra: networks, losses, data, training, resume and the ONNX export contract."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip('torch')
onnx = pytest.importorskip('onnx')
ort = pytest.importorskip('onnxruntime')

from thermbench.cli import train as train_cli  # noqa: E402
from thermbench.errors import InputError, ThermbenchError  # noqa: E402
from thermbench.train.card import bundle  # noqa: E402
from thermbench.train.config import (  # noqa: E402
    ENCODERS,
    RECURRENTS,
    LossWeights,
    ModelConfig,
    config_from_dict,
)
from thermbench.train.data import (  # noqa: E402
    Augment,
    ClipSampler,
    load_sequence,
    make_training_sequences,
    minmax,
    split_at_gaps,
)
from thermbench.train.export import compare_rollout, export_onnx  # noqa: E402
from thermbench.train.losses import (  # noqa: E402
    depth_loss,
    ordering_loss,
    silog_loss,
    smoothness_loss,
    ssim_loss,
)
from thermbench.train.models import TRefNet, build_model, count_parameters  # noqa: E402
from thermbench.train.trainer import evaluate, load_checkpoint, train  # noqa: E402

torch.set_num_threads(1)  # small tensors; a second thread only waits on the first


@pytest.fixture(autouse=True)
def _seeded() -> None:
    """Every test draws the same random tensors, run alone or in the suite."""
    torch.manual_seed(0)


SIZE = (64, 48)  # (width, height) of the tiny test sequence


@pytest.fixture(scope='module')
def tiny_sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('sim')
    (seq,) = make_training_sequences(
        out,
        scenarios=['bright_line'],
        seeds=[100],
        duration_s=1.5,
        thermal_size=SIZE,
        color_size=(64, 48),
    )
    return seq


def _tiny_config(seq: Path, out: Path, *, steps: int) -> dict[str, object]:
    return {
        'model': {
            'encoder': 'resnet8',
            'recurrent': 'reservoir',
            'width': 0.25,
            'decoder_width': 0.25,
            'trn_channels': 4,
            'height': SIZE[1],
            'width_px': SIZE[0],
        },
        'data': {'sequences': [str(seq)], 'val_sequences': [str(seq)]},
        'optim': {'batch': 2, 'clip_length': 3, 'steps': steps, 'warmup': 1},
        'train': {'output': str(out), 'log_every': 1, 'val_every': 2, 'checkpoint_every': 2},
    }


# --- models --------------------------------------------------------------------------


@pytest.mark.parametrize('encoder', ENCODERS)
@pytest.mark.parametrize('recurrent', RECURRENTS)
def test_every_encoder_and_recurrent_block_builds_and_runs(encoder: str, recurrent: str) -> None:
    cfg = ModelConfig(encoder=encoder, recurrent=recurrent, height=SIZE[1], width_px=SIZE[0])  # type: ignore[arg-type]
    model = build_model(cfg).eval()
    states = model.initial_state(2)
    with torch.no_grad():
        depth, refined, *new = model(torch.rand(2, 1, SIZE[1], SIZE[0]), *states)
    assert depth.shape == refined.shape == (2, 1, SIZE[1], SIZE[0])
    assert float(depth.min()) >= cfg.min_depth
    assert float(depth.max()) <= cfg.max_depth
    assert 0.0 <= float(refined.min()) <= float(refined.max()) <= 1.0
    assert len(new) == len(states) == len(model.state_names)
    assert all(a.shape == b.shape for a, b in zip(new, states, strict=True))


def test_no_trn_drops_the_refined_output() -> None:
    model = build_model(ModelConfig(trn=False, recurrent='none', height=48, width_px=64))
    with torch.no_grad():
        out = model(torch.rand(1, 1, 48, 64))
    assert len(out) == 1


def _room_with_a_hot_object() -> torch.Tensor:
    """A (1, 1, 48, 64) min-max frame: a textured room in 4 % of the range, a hot block."""
    g = torch.Generator().manual_seed(3)
    frame = 0.02 + 0.04 * torch.rand(1, 1, 48, 64, generator=g)
    frame[..., 10:20, 40:56] = 1.0
    return frame


def test_trefnet_equalisation_spreads_a_narrow_room_over_the_grey_scale() -> None:
    frame = _room_with_a_hot_object()
    plain, equalised = TRefNet(4), TRefNet(4, bins=256)
    with torch.no_grad():
        a, b = plain(frame), equalised(frame)
    room = torch.ones_like(frame, dtype=torch.bool)
    room[..., 10:20, 40:56] = False
    # The sigmoid stretch leaves the room a few grey levels; equalisation gives it most of
    # the scale (as cv2.equalizeHist would) and keeps the hot block the brightest.
    assert float(a[room].std()) * 255 < 2.0
    assert float(b[room].std()) * 255 > 40.0
    assert float(b[~room].min()) >= float(b[room].max())
    assert 0.0 <= float(b.min()) <= float(b.max()) <= 1.0
    # A monotonic tone curve: brighter input is never darker output.
    order = torch.argsort(frame.flatten())
    assert bool((torch.diff(b.flatten()[order]) >= -1e-6).all())


def test_trefnet_equalisation_is_differentiable_and_caps_its_gain() -> None:
    frame = _room_with_a_hot_object().requires_grad_(True)
    net = TRefNet(4, bins=64)
    net(frame).sum().backward()  # type: ignore[no-untyped-call]
    assert frame.grad is not None
    assert float(frame.grad.abs().sum()) > 0
    grads = [p.grad for p in net.parameters()]
    assert all(g is not None for g in grads)
    capped = TRefNet(4, bins=256, max_gain=2.0)
    with torch.no_grad():
        out = capped(frame.detach())
    # A slope of at most 2: the room's 4 % of the input range gets at most 8 % of the output.
    room = out[..., 30:, :20]
    assert float(room.max() - room.min()) <= 2.0 * 0.04 + 0.02


def test_config_rejects_too_few_equalisation_bins() -> None:
    with pytest.raises(InputError, match='trn_bins'):
        config_from_dict({'model': {'trn_bins': 2}})
    assert config_from_dict({'model': {'trn_bins': 0}}).model.trn_bins == 0


def test_reservoir_recurrent_part_has_about_50k_parameters() -> None:
    model = build_model(ModelConfig(encoder='efficientnet_b0', recurrent='reservoir'))
    assert model.rb is not None
    n = count_parameters(model.rb)
    assert 40_000 <= n <= 60_000
    # The reservoir itself is fixed: only the projection and readout train.
    fixed = model.rb.w_in.numel() + model.rb.w_rec.numel()
    assert count_parameters(model.rb, trainable_only=True) == n - fixed


def test_the_recurrent_state_carries_information_between_frames() -> None:
    model = build_model(ModelConfig(recurrent='reservoir', height=48, width_px=64)).eval()
    x = torch.rand(1, 1, 48, 64)
    with torch.no_grad():
        first = model(x, *model.initial_state())
        second = model(x, *first[2:])
    assert not torch.equal(first[0], second[0])


# --- losses --------------------------------------------------------------------------


def test_silog_is_zero_for_the_truth_and_sqrt_one_minus_lambda_log_c_for_a_scaled_one() -> None:
    gt = torch.rand(1, 1, 8, 8, generator=torch.Generator().manual_seed(0)) * 5 + 0.5
    mask = torch.ones_like(gt)
    assert float(silog_loss(gt, gt, mask)) < 1e-5
    lam, c = 0.85, 2.0
    expected = math.sqrt(1 - lam) * math.log(c)
    assert float(silog_loss(gt * c, gt, mask, lam=lam)) == pytest.approx(expected, rel=1e-4)
    # with lam = 1 it is scale-invariant indeed, up to float32 rounding: the variance of a
    # constant log ratio (0.69) cancels to ~1e-8 and its square root leaves ~1e-4
    assert float(silog_loss(gt * c, gt, mask, lam=1.0)) < 1e-3


def test_holes_do_not_count_in_any_loss() -> None:
    gt = torch.rand(1, 1, 16, 16) * 5 + 0.5
    gt[..., :4, :] = 0.0  # a hole band
    pred = gt.clone()
    pred[..., :4, :] = 1.0
    other = pred.clone()
    other[..., :4, :] = 9.0  # differs only inside the hole
    image = torch.rand(1, 1, 16, 16)
    w = LossWeights(smoothness=0.0)
    a, _ = depth_loss(pred, gt, image, w, generator=torch.Generator().manual_seed(0))
    b, _ = depth_loss(other, gt, image, w, generator=torch.Generator().manual_seed(0))
    assert float(a) == pytest.approx(float(b), abs=1e-6)


def test_ssim_is_zero_for_identical_depth_and_grows_with_distortion() -> None:
    gt = torch.rand(1, 1, 16, 16) * 5 + 0.5
    mask = torch.ones_like(gt)
    assert float(ssim_loss(gt, gt, mask)) < 1e-6
    noisy = gt + torch.randn_like(gt)
    assert float(ssim_loss(noisy, gt, mask)) > 0.01


def test_ordering_loss_prefers_the_right_order() -> None:
    gt = torch.linspace(1, 5, 64).reshape(1, 1, 8, 8)
    mask = torch.ones_like(gt)
    right = ordering_loss(gt, gt, mask, generator=torch.Generator().manual_seed(0))
    wrong = ordering_loss(6 - gt, gt, mask, generator=torch.Generator().manual_seed(0))
    assert float(right) < float(wrong)


def test_smoothness_is_zero_for_constant_depth_and_weaker_across_image_edges() -> None:
    image = torch.zeros(1, 1, 8, 8)
    assert float(smoothness_loss(torch.full((1, 1, 8, 8), 3.0), image)) == 0.0
    step = torch.ones(1, 1, 8, 8)
    step[..., 4:] = 2.0
    edge = torch.zeros(1, 1, 8, 8)
    edge[..., 4:] = 1.0  # the image has an edge where the depth steps
    assert float(smoothness_loss(step, edge)) < float(smoothness_loss(step, image))


# --- data ----------------------------------------------------------------------------


def test_minmax_maps_each_frame_to_zero_one() -> None:
    raw = np.stack([np.arange(12, dtype=np.float32).reshape(3, 4) * k + 7000 for k in (1, 5)])
    out = minmax(raw)
    assert out.min(axis=(1, 2)).tolist() == [0.0, 0.0]
    assert out.max(axis=(1, 2)).tolist() == [1.0, 1.0]


def test_split_at_gaps_cuts_at_an_ffc_freeze() -> None:
    t = np.array([0.0, 0.066, 0.133, 0.6, 0.666, 0.733])
    assert split_at_gaps(t) == [(0, 3), (3, 6)]


def test_training_seeds_must_not_be_the_test_seed(tmp_path: Path) -> None:
    with pytest.raises(InputError, match='held-out'):
        make_training_sequences(tmp_path, scenarios=['bright_line'], seeds=[0])


def test_held_out_seeds_are_refused_for_training_and_validation(tmp_path: Path) -> None:
    with pytest.raises(InputError, match='held out for evaluation'):
        make_training_sequences(tmp_path, scenarios=['bright_line'], seeds=[100, 705])
    assert not list(tmp_path.iterdir())  # refused before anything was rendered
    for key in ('seeds', 'val_seeds'):
        with pytest.raises(InputError, match=rf'\[data.simulate\] {key}: seeds \[719\]'):
            config_from_dict({'data': {'simulate': {key: [719]}}})


def test_hires_and_ffc_variants_are_cached_apart_and_resized_on_load(tmp_path: Path) -> None:
    dirs = make_training_sequences(
        tmp_path,
        scenarios=['bright_line'],
        seeds=[100, 101],
        duration_s=1.5,
        thermal_size=SIZE,
        color_size=(64, 48),
        hires_seeds=(101,),
        ffc_intervals_s=(60.0, 0.5),
    )
    assert [d.name for d in dirs] == ['bright_line_s100_ffc60', 'bright_line_s101_2x_ffc0.5']
    small, large = (load_sequence(d) for d in dirs)
    assert small.size == SIZE
    assert large.size == (2 * SIZE[0], 2 * SIZE[1])
    assert load_sequence(dirs[1], size=SIZE).size == SIZE
    assert len(large.segments) > len(small.segments)  # FFC freezes every 0.5 s


def test_stripes_add_a_fixed_column_and_row_pattern_and_blur_softens() -> None:
    rng = np.random.default_rng(0)
    raw = np.tile(np.linspace(0, 1000, 64, dtype=np.float32), (3, 48, 1))
    depth = np.ones_like(raw)
    plain = Augment(gain=0, offset=0, gradient=0, noise=0, hflip=False)
    out, _ = plain.apply(raw, depth, rng)
    np.testing.assert_allclose(out, raw)
    striped = Augment(gain=0, offset=0, gradient=0, noise=0, hflip=False, stripes=0.05)
    diff = striped.apply(raw, depth, np.random.default_rng(1))[0] - raw
    assert np.ptp(diff, axis=0).max() < 1e-3  # the same pattern in every frame of the clip
    assert diff[0].mean(axis=0).std() > 1.0  # columns differ
    assert diff[0].mean(axis=1).std() > 1.0  # rows differ
    step = np.zeros((1, 48, 64), np.float32)
    step[..., 32:] = 1000.0
    blurred, _ = Augment(gain=0, offset=0, gradient=0, noise=0, hflip=False, blur=3.0).apply(
        step, step[:1], np.random.default_rng(2)
    )
    assert 0 < blurred[0, 24, 31] < 1000.0


def test_sequence_clips_are_normalised_and_holes_stay_zero(tiny_sequence: Path) -> None:
    seq = load_sequence(tiny_sequence)
    assert seq.size == SIZE
    assert (seq.depth_m == 0).any()
    assert float(np.median(seq.depth_m[seq.depth_m > 0])) > 0.3  # metres, not mm
    sampler = ClipSampler([seq], length=3, augment=Augment(), seed=1)
    thermal, depth = sampler.batch(2)
    assert thermal.shape == depth.shape == (2, 3, 1, SIZE[1], SIZE[0])
    assert float(thermal.min()) == 0.0
    assert float(thermal.max()) == 1.0


# --- config --------------------------------------------------------------------------


def test_config_rejects_unknown_keys_and_encoders() -> None:
    with pytest.raises(InputError, match='unknown keys'):
        config_from_dict({'optim': {'stpes': 3}})
    with pytest.raises(InputError, match='encoder'):
        config_from_dict({'model': {'encoder': 'vgg16'}})


def test_missing_torch_is_one_line_naming_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(train_cli.importlib.util, 'find_spec', lambda name: None)
    with pytest.raises(ThermbenchError, match=r'pip install -e \.\[train\]'):
        train_cli._need_torch('train')


# --- training, resume, export ----------------------------------------------------------


def test_train_resume_export_and_onnx_matches_pytorch_over_a_rollout(
    tiny_sequence: Path, tmp_path: Path
) -> None:
    out = tmp_path / 'run'
    cfg = config_from_dict(_tiny_config(tiny_sequence, out, steps=2))
    result = train(cfg)
    assert result.steps == 2
    assert result.last.is_file()
    assert result.best.is_file()
    assert result.val is not None
    assert math.isfinite(result.val['abs_rel'])
    with pytest.raises(InputError, match='--resume'):
        train(cfg)
    more = config_from_dict(_tiny_config(tiny_sequence, out, steps=4))
    assert train(more, resume=True).steps == 4
    assert len((out / 'log.jsonl').read_text().splitlines()) == 4

    model, ckpt = load_checkpoint(result.last)
    assert ckpt['step'] == 4
    onnx_path = export_onnx(model, tmp_path / 'm.onnx', config=ckpt['config'])
    assert not list(tmp_path.glob('*.data'))  # one file, weights inside

    proto = onnx.load(str(onnx_path))
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta['thermbench.input'] == 'minmax'
    assert meta['thermbench.output'] == 'depth'
    assert float(meta['thermbench.max_depth']) == 10.0
    assert float(meta['thermbench.min_depth']) == 0.1
    assert json.loads(meta['thermbench.config'])['model']['encoder'] == 'resnet8'
    sess = ort.InferenceSession(str(onnx_path), providers=['CPUExecutionProvider'])
    ins = {i.name: i.shape for i in sess.get_inputs()}
    outs = {o.name: o.shape for o in sess.get_outputs()}
    assert ins['thermal'] == [1, 1, SIZE[1], SIZE[0]]
    assert outs['depth'] == outs['refined'] == [1, 1, SIZE[1], SIZE[0]]
    state_in = sorted(n.removeprefix('state_in_') for n in ins if n != 'thermal')
    state_out = sorted(n.removeprefix('state_out_') for n in outs if n.startswith('state_out_'))
    assert state_in == state_out == ['lif_r', 'lif_v']
    for name in state_in:
        assert ins[f'state_in_{name}'] == outs[f'state_out_{name}']

    seq = load_sequence(tiny_sequence)
    diff = compare_rollout(model, onnx_path, minmax(seq.raw[:8]))
    assert diff < 1e-4
    assert evaluate(model, [seq])[seq.name].images > 0

    card = bundle(result.last, 'tiny', tmp_path / 'models', tests=[tiny_sequence])
    assert card.max_diff < 1e-4
    assert card.fps > 0
    # The ONNX file scores as the network does.
    torch_abs_rel = evaluate(model, [seq])[seq.name].abs_rel
    assert card.metrics[seq.name].abs_rel == pytest.approx(torch_abs_rel, abs=1e-4)
    assert '| bright_line_s100 |' in card.card.read_text()


def test_init_starts_from_a_checkpoint_and_refuses_another_network(
    tiny_sequence: Path, tmp_path: Path
) -> None:
    base = train(config_from_dict(_tiny_config(tiny_sequence, tmp_path / 'base', steps=2)))
    # The equalisation stage has no parameters: a network trained without it fine-tunes
    # with it.
    tuned = _tiny_config(tiny_sequence, tmp_path / 'tuned', steps=1)
    tuned['model']['trn_bins'] = 32  # type: ignore[index]
    tuned['optim']['lr'] = 0.0  # type: ignore[index]
    tuned['optim']['warmup'] = 0  # type: ignore[index]
    tuned['train']['init'] = str(base.best)  # type: ignore[index]
    result = train(config_from_dict(tuned))
    before, _ = load_checkpoint(base.best)
    after, ckpt = load_checkpoint(result.last)
    assert ckpt['init'] == str(base.best)
    assert after.config.trn_bins == 32
    # lr 0: the weights are the base's (BatchNorm's running statistics still move).
    after_params = dict(after.named_parameters())
    for name, a in before.named_parameters():
        assert torch.equal(a, after_params[name]), name
    other = _tiny_config(tiny_sequence, tmp_path / 'other', steps=1)
    other['model']['encoder'] = 'mobilenet'  # type: ignore[index]
    other['train']['init'] = str(base.best)  # type: ignore[index]
    with pytest.raises(InputError, match='does not match'):
        train(config_from_dict(other))
    assert not (tmp_path / 'other').exists()  # nothing half-written


def test_freeze_holds_parts_at_init_while_the_rest_trains(
    tiny_sequence: Path, tmp_path: Path
) -> None:
    base = train(config_from_dict(_tiny_config(tiny_sequence, tmp_path / 'base', steps=2)))
    tuned = _tiny_config(tiny_sequence, tmp_path / 'tuned', steps=3)
    tuned['train']['init'] = str(base.best)  # type: ignore[index]
    tuned['train']['freeze'] = ['trn', 'encoder']  # type: ignore[index]
    result = train(config_from_dict(tuned))
    before = torch.load(base.best, weights_only=False)['model_state']
    after = torch.load(result.last, weights_only=False)['model_state']
    frozen = [k for k in before if k.startswith(('trnet.', 'encoder.'))]
    # Weights and BatchNorm statistics (running means, variances, batch counts) alike.
    assert any('running_mean' in k for k in frozen)
    for k in frozen:
        assert torch.equal(before[k], after[k]), k
    moved = [k for k in before if k not in frozen and not torch.equal(before[k], after[k])]
    assert any(k.startswith('head.') for k in moved)
    assert any(k.startswith('rb.') for k in moved)


@pytest.mark.parametrize(
    ('freeze', 'model', 'match'),
    [
        (['trefnet'], {}, r"freeze \['trefnet'\]: this network has no such part; use some of trn"),
        (['trn'], {'trn': False}, r"freeze \['trn'\].*use some of encoder, recurrent, decoder$"),
        (['recurrent'], {'recurrent': 'none'}, 'no such part'),
        ('trn', {}, 'give a list'),
        (['trn', 'encoder', 'recurrent', 'decoder'], {}, 'nothing would be trained'),
    ],
)
def test_config_refuses_a_freeze_of_no_part_or_of_every_part(
    freeze: object, model: dict[str, object], match: str
) -> None:
    data = _tiny_config(Path('seq'), Path('out'), steps=1)
    data['model'].update(model)  # type: ignore[attr-defined]
    data['train']['freeze'] = freeze  # type: ignore[index]
    with pytest.raises(InputError, match=match):
        config_from_dict(data)


def test_an_equalising_model_exports_and_matches_pytorch(tmp_path: Path) -> None:
    cfg = ModelConfig(
        encoder='resnet8',
        recurrent='convgru',
        width=0.25,
        decoder_width=0.25,
        trn_channels=4,
        trn_bins=64,
        height=48,
        width_px=64,
        gru_channels=8,
    )
    model = build_model(cfg).eval()
    path = export_onnx(model, tmp_path / 'eq.onnx')
    frames = minmax(np.random.default_rng(1).random((5, 48, 64)).astype(np.float32) ** 4)
    assert compare_rollout(model, path, frames) < 1e-4


def test_export_cli_without_refined_for_no_trn(tmp_path: Path) -> None:
    model = build_model(ModelConfig(trn=False, recurrent='convgru', height=48, width_px=64))
    ckpt = tmp_path / 'c.pt'
    torch.save({'model_config': model.config.to_dict(), 'model_state': model.state_dict()}, ckpt)
    args = argparse.Namespace(
        checkpoint=ckpt, output=tmp_path / 'n.onnx', check_frames=5, fps=False, force=False
    )
    assert train_cli.run_export(args) == 0
    sess = ort.InferenceSession(str(tmp_path / 'n.onnx'), providers=['CPUExecutionProvider'])
    assert [o.name for o in sess.get_outputs()] == ['depth', 'state_out_gru_h']


def test_export_cli_refuses_a_missing_checkpoint(tmp_path: Path) -> None:
    args = argparse.Namespace(
        checkpoint=tmp_path / 'none.pt', output=tmp_path / 'n.onnx', check_frames=5, fps=False
    )
    with pytest.raises(InputError, match='no such checkpoint'):
        train_cli.run_export(args)


def test_train_cli_refuses_a_missing_init_checkpoint(tmp_path: Path) -> None:
    args = argparse.Namespace(
        config=tmp_path / 'c.toml',
        resume=False,
        steps=None,
        output=None,
        export=None,
        init=tmp_path / 'none.pt',
    )
    with pytest.raises(InputError, match=r'none\.pt: no such checkpoint \(--init\)'):
        train_cli.run_train(args)
