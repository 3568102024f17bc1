"""The leader of a user's ORB-SLAM3 process group, which ends that group when thermbench dies.

Run as ``python -m thermbench.slam._guard COMMAND...`` by the binary backend.
``PR_SET_PDEATHSIG`` (``thermbench.slam.process``) reaches only the process thermbench
starts, and a user's ``rgbd_tum`` is often started by a wrapper (``xvfb-run``, a shell
script) whose children would outlive a ``kill -9`` of thermbench. This guard is that
process instead: the kernel sends it SIGTERM when thermbench dies, and on SIGTERM (from
the kernel, a timeout or a Ctrl-C) it ends its whole group: SIGTERM, a grace period, then
SIGKILL. Otherwise it is transparent: COMMAND runs with its stdin, stdout, stderr, working
directory and environment, and the guard ends as COMMAND did, with the same exit code or
by the same signal.

Exit code ``CANNOT_START``, after a line starting with ``CANNOT_START_LINE``: COMMAND could
not be started (the backend reports the line).
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from types import FrameType

CANNOT_START = 127
CANNOT_START_LINE = 'thermbench: cannot start '
#: Seconds the group gets between SIGTERM and SIGKILL (``process.TERM_GRACE_S``'s reason).
GRACE_S = 1.5


def main(argv: list[str]) -> int:
    """Run ``argv`` in this process's group; see the module docstring."""
    child: list[subprocess.Popen[bytes]] = []

    def end_group(signum: int, frame: FrameType | None) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # the guard is in the group too
        os.killpg(0, signal.SIGTERM)
        deadline = time.monotonic() + GRACE_S
        while child and time.monotonic() < deadline:
            # waitpid, not poll(): the interrupted wait() holds Popen's lock, so poll()
            # would say "running" until the deadline.
            try:
                if os.waitpid(child[0].pid, os.WNOHANG)[0]:
                    break
            except ChildProcessError:
                break
            time.sleep(0.02)
        os.killpg(0, signal.SIGKILL)

    signal.signal(signal.SIGTERM, end_group)
    try:
        child.append(subprocess.Popen(argv))
    except OSError as err:
        print(f'{CANNOT_START_LINE}{argv[0]}: {err.strerror or err}', flush=True)
        return CANNOT_START
    code = child[0].wait()
    if code < 0:  # end by the same signal, without a core file of the guard's own
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        signal.signal(-code, signal.SIG_DFL)
        os.kill(os.getpid(), -code)
        return 128 - code
    return code


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
