"""The idtracker.ai zebrafish recordings shipped in the trajectorytools wheel (GPL-3), and
ZebraZoom's example larvae in the zebrazoom wheel (AGPL-3).

The wheel is downloaded once with pip into a cache outside the repository
(``LIFEFISH_DATA_CACHE``, default ~/.cache/lifefish/trajectorytools) and read as a zip;
nothing of it is committed. Without network and cache the tests that need it skip
(fail where LIFEFISH_REQUIRE_EXTRAS names recordings, as tools/run_tests.sh does:
tests/optional.py).
"""

from __future__ import annotations

from pathlib import Path

from tests.optional import missing
from tools import fetch_recordings

CACHE = fetch_recordings.CACHE
SMALL = "test_trajectories_idtrackerai_with_border.npy"  # 8 fish, 28 fps, round arena
LARGE = "trajectories_with_points.npy"  # 15 fish, 32 fps, large arena
PLAIN = "test_trajectories.npy"  # a bare (T, N, 2) array without frame rate
LARVA_M = 0.004  # body length of ZebraZoom's larvae (5-7 days old: about 4 mm)


def wheel(package: str = "trajectorytools") -> Path:
    """The cached wheel of ``package``, downloaded on first use; skips the test if that
    fails."""
    try:
        return fetch_recordings.wheel(CACHE, package)
    except OSError as e:
        missing("recordings", f"the {package} wheel is not available ({e}); it is "
                "downloaded with pip on first use (python3 tools/fetch_recordings.py)")


def recording(name: str, folder: Path) -> Path:
    """``name`` from the wheel's trajectorytools/data, extracted into ``folder``."""
    wheel()
    return fetch_recordings.extract(name, folder)


def zebrazoom_example(example: str, folder: Path) -> Path:
    """ZebraZoom's ``example`` (larvae in 12 wells) from the zebrazoom wheel, extracted
    into ``folder``; skips the test without network and cache."""
    wheel("zebrazoom")
    return fetch_recordings.extract_zebrazoom(example, folder)
