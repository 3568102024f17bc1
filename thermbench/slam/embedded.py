"""The embedded ORB-SLAM3: the ``pyorbslam3`` wheel (the ``orbslam3`` extra), in a child.

ORB-SLAM3 ends its process on bad input (``exit(-1)``, segfaults), so it runs in a child
Python process (``thermbench.slam._child``) whose stdout and stderr - ORB-SLAM3's own C++
output included, which bypasses ``sys.stdout`` - go to ``orbslam3.log`` at the file
descriptor level. A dead child is a clean error (``thermbench.slam.backend.judge``), with
the tail of that log.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from typing import Any

from thermbench.errors import InputError
from thermbench.slam.backend import Launch, Mode, SlamJob, SlamResult, child_env, execute

INSTALL_HINT = "pip install 'thermbench[orbslam3]'"


def _available() -> bool:
    try:
        return importlib.util.find_spec('pyorbslam3') is not None
    except (ValueError, ImportError):  # blocked or half-installed
        return False


class EmbeddedBackend:
    """ORB-SLAM3 from the pyorbslam3 wheel, run in a child process."""

    name = 'embedded'

    def __init__(self) -> None:
        if not _available():
            msg = f'--backend embedded needs the orbslam3 extra: {INSTALL_HINT}'
            raise InputError(msg)

    def describe(self, mode: Mode) -> dict[str, Any]:
        """The interpreter and module that run the wheel (its version is in ``versions``)."""
        return {'path': sys.executable, 'module': 'thermbench.slam._child'}

    def run(self, job: SlamJob) -> SlamResult:
        """Run ORB-SLAM3 on ``job`` in a child process."""
        spec = job.run_dir / 'job.json'
        spec.write_text(
            json.dumps(
                {
                    'sequence': str(job.sequence.resolve()),
                    'settings': str(job.settings.resolve()),
                    'vocabulary': str(job.vocabulary.resolve()),
                    'run_dir': str(job.run_dir.resolve()),
                    'mode': job.mode,
                    'pace': job.pace,
                },
                indent=2,
            )
        )
        launch = Launch(
            [sys.executable, '-m', 'thermbench.slam._child', str(spec)],
            env=child_env(job, PYTHONUNBUFFERED='1'),
            own_child=True,
        )
        return execute(job, launch)
