"""DBoW2 text vocabularies built from thermal frames, and loaded by the real ORB-SLAM3."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from orbslam_child import needs_orbslam3, run_orbslam3, thermal_frames

from thermbench.errors import InputError
from thermbench.slam.settings import orbslam3_settings
from thermbench.slam.vocabulary import (
    Vocabulary,
    build_vocabulary,
    orb_descriptors,
    read_vocabulary,
    vocabulary_text,
    write_vocabulary,
)


@pytest.fixture(scope='module')
def descriptors() -> list[np.ndarray]:
    frames = thermal_frames((320, 256), n=12, t0=0.3, dt=0.6)
    return orb_descriptors(frames.images)


@pytest.fixture(scope='module')
def vocab(descriptors: list[np.ndarray]) -> Vocabulary:
    return build_vocabulary(descriptors, k=10, levels=3, seed=0)


def test_training_frames_give_orb_descriptors(descriptors: list[np.ndarray]) -> None:
    assert len(descriptors) == 12
    assert all(d.dtype == np.uint8 and d.shape[1] == 32 for d in descriptors)
    assert sum(len(d) for d in descriptors) > 3000


def test_the_tree_is_breadth_first_with_weighted_words(vocab: Vocabulary) -> None:
    assert vocab.n_words > 500
    assert (vocab.parent < np.arange(1, vocab.n_nodes + 1)).all()  # parents come first
    depth = np.zeros(vocab.n_nodes + 1, dtype=int)
    for nid, pid in enumerate(vocab.parent, start=1):
        depth[nid] = depth[pid] + 1
    assert (np.diff(depth[1:]) >= 0).all()  # breadth-first: levels never go back up
    assert depth.max() <= 3
    children = np.bincount(vocab.parent, minlength=vocab.n_nodes + 1)
    assert children.max() <= 10
    assert (children[1:][vocab.is_leaf] == 0).all()
    assert (children[1:][~vocab.is_leaf] > 0).all()
    assert (vocab.weight[vocab.is_leaf] > 0).all()  # ORB-SLAM3 ignores zero-weight words
    assert (vocab.weight[~vocab.is_leaf] == 0).all()


def test_features_fall_into_words(vocab: Vocabulary, descriptors: list[np.ndarray]) -> None:
    words = vocab.words(descriptors[0])
    assert vocab.is_leaf[words - 1].all()
    assert len(np.unique(words)) > 100  # a frame spreads over many words
    np.testing.assert_array_equal(vocab.words(descriptors[0][:5]), words[:5])


def test_the_text_format_round_trips(vocab: Vocabulary, tmp_path: Path) -> None:
    path = tmp_path / 'voc.txt'
    write_vocabulary(vocab, path)
    text = path.read_text()
    assert text.split('\n', 1)[0] == '10 3 0 0'
    assert not text.endswith('\n')  # ORB-SLAM3 would read a trailing newline as a node
    first = text.split('\n')[1].split()
    assert len(first) == 35 and first[0] == '0' and first[1] in '01'
    back = read_vocabulary(path)
    np.testing.assert_array_equal(back.parent, vocab.parent)
    np.testing.assert_array_equal(back.is_leaf, vocab.is_leaf)
    np.testing.assert_array_equal(back.descriptor, vocab.descriptor)
    np.testing.assert_allclose(back.weight, vocab.weight, rtol=1e-12)
    assert vocabulary_text(back) == text


@pytest.mark.parametrize(
    ('body', 'message'),
    [
        ('garbage', r'voc.txt:1: expected "k L scoring weighting"'),
        ('1 2 0 0\n' + '0 1 ' + '0 ' * 32 + '1.0', 'out of range'),
        ('10 2 0 0\n0 1 1 2 3 1.0', 'voc.txt:2: expected 35 fields'),
        ('10 2 0 0\n3 1 ' + '0 ' * 32 + '1.0', 'parent 3 is not an earlier node'),
        ('10 2 0 0\n0 1 ' + '0 ' * 32 + '0.0', 'must be > 0'),
        ('10 2 0 0\n0 1 ' + '0 ' * 31 + '300 1.0', '0..255'),
        ('10 2 0 0\n0 0 ' + '0 ' * 32 + '0.0', 'no words'),
    ],
)
def test_a_malformed_vocabulary_is_refused(tmp_path: Path, body: str, message: str) -> None:
    # ORB-SLAM3 segfaults on a file like these; reading it first turns that into a message.
    path = tmp_path / 'voc.txt'
    path.write_text(body)
    with pytest.raises(InputError, match=message):
        read_vocabulary(path)


def test_building_refuses_what_orbslam3_cannot_load(descriptors: list[np.ndarray]) -> None:
    with pytest.raises(InputError, match='2 <= k <= 20'):
        build_vocabulary(descriptors, k=1, levels=2)
    with pytest.raises(InputError, match='use more frames'):
        build_vocabulary([descriptors[0][:3]], k=10, levels=2)


def test_identical_descriptors_make_one_word() -> None:
    same = np.tile(np.arange(32, dtype=np.uint8), (50, 1))
    other = same.copy()
    other[:, 0] ^= 0xFF
    vocab = build_vocabulary([np.concatenate([same, other])], k=4, levels=3)
    assert vocab.n_words == 2
    assert vocab.n_nodes == 2


@needs_orbslam3
def test_orbslam3_loads_the_vocabulary_and_tracks_with_it(
    vocab: Vocabulary, tmp_path: Path
) -> None:
    path = tmp_path / 'voc.txt'
    write_vocabulary(vocab, path)
    frames = thermal_frames((320, 256), n=2)
    settings = tmp_path / 'orbslam3.yaml'
    settings.write_text(orbslam3_settings(frames.camera, fps=30))
    result = run_orbslam3(path, settings, frames, tmp_path / 'run')
    assert result.returncode == 0, result.output[-2000:]
    assert 'Vocabulary loaded!' in result.output
    assert result.report is not None
    assert result.report['load_s'] < 30
    state, points = result.report['states'][0]
    assert state == 'OK'  # RGB-D initialises on the first frame with > 500 features
    assert points > 100


def test_a_big_vocabulary_is_checked_on_a_sample(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from thermbench.slam import vocabulary as voc

    shipped = voc.default_vocabulary()
    monkeypatch.setattr(voc, 'FULL_CHECK_BYTES', 1000)
    voc.check_vocabulary(shipped)  # well-formed: passes on its first 2000 nodes
    lines = shipped.read_text().split('\n')
    lines[7] = '0 1 12 34'
    bad = tmp_path / 'bad.txt'
    bad.write_text('\n'.join(lines))
    with pytest.raises(InputError, match=r'bad\.txt:8'):
        voc.check_vocabulary(bad)


def test_the_shipped_vocabulary_is_sound_and_only_it_skips_the_parse(tmp_path: Path) -> None:
    import hashlib

    from thermbench.slam import vocabulary as voc

    shipped = voc.default_vocabulary()
    voc.read_vocabulary(shipped)  # what check_vocabulary no longer parses each session
    assert hashlib.sha256(shipped.read_bytes()).hexdigest() == voc.SHIPPED_SHA256
    lines = shipped.read_text().split('\n')
    lines[7] = '0 1 12 34'  # one line off: another digest, parsed, refused
    changed = tmp_path / 'changed.txt'
    changed.write_text('\n'.join(lines))
    with pytest.raises(InputError, match=r'changed\.txt:8'):
        voc.check_vocabulary(changed)
