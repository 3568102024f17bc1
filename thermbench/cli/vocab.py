"""``thermbench vocab build|check``: make an ORB vocabulary from frames, or check one.

``build`` trains a DBoW2 text vocabulary on 8-bit frames (refined thermal, as ORB-SLAM3
sees it) and writes it atomically, refusing to replace a file without ``--force``;
``check`` reads a vocabulary as strictly as ORB-SLAM3 needs and prints its shape.

Deliberately not here: the clustering and the file format (``thermbench.slam.vocabulary``),
and refining raw thermal frames (``thermbench convert`` writes the frames to train on).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from thermbench.cli.flags import examples
from thermbench.errors import InputError
from thermbench.io.paths import refuse_existing

_BUILD = (
    'thermbench convert bag examples/data/bright_line.bag bright_line',
    'thermbench vocab build bright_line -o my_vocab.txt --k 6 --levels 2 --max-frames 20',
)
_CHECK = ('thermbench vocab check', 'thermbench vocab check my_vocab.txt')


def register(sub: Any) -> None:
    """Add ``vocab`` and its ``build`` and ``check`` subcommands."""
    parent: argparse.ArgumentParser = sub.add_parser(
        'vocab',
        help='build or check an ORB vocabulary (DBoW2 text) for ORB-SLAM3',
        description='Build an ORB vocabulary from your own frames, or check one ORB-SLAM3 '
        'is to load.',
        epilog=examples(*_BUILD, *_CHECK),
    )
    actions = parent.add_subparsers(
        dest='action', metavar='ACTION', required=True, parser_class=type(parent)
    )
    b: argparse.ArgumentParser = actions.add_parser(
        'build',
        help='train a vocabulary on frames',
        description='Extract ORB features from 8-bit frames (refined thermal: a sequence '
        "written by 'thermbench convert'), cluster them into a k-ary tree of L levels and "
        'write it in the DBoW2 text format ORB-SLAM3 loads. Use frames like the ones you '
        'will track, but not the same recordings you evaluate on.',
        epilog=examples(*_BUILD),
    )
    b.add_argument(
        'frames',
        metavar='FRAMES',
        type=Path,
        nargs='+',
        help='image files, folders of images, or TUM sequence directories (their rgb/ images)',
    )
    b.add_argument(
        '-o', '--output', metavar='VOCAB.txt', type=Path, required=True, help='the file to write'
    )
    b.add_argument('--k', type=int, default=10, help='branching factor, 2..20 (default 10)')
    b.add_argument('--levels', type=int, default=4, help='tree depth L, 1..10 (default 4)')
    b.add_argument('--seed', type=int, default=0, help='clustering seed (default 0)')
    b.add_argument(
        '--every',
        type=int,
        default=1,
        metavar='N',
        help='keep every N-th frame of each FRAMES argument (default 1)',
    )
    b.add_argument(
        '--max-frames',
        type=int,
        default=None,
        metavar='M',
        help='train on at most M frames, spread evenly over all of them',
    )
    b.add_argument('--force', action='store_true', help='replace the output if it exists')
    b.set_defaults(run=run_build)
    c: argparse.ArgumentParser = actions.add_parser(
        'check',
        help='check that ORB-SLAM3 can use a vocabulary',
        description='Read a DBoW2 text vocabulary as strictly as ORB-SLAM3 needs (which '
        'crashes or silently tracks nothing on a malformed one) and print its shape.',
        epilog=examples(*_CHECK),
    )
    c.add_argument(
        'vocabulary',
        metavar='VOCAB.txt',
        type=Path,
        nargs='?',
        default=None,
        help="the vocabulary (default: thermbench's own, or $THERMBENCH_VOCABULARY)",
    )
    c.set_defaults(run=run_check)


def _check_build_args(args: argparse.Namespace) -> None:
    """Refuse what cannot work before reading a single frame."""
    if not 2 <= args.k <= 20:
        msg = f'--k {args.k}: ORB-SLAM3 loads vocabularies with 2 <= k <= 20'
        raise InputError(msg)
    if not 1 <= args.levels <= 10:
        msg = f'--levels {args.levels}: ORB-SLAM3 loads vocabularies with 1 <= L <= 10'
        raise InputError(msg)
    if args.every < 1:
        msg = f'--every {args.every}: must be 1 or more'
        raise InputError(msg)
    if args.max_frames is not None and args.max_frames < 1:
        msg = f'--max-frames {args.max_frames}: must be 1 or more'
        raise InputError(msg)
    out: Path = args.output
    if out.is_dir():
        msg = f'--output {out} is a directory; name the vocabulary file to write'
        raise InputError(msg)
    refuse_existing([out], force=args.force)


def run_build(args: argparse.Namespace) -> int:
    """Train, check and write the vocabulary; print a one-line summary."""
    import numpy as np

    from thermbench.io.paths import write_atomic
    from thermbench.progress import progress
    from thermbench.slam.vocabulary import (
        build_vocabulary,
        orb_descriptors,
        read_training_image,
        read_vocabulary,
        training_images,
        vocabulary_text,
    )

    _check_build_args(args)
    out: Path = args.output
    images = training_images(args.frames, every=args.every, max_frames=args.max_frames)
    start = time.perf_counter()
    descriptors = orb_descriptors(
        read_training_image(path) for path in progress(images, desc='ORB features')
    )
    if not any(len(d) for d in descriptors):
        msg = (
            f'no ORB features in any of the {len(images)} frames (blank or raw-looking '
            'images?); train on refined frames with visible structure'
        )
        raise InputError(msg)
    vocab = build_vocabulary(descriptors, k=args.k, levels=args.levels, seed=args.seed)
    words = vocab.weight[vocab.is_leaf]
    if not (np.isfinite(words).all() and (words > 0).all()):
        # ORB-SLAM3 drops features that land in a zero-weight word; such a vocabulary loads
        # and then tracks nothing.
        msg = (
            f'{int((words <= 0).sum())} of {vocab.n_words} words would have zero weight '
            '(ORB-SLAM3 ignores them); train on more, and more varied, frames'
        )
        raise InputError(msg)
    out.parent.mkdir(parents=True, exist_ok=True)
    # What ORB-SLAM3 gets must pass the strict reader before it replaces anything.
    write_atomic(out, vocabulary_text(vocab), encoding='ascii', check=read_vocabulary)
    wall = time.perf_counter() - start
    size_mb = out.stat().st_size / 1e6
    print(
        f'wrote {out}: k={vocab.k} L={vocab.levels}, {vocab.n_words} words, '
        f'{vocab.n_nodes} nodes from {len(images)} frames '
        f'({sum(len(d) for d in descriptors)} features), {size_mb:.1f} MB, {wall:.1f} s'
    )
    return 0


def run_check(args: argparse.Namespace) -> int:
    """Read the vocabulary strictly and print its shape."""
    from thermbench.slam.vocabulary import default_vocabulary, read_vocabulary

    path: Path = args.vocabulary if args.vocabulary is not None else default_vocabulary()
    vocab = read_vocabulary(path)
    weights = vocab.weight[vocab.is_leaf]
    print(
        f'{path}: k={vocab.k} L={vocab.levels} scoring={vocab.scoring} '
        f'weighting={vocab.weighting}, {vocab.n_nodes} nodes, {vocab.n_words} words '
        f'(weights {weights.min():.3g}..{weights.max():.3g}); fit for ORB-SLAM3'
    )
    return 0
