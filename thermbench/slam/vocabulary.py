"""ORB vocabularies in the DBoW2 text format that ORB-SLAM3 loads, built from frames.

ORB-SLAM3 needs a bag-of-words vocabulary before it tracks a single frame. The usual
``ORBvoc.txt`` (139 MB, trained on visible-light images) cannot be downloaded here and
describes the wrong kind of image anyway, so thermbench builds its own from thermal frames:
ORB descriptors (OpenCV's ORB uses the same 256-bit rBRIEF pattern as ORB-SLAM3's
extractor), clustered into a tree by hierarchical k-medians in Hamming space, with
inverse-document-frequency weights.

The text format, as ``TemplatedVocabulary::loadFromTextFile`` reads it::

    k L scoring weighting                  e.g. "10 4 0 0" (L1 scoring, TF-IDF weighting)
    parent is_leaf d0 ... d31 weight       one line per node except the root (id 0),
    ...                                    in breadth-first order: node i is line i

Two properties of ORB-SLAM3's loader shape what this module writes:

- Every word needs a weight above zero. Features that fall into a zero-weight word are
  left out of the feature vector ORB-SLAM3 matches by, so a vocabulary whose words all
  appear in every training frame (plain idf = log(N/N) = 0) tracks nothing. The idf here
  is smoothed, ``log((N + 1) / (n + 0.5))``, which is positive for every word.
- The loader loops on ``!eof()``, so a trailing newline adds an empty node under the root;
  the file is therefore written without one.

Training frames come from image files, folders of images or TUM sequences
(``training_images``), read as the 8-bit images ORB-SLAM3 will see (``read_training_image``).
thermbench ships one vocabulary built this way from simulated thermal frames
(``default_vocabulary``, ``thermbench/data/vocabulary/README.md`` says how it was made).

Deliberately not here: the binary vocabulary format, refining raw thermal frames for
training (convert them first, ``thermbench convert``), and a ``thermbench vocab`` command
(``thermbench.cli.vocab`` wires this module up).
"""

from __future__ import annotations

import hashlib
import math
import os
from collections import deque
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import numpy.typing as npt

from thermbench.errors import InputError, SettingsError, ThermbenchError
from thermbench.io.paths import write_atomic
from thermbench.slam.frames import list_frames, listing_name

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

U8 = npt.NDArray[np.uint8]
U64 = npt.NDArray[np.uint64]

#: Environment variable naming the vocabulary to use instead of the shipped one.
ENV_VOCABULARY = 'THERMBENCH_VOCABULARY'
#: The shipped vocabulary, under ``thermbench/data/vocabulary/``.
DEFAULT_VOCABULARY = 'thermbench_k10L4.txt'
#: Image files ``training_images`` picks out of folders.
IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.tif', '.tiff', '.bmp', '.pgm', '.ppm')

#: Bytes in an ORB descriptor (DBoW2's ``FORB::L``).
DESCRIPTOR_BYTES = 32
#: DBoW2's ``ScoringType`` L1_NORM and ``WeightingType`` TF_IDF, what ORBvoc.txt uses.
L1_NORM = 0
TF_IDF = 0


@dataclass(frozen=True)
class Vocabulary:
    """A vocabulary tree; node ``i`` (1-based, breadth-first) is row ``i - 1``.

    Attributes:
        k: Branching factor (at most ``k`` children per node).
        levels: Depth ``L`` of the tree below the root.
        parent: Parent node id of each node, (n,) int64; 0 is the root.
        is_leaf: Whether each node is a word, (n,) bool.
        descriptor: Each node's cluster centre, (n, 32) uint8.
        weight: Each node's weight, (n,) float64; the idf for words, 0 for inner nodes.
        scoring: DBoW2 scoring type (0 = L1).
        weighting: DBoW2 weighting type (0 = TF-IDF).

    """

    k: int
    levels: int
    parent: npt.NDArray[np.int64]
    is_leaf: npt.NDArray[np.bool_]
    descriptor: U8
    weight: npt.NDArray[np.float64]
    scoring: int = L1_NORM
    weighting: int = TF_IDF

    @property
    def n_nodes(self) -> int:
        """Nodes below the root."""
        return len(self.parent)

    @property
    def n_words(self) -> int:
        """Leaves, the words features are quantised to."""
        return int(self.is_leaf.sum())

    def words(self, descriptors: U8) -> npt.NDArray[np.int64]:
        """The word (node id) each descriptor falls into, descending greedily as DBoW2 does.

        Args:
            descriptors: (N, 32) uint8 ORB descriptors.

        Returns:
            (N,) node ids of leaves.

        """
        packed = _packed(descriptors)
        node_packed = _packed(self.descriptor)
        children: dict[int, list[int]] = {}
        for nid, pid in enumerate(self.parent.tolist(), start=1):
            children.setdefault(pid, []).append(nid)
        current = np.zeros(len(descriptors), dtype=np.int64)
        # Each level moves every descriptor one node down; leaves keep their id.
        for _ in range(self.levels):
            moved = False
            for pid in np.unique(current).tolist():
                kids = children.get(pid)
                if not kids:
                    continue
                sel = np.flatnonzero(current == pid)
                kid_ids = np.asarray(kids, dtype=np.int64)
                dist = _hamming(packed[sel], node_packed[kid_ids - 1])
                current[sel] = kid_ids[np.argmin(dist, axis=1)]
                moved = True
            if not moved:
                break
        return current


def _packed(descriptors: U8) -> U64:
    """Descriptors as four 64-bit words each, (N, 4): Hamming distance by popcount."""
    return np.ascontiguousarray(descriptors, dtype=np.uint8).view(np.uint64)


def _hamming(a: U64, b: U64) -> npt.NDArray[np.int64]:
    """Hamming distances between the packed descriptors ``a`` (N, 4) and ``b`` (M, 4)."""
    out: npt.NDArray[np.int64] = np.bitwise_count(a[:, None, :] ^ b[None, :, :]).sum(
        axis=2, dtype=np.int64
    )
    return out


def _majority(descriptors: U8) -> U8:
    """The bitwise majority of descriptors (N, 32): their median in Hamming space, (32,)."""
    ones = np.unpackbits(descriptors, axis=1).sum(axis=0, dtype=np.int64)
    return np.packbits(2 * ones >= len(descriptors))


def orb_descriptors(
    images: Iterable[U8],
    *,
    n_features: int = 1000,
    n_levels: int = 8,
    scale_factor: float = 1.2,
    fast_threshold: int = 20,
) -> list[U8]:
    """ORB descriptors of each image, as ORB-SLAM3's extractor would see it.

    Args:
        images: 8-bit gray images (the refined thermal frames).
        n_features: Features per image.
        n_levels: Pyramid levels.
        scale_factor: Pyramid scale step.
        fast_threshold: FAST threshold.

    Returns:
        One (N_i, 32) uint8 array per image (possibly empty).

    """
    # Edge threshold and patch size as ORB-SLAM3 uses them (EDGE_THRESHOLD 19, PATCH 31).
    orb = cv2.ORB.create(
        nfeatures=n_features,
        scaleFactor=scale_factor,
        nlevels=n_levels,
        edgeThreshold=19,
        patchSize=31,
        fastThreshold=fast_threshold,
    )
    out: list[U8] = []
    for image in images:
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        _, des = orb.detectAndCompute(gray, None)
        if des is None:
            des = np.empty((0, DESCRIPTOR_BYTES), dtype=np.uint8)
        out.append(np.asarray(des, dtype=np.uint8))
    return out


def _kmedians(
    descriptors: U8, k: int, rng: np.random.Generator, iterations: int
) -> list[npt.NDArray[np.int64]]:
    """Split descriptors into at most ``k`` clusters; returns the member indices of each.

    k-means++ seeding, then Lloyd iterations where each centre is the bitwise majority of
    its members (the median in Hamming space, as DBoW2 does for binary descriptors).
    """
    packed = _packed(descriptors)
    n = len(packed)
    centres = [int(rng.integers(n))]
    nearest = _hamming(packed, packed[centres])[:, 0].astype(np.float64)
    while len(centres) < k:
        total = float(nearest.sum())
        if total <= 0:
            break  # every point coincides with a centre: fewer distinct clusters exist
        pick = int(rng.choice(n, p=nearest / total))
        centres.append(pick)
        nearest = np.minimum(nearest, _hamming(packed, packed[[pick]])[:, 0])
    centre_packed = packed[centres]
    assign = np.full(n, -1, dtype=np.int64)
    for _ in range(iterations):
        new = np.argmin(_hamming(packed, centre_packed), axis=1)
        if np.array_equal(new, assign):
            break
        assign = new
        members = [m for c in range(len(centre_packed)) if len(m := np.flatnonzero(assign == c))]
        centre_packed = _packed(np.stack([_majority(descriptors[m]) for m in members]))
    # From the assignment itself: after the last update centres may have been renumbered.
    return [np.flatnonzero(assign == c) for c in np.unique(assign)]


def build_vocabulary(
    descriptors_per_image: Sequence[U8],
    *,
    k: int = 10,
    levels: int = 4,
    seed: int = 0,
    iterations: int = 10,
) -> Vocabulary:
    """Cluster training descriptors into a vocabulary tree with idf weights.

    Args:
        descriptors_per_image: One (N_i, 32) uint8 array per training frame; the frames are
            the documents of the idf.
        k: Branching factor, 2..20 (what ORB-SLAM3's loader accepts).
        levels: Tree depth, 1..10.
        seed: Seeds the k-means++ initialisation.
        iterations: Lloyd iterations per split at most.

    Returns:
        The vocabulary.

    Raises:
        InputError: ``k`` or ``levels`` out of range, or fewer than ``k`` descriptors.

    """
    if not 2 <= k <= 20 or not 1 <= levels <= 10:
        msg = f'vocabulary k={k}, L={levels}: ORB-SLAM3 loads 2 <= k <= 20 and 1 <= L <= 10'
        raise InputError(msg)
    docs = [np.asarray(d, dtype=np.uint8) for d in descriptors_per_image]
    all_des = np.concatenate(docs) if docs else np.empty((0, DESCRIPTOR_BYTES), np.uint8)
    if all_des.ndim != 2 or all_des.shape[1] != DESCRIPTOR_BYTES:
        msg = f'descriptors must be (N, {DESCRIPTOR_BYTES}) uint8, got shape {all_des.shape}'
        raise InputError(msg)
    if len(all_des) < k:
        msg = f'{len(all_des)} training descriptors cannot make a k={k} vocabulary; use more frames'
        raise InputError(msg)
    rng = np.random.default_rng(seed)
    # One id per distinct descriptor: how many distinct ones a node holds decides its split.
    _, uid = np.unique(all_des, axis=0, return_inverse=True)
    uid = uid.reshape(-1)

    parent: list[int] = []
    leaf: list[bool] = []
    centre: list[U8] = []
    # Breadth-first: a node's line number is its id, and parents come before children.
    queue: deque[tuple[int, npt.NDArray[np.int64], int]] = deque([(0, np.arange(len(all_des)), 0)])
    while queue:
        pid, members, depth = queue.popleft()
        distinct, inverse = np.unique(uid[members], return_inverse=True)
        if len(distinct) <= k:
            # As DBoW2 does: few enough distinct descriptors become one child each.
            groups = [members[inverse.reshape(-1) == j] for j in range(len(distinct))]
        else:
            groups = [members[g] for g in _kmedians(all_des[members], k, rng, iterations)]
        for group in groups:
            nid = len(parent) + 1
            parent.append(pid)
            centre.append(_majority(all_des[group]))
            is_leaf = depth + 1 >= levels or len(np.unique(uid[group])) <= 1
            leaf.append(is_leaf)
            if not is_leaf:
                queue.append((nid, group, depth + 1))

    tree = Vocabulary(
        k=k,
        levels=levels,
        parent=np.asarray(parent, dtype=np.int64),
        is_leaf=np.asarray(leaf, dtype=bool),
        descriptor=np.stack(centre).astype(np.uint8),
        weight=np.zeros(len(parent)),
    )
    # idf from where ORB-SLAM3 will put each feature (greedy descent), not from the
    # clustering assignment: the two differ near cluster borders.
    seen = np.zeros(tree.n_nodes + 1, dtype=np.int64)
    for des in docs:
        if len(des):
            seen[np.unique(tree.words(des))] += 1
    idf = np.log((len(docs) + 1.0) / (seen[1:] + 0.5))
    return replace(tree, weight=np.where(tree.is_leaf, idf, 0.0))


def vocabulary_text(vocab: Vocabulary) -> str:
    """The vocabulary in the DBoW2 text format (no trailing newline; see the module doc)."""
    head = f'{vocab.k} {vocab.levels} {vocab.scoring} {vocab.weighting}'
    lines = [head]
    for pid, is_leaf, des, w in zip(
        vocab.parent.tolist(),
        vocab.is_leaf.tolist(),
        vocab.descriptor.tolist(),
        vocab.weight.tolist(),
        strict=True,
    ):
        lines.append(f'{pid} {int(is_leaf)} {" ".join(map(str, des))} {w!r}')
    return '\n'.join(lines)


def write_vocabulary(vocab: Vocabulary, path: Path) -> None:
    """Write ``vocab`` to ``path`` atomically (a half-written vocabulary crashes ORB-SLAM3)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, vocabulary_text(vocab), encoding='ascii')


def read_vocabulary(path: Path) -> Vocabulary:
    """Read and check a DBoW2 text vocabulary, as strictly as ORB-SLAM3 needs it to be.

    ORB-SLAM3 does not check what it loads: a missing parent, a short line or a zero-weight
    word gives a crash or silent tracking failure much later. This finds those first.

    Raises:
        SettingsError: The file is missing or malformed; the message names file and line.

    """
    path = Path(path)
    try:
        text = path.read_text(encoding='ascii')
    except (OSError, UnicodeDecodeError) as err:
        msg = f'{path}: cannot read the vocabulary ({err})'
        raise SettingsError(msg) from None
    return _parse_vocabulary(text, path)


def _parse_vocabulary(text: str, path: Path) -> Vocabulary:
    lines = text.split('\n')
    head = lines[0].split()
    try:
        k, levels, scoring, weighting = (int(x) for x in head)
    except ValueError:
        msg = f'{path}:1: expected "k L scoring weighting", got {lines[0][:60]!r}'
        raise SettingsError(msg) from None
    if not (2 <= k <= 20 and 1 <= levels <= 10 and 0 <= scoring <= 5 and 0 <= weighting <= 3):
        msg = f'{path}:1: k={k} L={levels} scoring={scoring} weighting={weighting} out of range'
        raise SettingsError(msg)
    body = lines[1:]
    if body and body[-1] == '':
        body = body[:-1]  # one trailing newline: ORB-SLAM3 adds an empty node, harmless
    parent = np.empty(len(body), dtype=np.int64)
    is_leaf = np.empty(len(body), dtype=bool)
    descriptor = np.empty((len(body), DESCRIPTOR_BYTES), dtype=np.uint8)
    weight = np.empty(len(body))
    for i, line in enumerate(body):
        where = f'{path}:{i + 2}'
        fields = line.split()
        if len(fields) != DESCRIPTOR_BYTES + 3:
            msg = f'{where}: expected {DESCRIPTOR_BYTES + 3} fields, got {len(fields)}'
            raise SettingsError(msg)
        try:
            values = [int(x) for x in fields[: DESCRIPTOR_BYTES + 2]]
            w = float(fields[-1])
        except ValueError:
            msg = f'{where}: non-numeric field'
            raise SettingsError(msg) from None
        pid, leaf_flag, des = values[0], values[1], values[2:]
        if not 0 <= pid <= i:
            msg = f'{where}: parent {pid} is not an earlier node'
            raise SettingsError(msg)
        if pid and is_leaf[pid - 1]:
            msg = f'{where}: parent {pid} is a leaf'
            raise SettingsError(msg)
        if min(des) < 0 or max(des) > 255:
            msg = f'{where}: descriptor bytes must be 0..255'
            raise SettingsError(msg)
        if leaf_flag and not (math.isfinite(w) and w > 0):
            msg = f'{where}: word weight {w} must be > 0 (ORB-SLAM3 ignores zero-weight words)'
            raise SettingsError(msg)
        parent[i], is_leaf[i], descriptor[i], weight[i] = pid, bool(leaf_flag), des, w
    if not is_leaf.any():
        msg = f'{path}: the vocabulary has no words'
        raise SettingsError(msg)
    return Vocabulary(k, levels, parent, is_leaf, descriptor, weight, scoring, weighting)


#: Vocabularies larger than this (the official ORBvoc.txt is 139 MB) are checked on a
#: sample before a run: a full parse in Python would take longer than the run.
FULL_CHECK_BYTES = 16 * 1024 * 1024
#: SHA-256 of the shipped vocabulary (``default_vocabulary``) as parsed and found sound
#: by tests/test_slam_vocabulary.py: a file with this digest is not parsed again before
#: every session (0.3 s of CPU each time); any other file, or a changed one, is.
SHIPPED_SHA256 = '0a18207260c56ce4bf7c237d727aae76db41d11aeeaf589224a4fbc11a9e2462'


def check_vocabulary(path: Path) -> None:
    """Check a vocabulary before ORB-SLAM3 loads it: all of a small one, a sample of a big one.

    Raises:
        SettingsError: The file is missing or malformed; the message names file and line.

    """
    path = Path(path)
    _check_not_packed(path)
    if not path.is_file() or path.stat().st_size <= FULL_CHECK_BYTES:
        if not _is_shipped(path):
            read_vocabulary(path)
        return
    with path.open('rb') as f:
        head = b''.join(f.readline() for _ in range(2001)).rstrip(b'\n')
    try:
        text = head.decode('ascii')
    except UnicodeDecodeError:
        msg = f'{path}: not a DBoW2 text vocabulary (non-ASCII bytes near the start)'
        raise SettingsError(msg) from None
    try:
        _parse_vocabulary(text, path)
    except SettingsError as err:
        # A sample cut inside the tree may hold no words yet; only malformed lines matter.
        if 'has no words' not in str(err):
            raise


def _is_shipped(path: Path) -> bool:
    """Whether ``path`` holds the shipped vocabulary, byte for byte (tested sound)."""
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest() == SHIPPED_SHA256
    except OSError:
        return False  # read_vocabulary says what is wrong


#: The first bytes of a gzip, bzip2, xz and zip file.
_PACKED = {b'\x1f\x8b': 'gzip', b'BZh': 'bzip2', b'\xfd7zXZ': 'xz', b'PK\x03\x04': 'zip'}


def _check_not_packed(path: Path) -> None:
    """Refuse a vocabulary still in its archive (``ORBvoc.txt.tar.gz`` as ORB-SLAM3 ships it).

    Raises:
        InputError: ``path`` starts as a compressed file does.

    """
    try:
        with path.open('rb') as f:
            head = f.read(6)
    except OSError:
        return  # read_vocabulary says what is wrong
    kind = next((name for magic, name in _PACKED.items() if head.startswith(magic)), None)
    if kind is None:
        return
    inner = path.name
    for suffix in ('.tar.gz', '.tgz', '.gz', '.tar.bz2', '.bz2', '.tar.xz', '.xz', '.zip'):
        if inner.endswith(suffix):
            inner = inner[: -len(suffix)]
            break
    msg = (
        f'{path} is a {kind} archive, not a DBoW2 text vocabulary; unpack it first (ORB-SLAM3 '
        f'ships ORBvoc.txt.tar.gz: tar -xzf {path.name} gives ORBvoc.txt) and pass '
        f'--vocab {path.with_name(inner or "ORBvoc.txt")}'
    )
    raise InputError(msg)


def default_vocabulary() -> Path:
    """The vocabulary thermbench uses unless told otherwise.

    ``$THERMBENCH_VOCABULARY`` when set, else the k=10, L=4 vocabulary shipped as package
    data (trained on simulated thermal frames; see ``thermbench/data/vocabulary``).

    Returns:
        The path of an existing file (ORB-SLAM3 reads it by name, so it must be a file).

    Raises:
        SettingsError: ``$THERMBENCH_VOCABULARY`` names no file.
        ThermbenchError: The shipped file is missing or not on the file system (an
            installation without package data, or zipped).

    """
    env = os.environ.get(ENV_VOCABULARY, '').strip()
    if env:
        path = Path(env).expanduser()
        if not path.is_file():
            msg = f'{ENV_VOCABULARY}={env} is not a file; unset it or point it at a vocabulary'
            raise SettingsError(msg)
        return path
    shipped = resources.files('thermbench').joinpath('data', 'vocabulary', DEFAULT_VOCABULARY)
    if not isinstance(shipped, Path) or not shipped.is_file():
        msg = (
            f"thermbench's vocabulary {DEFAULT_VOCABULARY} is not installed as a file "
            f'({shipped}); reinstall thermbench or set {ENV_VOCABULARY}'
        )
        raise ThermbenchError(msg)
    return shipped


def _sequence_images(sequence: Path) -> list[Path]:
    """A TUM sequence's colour images: those ``rgb.txt`` lists, else all of ``rgb/``."""
    if not (sequence / listing_name('mono')).is_file():
        return _folder_images(sequence / 'rgb')
    return [frame.image for frame in list_frames(sequence, 'mono')]


def _folder_images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def training_images(
    sources: Iterable[Path], *, every: int = 1, max_frames: int | None = None
) -> list[Path]:
    """The image files to train a vocabulary on.

    Args:
        sources: Image files, folders of images (not searched recursively), or TUM
            sequence directories (the images ``rgb.txt`` lists, else those in ``rgb/``).
        every: Keep every N-th image of each source (neighbouring frames of a sequence
            say nearly the same thing).
        max_frames: At most this many images, spread evenly over all of them (so every
            source keeps its share) rather than the first ones.

    Returns:
        The images, in source order, each once.

    Raises:
        InputError: A source is missing, or no images were found.

    """
    if every < 1 or (max_frames is not None and max_frames < 1):
        msg = f'every ({every}) and max_frames ({max_frames}) must be 1 or more'
        raise InputError(msg)
    sources = [Path(s) for s in sources]
    images: list[Path] = []
    for source in sources:
        if not source.exists():
            msg = f'{source} does not exist (expected an image, a folder of images or a sequence)'
            raise InputError(msg)
        if source.is_dir():
            is_sequence = (source / 'rgb.txt').is_file() or (source / 'rgb').is_dir()
            found = _sequence_images(source) if is_sequence else _folder_images(source)
        else:
            found = [source]
        images += found[::every]
    # A frame named twice (a sequence and its rgb/ folder) would count twice in the idf.
    unique: dict[Path, Path] = {}
    for image in images:
        unique.setdefault(image.resolve(), image)
    images = list(unique.values())
    if not images:
        shown = ', '.join(map(str, sources[:3])) + (', ...' if len(sources) > 3 else '')
        msg = (
            f'no images found in {shown or "nothing"} (looked for '
            f'{" ".join(IMAGE_SUFFIXES)} files, and rgb.txt or rgb/ in sequences)'
        )
        raise InputError(msg)
    if max_frames is not None and len(images) > max_frames:
        pick = np.linspace(0, len(images) - 1, max_frames).round().astype(int)
        images = [images[i] for i in pick]
    return images


def read_training_image(path: Path) -> U8:
    """An image as ORB-SLAM3 would extract from it: 8-bit gray, (H, W) uint8.

    Raises:
        InputError: Unreadable, not 8-bit (raw 16-bit thermal must be refined first), or
            not gray, BGR or BGRA.

    """
    try:
        data = np.frombuffer(Path(path).read_bytes(), dtype=np.uint8)
    except OSError as err:
        msg = f'{path}: cannot read it ({err.strerror or err})'
        raise InputError(msg) from None
    # imdecode rather than imread: imread prints its own warning to stderr on a bad file.
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if len(data) else None
    if image is None:
        msg = f'{path}: cannot decode it as an image (empty, truncated or not an image)'
        raise InputError(msg)
    if image.dtype != np.uint8:
        msg = (
            f'{path}: is {image.dtype.itemsize * 8}-bit; train on the refined 8-bit frames '
            "ORB-SLAM3 sees (a sequence's rgb/ from thermbench convert), not raw frames"
        )
        raise InputError(msg)
    if image.ndim == 2:
        return np.asarray(image, dtype=np.uint8)
    codes = {3: cv2.COLOR_BGR2GRAY, 4: cv2.COLOR_BGRA2GRAY}
    if image.shape[2] not in codes:
        msg = f'{path}: has {image.shape[2]} channels; expected gray, BGR or BGRA'
        raise InputError(msg)
    return np.asarray(cv2.cvtColor(image, codes[image.shape[2]]), dtype=np.uint8)
