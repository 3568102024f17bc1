"""The ``binary`` backend: ORB-SLAM3 as the user compiled it (``rgbd_tum``, ``mono_tum``).

Some users trust only the ORB-SLAM3 they built themselves, or have patched it. This
backend runs one of its TUM examples as a child process::

    rgbd_tum VOCAB SETTINGS SEQUENCE SEQUENCE/associations.txt     (mode rgbd)
    mono_tum VOCAB SETTINGS SEQUENCE                               (mode mono, reads rgb.txt)

in the run directory, because the examples write ``CameraTrajectory.txt`` and
``KeyFrameTrajectory.txt`` into their working directory. Their stdout and stderr go to
``orbslam3.log`` there at the file-descriptor level (ORB-SLAM3 prints from C++ and from its
threads), the child runs under a guard that leads its own process group
(``thermbench.slam._guard``) so that a timeout, Ctrl-C or the death of thermbench ends
everything it started, and the outcome is judged from what is on disk as much as from the
exit status (``thermbench.slam.backend.judge``: a crash after saving is a warning,
``mono_tum``'s keyframes are the trajectory in mono mode).

Using a real ``rgbd_tum`` (README, "Using your own ORB-SLAM3 build"):

1. Build ORB-SLAM3 (https://github.com/UZ-SLAMLab/ORB_SLAM3) with its dependencies
   (OpenCV, Eigen3, Pangolin): ``cd ORB_SLAM3 && ./build.sh``. With GCC 11 or newer,
   first configure ``Thirdparty/g2o`` with ``-DCMAKE_CXX_FLAGS=-std=c++14``: ORB-SLAM3
   builds as C++14 but g2o sets no standard (GCC's default is C++17), and with both on
   ``-march=native`` the examples abort right after the first map is initialised with
   ``double free or corruption``. The examples land next to their sources:
   ``Examples/RGB-D/rgbd_tum`` and ``Examples/Monocular/mono_tum``.
2. Run ``thermbench run-slam SEQ --backend binary --orbslam3-bin
   ORB_SLAM3/Examples/RGB-D/rgbd_tum`` (or set ``THERMBENCH_ORBSLAM3_BIN``). The
   vocabulary is thermbench's own (``thermbench.slam.vocabulary.default_vocabulary``)
   unless you pass ``--vocab ORB_SLAM3/Vocabulary/ORBvoc.txt`` (unpack
   ``ORBvoc.txt.tar.gz`` first: the archive is refused) or one built with ``thermbench
   vocab build``. A Pangolin outside the loader's path fails at start-up (exit 127): the
   run is refused naming the library; add its folder to ``LD_LIBRARY_PATH``.
3. The upstream examples open the Pangolin viewer unconditionally (``System(...,
   true)``). On a machine without a display (``Pangolin X11: Failed to open X
   display``; run-slam stops after the first run that fails so), point
   ``--orbslam3-bin`` at a two-line wrapper script, ``#!/bin/sh`` then ``exec xvfb-run -a
   /path/to/rgbd_tum "$@"``, or rebuild the example with ``false`` for the viewer. The
   examples also pace themselves to the sequence's frame rate, so a run takes at least
   as long as the recording: leave the timeout room for that (the embedded backend does
   the same with ``--pace realtime``).

Deliberately not here: building ORB-SLAM3, choosing settings or vocabulary, repeated runs
(``thermbench.slam.run``), and per-frame tracking state (a binary does not report it, so
``SlamResult.tracking`` is always None; ``run-slam`` counts tracked frames from the
trajectory's stamps instead, ``thermbench.slam.runs.tally_stamps``).
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path
from typing import Any

from thermbench.errors import InputError
from thermbench.slam.backend import Launch, Mode, SlamJob, SlamResult, child_env, execute
from thermbench.slam.frames import listing_name
from thermbench.slam.runs import CAMERA_TRAJECTORY, KEYFRAME_TRAJECTORY

#: Environment variable naming the executable when none is passed.
ENV_BIN = 'THERMBENCH_ORBSLAM3_BIN'
#: The upstream example for each mode, for messages and a name check.
_EXAMPLES = {'rgbd': 'rgbd_tum', 'mono': 'mono_tum'}
_HOW_TO_FIX = (
    'build ORB-SLAM3 (./build.sh) and pass its Examples/RGB-D/rgbd_tum with --orbslam3-bin '
    f'or {ENV_BIN}, or use --backend embedded'
)


def resolve_executable(executable: Path | None = None) -> Path:
    """The ORB-SLAM3 example to run: ``executable``, else ``$THERMBENCH_ORBSLAM3_BIN``.

    A bare name without a directory (``rgbd_tum``) is also looked up on ``PATH``.

    Returns:
        The absolute path of an existing executable file.

    Raises:
        InputError: None given, or it is missing, not a file or not executable.

    """
    if executable is None:
        env = os.environ.get(ENV_BIN, '').strip()
        if not env:
            msg = f'no ORB-SLAM3 executable given; {_HOW_TO_FIX}'
            raise InputError(msg)
        executable, origin = Path(env), f'{ENV_BIN}={env}'
    else:
        origin = str(executable)
    path = Path(executable).expanduser()
    if not path.exists() and path.parent == Path() and (found := shutil.which(str(path))):
        path = Path(found)
    if not path.exists():
        msg = f'ORB-SLAM3 executable {origin} does not exist; {_HOW_TO_FIX}'
        raise InputError(msg)
    if not path.is_file():
        msg = (
            f'ORB-SLAM3 executable {origin} is not a file (an ORB_SLAM3 checkout? point at '
            f'its built Examples/RGB-D/rgbd_tum); {_HOW_TO_FIX}'
        )
        raise InputError(msg)
    if not os.access(path, os.X_OK):
        msg = f'ORB-SLAM3 executable {origin} is not executable (chmod +x it); {_HOW_TO_FIX}'
        raise InputError(msg)
    # absolute(), not resolve(): a symlink's own name (rgbd_tum) is what the name check
    # and the messages should see.
    return path.absolute()


def _check_inputs(job: SlamJob) -> list[Path]:
    """The job's input paths made absolute (the child runs elsewhere), checked to exist."""
    sequence = job.sequence.resolve()
    listing = sequence / listing_name(job.mode)
    for what, path in (
        ('vocabulary', job.vocabulary),
        ('settings', job.settings),
        ('sequence', sequence),
        (f'{job.mode} frame list', listing),
    ):
        if not path.exists():
            msg = f'the {what} {path} does not exist'
            raise InputError(msg)
    if not job.run_dir.is_dir():
        msg = f'the run directory {job.run_dir} does not exist; create it first'
        raise InputError(msg)
    # A trajectory left from an earlier run would pass for this run's result.
    for name in (CAMERA_TRAJECTORY, KEYFRAME_TRAJECTORY):
        if (job.run_dir / name).exists():
            msg = f'the run directory {job.run_dir} already holds {name}; use an empty one'
            raise InputError(msg)
    args = [job.vocabulary.resolve(), job.settings.resolve(), sequence]
    return [*args, listing] if job.mode == 'rgbd' else args


class BinaryBackend:
    """Runs a user-built ORB-SLAM3 TUM example (``rgbd_tum`` or ``mono_tum``).

    Args:
        executable: The example to run; None takes ``$THERMBENCH_ORBSLAM3_BIN``. It is
            looked up and checked when a job runs (``resolve_executable``).

    """

    name = 'binary'

    def __init__(self, executable: Path | None = None) -> None:
        self.executable = executable

    def executable_for(self, mode: Mode) -> Path:
        """The executable to run in ``mode``, checked (``run-slam`` asks before any run).

        Raises:
            InputError: It is missing, not an executable file, or the upstream example of
                the other mode.

        """
        exe = resolve_executable(self.executable)
        other = 'mono' if mode == 'rgbd' else 'rgbd'
        if exe.name == _EXAMPLES[other]:
            msg = (
                f'{exe} is the {other} example but the run is {mode}; '
                f'use {_EXAMPLES[mode]} or --mode {other}'
            )
            raise InputError(msg)
        return exe

    def describe(self, mode: Mode) -> dict[str, Any]:
        """The executable that runs in ``mode``: its path, size and sha256 (``run.json``).

        Raises:
            InputError: As ``executable_for``, or it cannot be read.

        """
        exe = self.executable_for(mode)
        digest = hashlib.sha256()
        try:
            with exe.open('rb') as f:
                while chunk := f.read(1 << 20):
                    digest.update(chunk)
            size = exe.stat().st_size
        except OSError as err:
            msg = f'cannot read the ORB-SLAM3 executable {exe} ({err.strerror or err})'
            raise InputError(msg) from None
        record: dict[str, Any] = {'path': str(exe), 'size': size, 'sha256': digest.hexdigest()}
        if exe.resolve() != exe:
            record['resolved'] = str(exe.resolve())
        return record

    def run(self, job: SlamJob) -> SlamResult:
        """Run the example on ``job`` in ``job.run_dir``; see the module doc for outcomes.

        Raises:
            InputError: The executable or an input is missing, the executable is the
                upstream example of the other mode, or it cannot be started.
            ThermbenchError: The run failed (``thermbench.slam.backend.judge``).

        """
        exe = self.executable_for(job.mode)
        # Under the guard: whatever the executable starts (an X server under xvfb-run)
        # ends with it, even when thermbench is killed.
        launch = Launch(
            [str(exe), *map(str, _check_inputs(job))],
            name=f'ORB-SLAM3 ({exe.name})',
            cwd=job.run_dir,
            env=child_env(job),
            guard=True,
            remedy=_HOW_TO_FIX,
        )
        return execute(job, launch)
