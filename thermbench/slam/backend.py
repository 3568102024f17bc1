"""What every ORB-SLAM3 backend takes and gives back (embedded wheel or a user's binary).

A backend runs ORB-SLAM3 once on a TUM RGB-D sequence, in a run directory it may fill,
and reports what it left there. Choosing settings, vocabulary and the run directory, and
repeating runs, are the caller's (``thermbench.slam.run``); judging the trajectory is
``thermbench.evaluation``'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal, Protocol

if TYPE_CHECKING:
    from thermbench.slam.process import Children

Mode = Literal['rgbd', 'mono']

#: File names in a run directory (ORB-SLAM3's own names for the trajectories).
CAMERA_TRAJECTORY = 'CameraTrajectory.txt'
KEYFRAME_TRAJECTORY = 'KeyFrameTrajectory.txt'
TRACKING_CSV = 'tracking.csv'
LOG = 'orbslam3.log'
#: A session's plan (sequence, backend, mode, runs), written before its first run.
SESSION_JSON = 'session.json'


@dataclass(frozen=True)
class SlamJob:
    """One ORB-SLAM3 run.

    Attributes:
        sequence: The TUM RGB-D sequence directory (``rgb.txt``, ``associations.txt``...).
        settings: The validated ORB-SLAM3 settings file to use.
        vocabulary: The DBoW2 text vocabulary.
        run_dir: An existing, empty directory for everything the run writes.
        mode: ``rgbd`` (associations) or ``mono`` (rgb.txt only).
        timeout_s: Give up after this long (None: no limit).
        children: The registry the child is started through, so that the caller can end
            it (``run-slam`` on Ctrl-C); None: the run's own.

    """

    sequence: Path
    settings: Path
    vocabulary: Path
    run_dir: Path
    mode: Mode = 'rgbd'
    timeout_s: float | None = None
    children: Children | None = field(default=None, compare=False, repr=False)


@dataclass
class SlamResult:
    """What a run left in its run directory.

    Attributes:
        trajectory: ``CameraTrajectory.txt`` (TUM), None if none was written.
        keyframes: ``KeyFrameTrajectory.txt`` (TUM), None if none was written.
        log: ORB-SLAM3's own output (stdout and stderr, captured at the file descriptors).
        returncode: The ORB-SLAM3 process's exit status.
        wall_s: Wall time of the run.
        tracking: ``tracking.csv`` (per frame: stamp, state, tracked points, keyframe), when
            the backend can see per-frame state (the embedded one can, a binary cannot).
        warnings: Things that went wrong without spoiling the result (e.g. a crash at
            shutdown after the trajectory was saved).

    """

    trajectory: Path | None
    keyframes: Path | None
    log: Path
    returncode: int
    wall_s: float
    tracking: Path | None = None
    warnings: list[str] = field(default_factory=list)


class Backend(Protocol):
    """Runs ORB-SLAM3 once. Raises ``ThermbenchError`` (exit 1) when the run failed at run
    time (crash or timeout before a trajectory, tracking never initialised) and
    ``InputError`` (exit 2) when it cannot start (missing binary or extra)."""

    name: str

    def run(self, job: SlamJob) -> SlamResult:
        """Run ORB-SLAM3 on ``job``."""
        ...
