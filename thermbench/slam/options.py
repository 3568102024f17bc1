"""``run-slam``'s options as one dataclass: its flags and the ``[slam]`` pipeline keys.

Each field of ``SlamOptions`` is the ``run_slam`` argument of its name; ``cli/run_slam.py``
makes ``thermbench run-slam``'s flags from the fields and ``pipeline.SCHEMA['slam']`` is
``schema(SlamOptions)`` (``thermbench.io.options``), so that a new option is one field
here plus its use in ``run_slam``. Kept apart from ``run.py`` (numpy, the backends) so that
``--help`` stays cheap: this module imports only the standard library and ``io.options``.

The fields' rules are the pipeline's checks of ``[slam]``; ``run_slam`` checks the
arguments it is given itself (a library caller passes no dataclass), in the flags' words.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from thermbench.io.options import LIMIT_SECONDS, ONE_OR_MORE, meta

Mode = Literal['rgbd', 'mono']
BackendName = Literal['embedded', 'binary']
#: How frames are fed: ``realtime`` at the sequence's frame rate (as the upstream
#: examples do), ``none`` as fast as ORB-SLAM3 takes them.
Pace = Literal['realtime', 'none']
PACES: tuple[Pace, ...] = ('realtime', 'none')


@dataclass(frozen=True)
class SlamOptions:
    """How to run ORB-SLAM3: ``thermbench run-slam``'s flags and ``[slam]``'s keys.

    The defaults are ``run-slam``'s; a pipeline runs 3 times, 2 at once, unless its
    ``[slam]`` says otherwise.

    Attributes:
        backend: ``embedded`` (the pyorbslam3 wheel, the ``orbslam3`` extra) or ``binary``
            (your own ``rgbd_tum``/``mono_tum``).
        mode: ``rgbd`` or ``mono``; ``rgbd`` needs a sequence with depth (in a pipeline,
            ``[convert] depth`` other than ``none``).
        runs: How many times ORB-SLAM3 runs (it is not deterministic).
        jobs: Runs at once; with more than one, each run's OpenCV uses one thread
            (``OPENCV_FOR_THREADS_NUM=1`` unless set already).
        timeout_s: Seconds one run may take.
        pace: How the embedded backend feeds frames: ``realtime`` (at the sequence's
            frame rate, as the binary examples do) or ``none`` (as fast as ORB-SLAM3 takes
            them); None: ``none``. Recorded in run.json.
        settings: An ORB-SLAM3 settings file; None: the sequence's ``orbslam3.yaml``.
        overrides: Settings overrides, ``KEY=VALUE`` (``ORBextractor.nFeatures=1500``).
        vocabulary: A DBoW2 text vocabulary; None: the shipped one (or
            ``THERMBENCH_VOCABULARY``).
        orbslam3_bin: The executable for ``backend = binary``; None:
            ``THERMBENCH_ORBSLAM3_BIN``.

    """

    backend: BackendName = field(
        default='embedded',
        metadata=meta(
            help='embedded: the pyorbslam3 wheel (extra orbslam3); binary: your rgbd_tum / mono_tum'
        ),
    )
    mode: Mode = field(
        default='rgbd',
        metadata=meta(
            help='rgbd: thermal (or colour) with depth; mono: the images alone, keyframe poses '
            'only (a sequence without depth)'
        ),
    )
    runs: int = field(
        default=1,
        metadata=meta(
            metavar='N',
            help='repeat N times (ORB-SLAM3 is not deterministic)',
            rule=ONE_OR_MORE,
            table_default=3,
        ),
    )
    jobs: int = field(
        default=1,
        metadata=meta(
            metavar='J',
            help='runs in parallel; with J > 1 each run gets OPENCV_FOR_THREADS_NUM=1 '
            '(unless set already): OpenCV thread pools of concurrent runs wait on each other',
            rule=ONE_OR_MORE,
            table_default=2,
        ),
    )
    timeout_s: float = field(
        default=600.0,
        metadata=meta(
            flag='--timeout',
            key='timeout',
            metavar='S',
            help='give up on a run after S seconds, more than 0 (default 600; inf: never)',
            rule=LIMIT_SECONDS,
        ),
    )
    pace: Pace | None = field(
        default=None,
        metadata=meta(
            help="how the embedded backend feeds frames: realtime (at the sequence's frame "
            'rate, as the binary examples do) or none (as fast as ORB-SLAM3 takes them; the '
            'default)'
        ),
    )
    settings: Path | None = field(
        default=None,
        metadata=meta(
            metavar='FILE', help="ORB-SLAM3 settings (default: the sequence's orbslam3.yaml)"
        ),
    )
    overrides: list[str] = field(
        default_factory=list,
        metadata=meta(
            flag='--set',
            key='set',
            metavar='KEY=VALUE',
            help='override a setting, e.g. ORBextractor.nFeatures=1500 (repeatable)',
        ),
    )
    vocabulary: Path | None = field(
        default=None,
        metadata=meta(
            flag='--vocab',
            key='vocab',
            metavar='FILE',
            help='DBoW2 text vocabulary (default: the shipped one, or THERMBENCH_VOCABULARY)',
        ),
    )
    orbslam3_bin: Path | None = field(
        default=None,
        metadata=meta(
            metavar='PATH', help='the rgbd_tum or mono_tum executable (or THERMBENCH_ORBSLAM3_BIN)'
        ),
    )
