"""``thermbench vocab build|check`` and the vocabulary thermbench ships."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from orbslam_child import needs_orbslam3, run_orbslam3, thermal_frames

from thermbench.cli import main as cli_main
from thermbench.errors import InputError
from thermbench.slam import vocabulary
from thermbench.slam.settings import orbslam3_settings
from thermbench.slam.vocabulary import (
    DEFAULT_VOCABULARY,
    ENV_VOCABULARY,
    default_vocabulary,
    read_vocabulary,
    training_images,
)

SMALL = ['--k', '4', '--levels', '2']


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = cli_main.main(['vocab', *argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope='module')
def sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A TUM-like sequence of six refined simulated frames: rgb/ and rgb.txt."""
    seq = tmp_path_factory.mktemp('vocab') / 'seq'
    (seq / 'rgb').mkdir(parents=True)
    frames = thermal_frames((320, 256), n=6, t0=0.3, dt=0.5)
    lines = ['# color images', '# file', '# timestamp filename']
    for stamp, image in zip(frames.stamps, frames.images, strict=True):
        name = f'rgb/{stamp:.6f}.png'
        cv2.imwrite(str(seq / name), image)
        lines.append(f'{stamp:.6f} {name}')
    (seq / 'rgb.txt').write_text('\n'.join(lines) + '\n')
    return seq


def test_build_from_a_sequence_writes_a_vocabulary_check_accepts(
    sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'voc.txt'
    code, stdout, err = run(['build', str(sequence), '-o', str(out), *SMALL], capsys)
    assert code == 0, err
    assert stdout.startswith(f'wrote {out}: k=4 L=2, ') and 'from 6 frames' in stdout
    vocab = read_vocabulary(out)
    assert (vocab.k, vocab.levels) == (4, 2)
    assert 4 < vocab.n_words <= 16
    assert not list(tmp_path.glob('.*'))  # no temporary file left
    code, stdout, _ = run(['check', str(out)], capsys)
    assert code == 0
    assert f'k=4 L=2 scoring=0 weighting=0, {vocab.n_nodes} nodes, {vocab.n_words} words' in stdout


def test_the_same_seed_builds_the_same_file_from_files_folders_and_sequences(
    sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    files = sorted((sequence / 'rgb').glob('*.png'))
    a, b = tmp_path / 'a.txt', tmp_path / 'b.txt'
    assert run(['build', str(sequence / 'rgb'), '-o', str(a), *SMALL], capsys)[0] == 0
    assert run(['build', *map(str, files), '-o', str(b), *SMALL], capsys)[0] == 0
    assert a.read_text() == b.read_text()


def test_every_and_max_frames_thin_the_training_frames(sequence: Path) -> None:
    all_frames = training_images([sequence])
    assert len(all_frames) == 6
    assert training_images([sequence], every=2) == all_frames[::2]
    assert training_images([sequence, sequence / 'rgb', all_frames[0]]) == all_frames  # once each
    spread = training_images([sequence], max_frames=3)
    assert spread == [all_frames[0], all_frames[2], all_frames[5]]  # both ends kept


def test_an_existing_output_is_refused_without_force_and_replaced_with_it(
    sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'voc.txt'
    out.write_text('keep me')
    code, _, err = run(['build', str(sequence), '-o', str(out), *SMALL], capsys)
    assert code == 2
    assert err.strip().endswith('exists; pass --force to replace it')
    assert out.read_text() == 'keep me'
    code, _, _ = run(['build', str(sequence), '-o', str(out), *SMALL, '--force'], capsys)
    assert code == 0
    assert read_vocabulary(out).k == 4


def test_a_build_that_fails_leaves_the_old_file_and_nothing_partial(
    sequence: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    out = tmp_path / 'voc.txt'
    out.write_text('keep me')

    def broken(path: Path) -> None:
        msg = f'{path}: simulated failure'
        raise InputError(msg)

    monkeypatch.setattr(vocabulary, 'read_vocabulary', broken)  # as the CLI finds it
    code, _, err = run(['build', str(sequence), '-o', str(out), *SMALL, '--force'], capsys)
    assert code == 2 and 'simulated failure' in err
    assert out.read_text() == 'keep me'
    assert list(tmp_path.iterdir()) == [out]


def _bad_image(tmp_path: Path, kind: str) -> Path:
    folder = tmp_path / kind
    folder.mkdir()
    if kind == 'garbage':
        (folder / 'frame.png').write_bytes(b'not a png at all')
    elif kind == 'raw16':
        cv2.imwrite(str(folder / 'frame.png'), np.full((64, 80), 21000, np.uint16))
    elif kind == 'blank':
        for i in range(3):
            cv2.imwrite(str(folder / f'{i}.png'), np.zeros((64, 80), np.uint8))
    return folder


@pytest.mark.parametrize(
    ('make', 'extra', 'message'),
    [
        ('empty', [], 'no images found in'),
        ('garbage', [], 'frame.png: cannot decode it as an image'),
        ('raw16', [], 'frame.png: is 16-bit; train on the refined 8-bit frames'),
        ('blank', [], 'no ORB features in any of the 3 frames'),
        ('missing', [], 'missing does not exist'),
        ('seq', ['--k', '1'], '--k 1: ORB-SLAM3 loads vocabularies with 2 <= k <= 20'),
        ('seq', ['--levels', '0'], '--levels 0: ORB-SLAM3 loads vocabularies with 1 <= L'),
        ('seq', ['--every', '0'], '--every 0: must be 1 or more'),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    sequence: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    make: str,
    extra: list[str],
    message: str,
) -> None:
    if make == 'seq':
        source = sequence
    elif make == 'missing':
        source = tmp_path / 'missing'
    elif make == 'empty':
        source = tmp_path / 'empty'
        source.mkdir()
    else:
        source = _bad_image(tmp_path, make)
    out = tmp_path / 'voc.txt'
    code, stdout, err = run(['build', str(source), '-o', str(out), *SMALL, *extra], capsys)
    assert code == 2
    assert stdout == ''
    assert err.count('\n') == 1 and err.startswith('thermbench vocab: error: ')
    assert message in err
    assert not out.exists()


def test_a_vocabulary_with_zero_weight_words_is_refused(
    sequence: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real = vocabulary.build_vocabulary

    def unweighted(*args: object, **kwargs: object) -> vocabulary.Vocabulary:
        built = real(*args, **kwargs)  # type: ignore[arg-type]
        weight = built.weight.copy()
        weight[np.flatnonzero(built.is_leaf)[0]] = 0.0  # as plain idf gives a ubiquitous word
        return replace(built, weight=weight)

    monkeypatch.setattr(vocabulary, 'build_vocabulary', unweighted)
    out = tmp_path / 'voc.txt'
    code, _, err = run(['build', str(sequence), '-o', str(out), *SMALL], capsys)
    assert code == 2
    assert 'would have zero weight' in err
    assert not out.exists()


def test_check_refuses_a_malformed_vocabulary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / 'voc.txt'
    bad.write_text('10 2 0 0\n0 1 ' + '0 ' * 32 + '0.0')
    code, _, err = run(['check', str(bad)], capsys)
    assert code == 2
    assert 'must be > 0' in err and err.count('\n') == 1


def test_the_shipped_vocabulary_is_k10_l4_and_well_formed(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv(ENV_VOCABULARY, raising=False)
    path = default_vocabulary()
    assert path.name == DEFAULT_VOCABULARY
    assert path.parent.parts[-3:] == ('thermbench', 'data', 'vocabulary')
    vocab = read_vocabulary(path)
    assert (vocab.k, vocab.levels) == (10, 4)
    assert vocab.n_words > 5000
    code, stdout, _ = run(['check'], capsys)  # no argument: the default vocabulary
    assert code == 0 and stdout.startswith(f'{path}: k=10 L=4')


def test_the_environment_variable_overrides_the_shipped_vocabulary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    mine = tmp_path / 'mine.txt'
    mine.write_text('x')
    monkeypatch.setenv(ENV_VOCABULARY, str(mine))
    assert default_vocabulary() == mine
    monkeypatch.setenv(ENV_VOCABULARY, str(tmp_path / 'gone.txt'))
    with pytest.raises(InputError, match=f'{ENV_VOCABULARY}=.*gone.txt is not a file'):
        default_vocabulary()


@needs_orbslam3
def test_orbslam3_loads_the_shipped_vocabulary_fast_and_tracks_with_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(ENV_VOCABULARY, raising=False)
    frames = thermal_frames((320, 256), n=2)
    settings = tmp_path / 'orbslam3.yaml'
    settings.write_text(orbslam3_settings(frames.camera, fps=30))
    result = run_orbslam3(default_vocabulary(), settings, frames, tmp_path / 'run')
    assert result.returncode == 0, result.output[-2000:]
    assert 'Vocabulary loaded!' in result.output
    assert result.report is not None
    assert result.report['load_s'] < 1.0  # measured 0.1 s; the 139 MB ORBvoc.txt takes ~10 s
    assert [state for state, _ in result.report['states']] == ['OK', 'OK']
