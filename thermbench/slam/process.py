"""Running ORB-SLAM3 as a child process: its log, its exit, its process group, its end.

Shared by the backends (``embedded`` runs a Python child around the wheel, ``binary`` a
user's executable), which only say what to start: ``supervise`` starts it, waits for it
within the timeout, ends its group and keeps its output in the log; what the run means is
``thermbench.slam.backend.judge``'s to say.

Every child is started through a ``Children`` registry, in its own process group, and
dies with its parent: on Linux the kernel signals it when the thread that started it
ends (``prctl(PR_SET_PDEATHSIG)``), so a ``kill -9`` of thermbench leaves no ORB-SLAM3
writing into a session nobody will finish. That reaches the child only, not what it
starts; a user's executable therefore runs under ``thermbench.slam._guard``, which ends
its group. Runs wait in worker threads, where Python never raises ``KeyboardInterrupt``;
the main thread ends them with ``Children.cancel``, which also refuses every start after
it.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING

from thermbench.slam._guard import CANNOT_START, CANNOT_START_LINE

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

#: Seconds a process group gets between SIGTERM and SIGKILL. A wrapper such as xvfb-run
#: traps SIGTERM to stop its X server and remove the server's lock file; SIGKILL first
#: would leave both behind.
TERM_GRACE_S = 2.0
#: Seconds a process group gets between SIGTERM and SIGKILL when the user interrupts:
#: every group is ended within 2 s of Ctrl-C or SIGTERM.
CANCEL_GRACE_S = 1.0
#: First line of a log that thermbench wrote itself: the command, to repeat it by hand.
LOG_HEADER = '# thermbench ran: '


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


_PR_SET_PDEATHSIG = 1


def _load_prctl() -> ctypes._CFuncPtr | None:  # type: ignore[name-defined]
    # Looked up once, before any fork: the child may only call it, not load a library.
    if not sys.platform.startswith('linux'):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
    except OSError:
        return None
    return libc.prctl


_PRCTL = _load_prctl()


def _die_with_parent(parent: int, sig: int) -> None:
    """In the forked child, before exec: ask for ``sig`` when the parent thread ends."""
    if _PRCTL is not None:
        _PRCTL(_PR_SET_PDEATHSIG, sig, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before the request took hold
        os._exit(1)


class Cancelled(Exception):  # noqa: N818 (a state, not an error: the user stopped the run)
    """The run was cancelled (Ctrl-C, SIGTERM): no child may start, none is left."""


class Children:
    """The live ORB-SLAM3 process groups of one ``run-slam`` call, to end them all at once.

    ``spawn`` from the thread that waits for the child (``PR_SET_PDEATHSIG`` fires when
    the *thread* that forked ends, so that thread must live as long as the child).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._live: set[subprocess.Popen[bytes]] = set()
        self.cancelled = threading.Event()

    def spawn(
        self,
        argv: Sequence[str],
        *,
        out: IO[bytes],
        cwd: Path | None = None,
        env: Mapping[str, str] | None = None,
        death_signal: int = signal.SIGKILL,
    ) -> subprocess.Popen[bytes]:
        """Start ``argv`` in its own process group, stdout and stderr to ``out``.

        ``death_signal`` is what the child gets when this thread ends: SIGKILL, or SIGTERM
        for a leader that ends its group itself (``thermbench.slam._guard``).

        Raises:
            Cancelled: ``cancel`` was called; nothing was started.
            OSError: The executable cannot be started.

        """
        parent = os.getpid()
        with self._lock:  # a cancel either sees this child or stops it from starting
            if self.cancelled.is_set():
                raise Cancelled
            proc = subprocess.Popen(
                argv,
                cwd=cwd,
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                env=env,
                start_new_session=True,  # its own process group, to end as a whole
                preexec_fn=lambda: _die_with_parent(parent, death_signal),  # noqa: PLW1509 (async-signal-safe: one syscall)
            )
            self._live.add(proc)
        return proc

    def wait(self, proc: subprocess.Popen[bytes], timeout_s: float | None) -> int:
        """Wait for ``proc``; then end what is left of its group and forget it.

        Raises:
            subprocess.TimeoutExpired: Not done within ``timeout_s``; the group is ended.
            Cancelled: ``cancel`` ended it.

        """
        try:
            code = proc.wait(timeout=timeout_s)
        finally:
            # Nothing it started (an X server, a helper) outlives the run; after a timeout
            # or an exception this is where the group is stopped. After a cancel, that is
            # ``cancel``'s to do, once for every group.
            if not self.cancelled.is_set():
                end_group(proc)
            proc.wait()
            with self._lock:
                self._live.discard(proc)
        if self.cancelled.is_set():
            raise Cancelled
        return code

    def cancel(self, *, grace_s: float = CANCEL_GRACE_S) -> None:
        """Refuse new children and end every live group: SIGTERM, ``grace_s``, SIGKILL."""
        with self._lock:
            self.cancelled.set()
            live = list(self._live)
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for proc in live:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(proc.pid, sig)
            deadline = time.monotonic() + grace_s
            while sig == signal.SIGTERM and time.monotonic() < deadline:
                live = [p for p in live if p.poll() is None or _group_alive(p.pid)]
                if not live:
                    return
                time.sleep(0.02)

    def kill_now(self) -> None:
        """SIGKILL every live group at once (a second Ctrl-C while ``cancel`` waits)."""
        self.cancelled.set()
        # No lock: this runs in a signal handler, maybe while the main thread holds it.
        for _ in range(3):
            with contextlib.suppress(RuntimeError):  # a worker forgot its child meanwhile
                live = list(self._live)
                break
        else:
            live = []
        for proc in live:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)


@dataclass(frozen=True)
class Ended:
    """How a supervised child ended.

    Attributes:
        returncode: Its exit status (negative: the signal); None when it ran past the
            timeout and its group was ended.
        wall_s: Wall time from start to end.
        log: Where its stdout and stderr went.
        cannot_start: Why the guard could not start the command (``guard`` only), else None.

    """

    returncode: int | None
    wall_s: float
    log: Path
    cannot_start: str | None = None


def supervise(
    argv: Sequence[str],
    *,
    log: Path,
    timeout_s: float | None,
    children: Children | None = None,
    cwd: Path | None = None,
    env: Mapping[str, str] | None = None,
    guard: bool = False,
) -> Ended:
    """Run ``argv`` to its end in its own process group, its output to ``log``.

    The log's first line is the command (``LOG_HEADER``), to repeat it by hand. Whatever
    is left of the group when the command ends, times out or fails is ended.

    Args:
        argv: The command.
        log: The file for its stdout and stderr (created or replaced).
        timeout_s: End it after this long (None: no limit).
        children: The registry to start it through, so that the caller can cancel it;
            None: one of its own.
        cwd: Its working directory (None: this process's).
        env: Its environment (None: this process's).
        guard: Run it under ``thermbench.slam._guard``, which leads the group and ends it
            when thermbench dies: for a user's executable, which may start others.

    Raises:
        Cancelled: The registry was cancelled, before or while it ran.
        OSError: The log cannot be written, or the command (the guard) cannot be started.

    """
    where = (Path(cwd) if cwd is not None else Path.cwd()).resolve()
    header = f'{LOG_HEADER}cd {shlex.quote(str(where))} && {shlex.join(argv)}\n'
    command = [sys.executable, '-m', 'thermbench.slam._guard', *argv] if guard else list(argv)
    children = children or Children()
    started = time.perf_counter()
    with log.open('wb') as out:
        out.write(os.fsencode(header))
        out.flush()
        proc = children.spawn(
            command,
            out=out,
            cwd=cwd,
            env=env,
            # The guard ends its group itself when it gets SIGTERM.
            death_signal=signal.SIGTERM if guard else signal.SIGKILL,
        )
        try:
            code: int | None = children.wait(proc, timeout_s)
        except subprocess.TimeoutExpired:
            code = None
    why = _cannot_start(log) if guard and code == CANNOT_START else None
    return Ended(code, time.perf_counter() - started, log, why)


def _cannot_start(log: Path) -> str | None:
    """Why the guard could not start its command, from its line in the log."""
    try:
        lines = log.read_text(encoding='utf-8', errors='replace').splitlines()
    except OSError:
        return None
    found = next((line for line in lines if line.startswith(CANNOT_START_LINE)), None)
    return found.split(': ', 1)[-1] if found else None
