"""Running ORB-SLAM3 as a child process: its log, its exit, its process group.

Shared by the backends (``embedded`` runs a Python child around the wheel, ``binary`` a
user's executable); what a run means is theirs to judge.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path

#: Log lines quoted in an error message.
TAIL_LINES = 5
#: Seconds a process group gets between SIGTERM and SIGKILL. A wrapper such as xvfb-run
#: traps SIGTERM to stop its X server and remove the server's lock file; SIGKILL first
#: would leave both behind.
TERM_GRACE_S = 2.0
#: First line of a log that thermbench wrote itself: the command, to repeat it by hand.
LOG_HEADER = '# thermbench ran: '


def has_poses(path: Path) -> bool:
    """Whether a trajectory file exists and holds at least one pose line."""
    try:
        with path.open(encoding='utf-8', errors='replace') as f:
            return any(line.strip() and not line.lstrip().startswith('#') for line in f)
    except OSError:
        return False


def log_tail(log: Path, n: int = TAIL_LINES) -> str:
    """The last ``n`` non-empty lines of the log on one line (the CLI prints one line)."""
    try:
        text = log.read_text(encoding='utf-8', errors='replace')
    except OSError:
        return '(no log)'
    lines = [
        line.strip()[:200]
        for line in text.splitlines()
        if line.strip() and not line.startswith(LOG_HEADER)
    ]
    return ' | '.join(lines[-n:]) if lines else '(ORB-SLAM3 printed nothing)'


def describe_exit(returncode: int) -> str:
    """``exit code 1``, ``signal SIGSEGV``, or a shell's 128 + n spelled out."""
    if returncode < 0:
        try:
            return f'signal {signal.Signals(-returncode).name}'
        except ValueError:
            return f'signal {-returncode}'
    text = f'exit code {returncode}'
    if returncode > 128:
        # A wrapper script (xvfb-run, a shell) reports its child's death as 128 + signal.
        with contextlib.suppress(ValueError):
            text += f' (128 + {signal.Signals(returncode - 128).name})'
    return text


def segfaulted(returncode: int) -> bool:
    return signal.SIGSEGV in (-returncode, returncode - 128)


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # a member changed its credentials: still there
        return True
    return True


def end_group(proc: subprocess.Popen[bytes]) -> None:
    """Stop every process in ``proc``'s group: SIGTERM, a grace period, then SIGKILL."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            return
        deadline = time.monotonic() + TERM_GRACE_S
        while sig == signal.SIGTERM and time.monotonic() < deadline:
            proc.poll()  # reap the leader: as a zombie it would keep the group alive
            if not _group_alive(proc.pid):
                return
            time.sleep(0.02)
