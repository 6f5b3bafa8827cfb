"""Fetch the public zebrafish recordings the real-fish examples of docs/REAL_FISH.md use.

The idtracker.ai recordings of adult zebrafish ship inside the ``trajectorytools`` wheel
on PyPI (GPL-3), and ZebraZoom's example results of zebrafish larvae in 12 wells inside
the ``zebrazoom`` wheel (AGPL-3); neither is part of this repository. This downloads each
wheel once with pip into a cache outside the repository (``LIFEFISH_DATA_CACHE``, default
~/.cache/lifefish/trajectorytools) and extracts ``trajectorytools/data/*.npy`` and
``zebrazoom/ZZoutput/exampleN/`` (``results_exampleN.txt`` with its ``configUsed.json``,
into ``zebrazoom/exampleN/``).

    python tools/fetch_recordings.py            # into out/recordings/
    python tools/fetch_recordings.py --out DIR
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import zipfile
from pathlib import Path

CACHE = Path(os.environ.get("LIFEFISH_DATA_CACHE",
                            Path.home() / ".cache" / "lifefish" / "trajectorytools"))
DATA = "trajectorytools/data/"
ZZ_DATA = "zebrazoom/ZZoutput/"
ZZ_FILES = ("results_{}.txt", "configUsed.json")


def wheel(cache: Path = CACHE, package: str = "trajectorytools") -> Path:
    """The cached wheel of ``package``, downloaded with pip on first use.

    Raises OSError (with pip's reason) when it cannot be had.
    """
    found = sorted(cache.glob(f"{package}-*.whl"))
    if not found:
        cache.mkdir(parents=True, exist_ok=True)
        try:
            subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "-q",
                            package, "-d", str(cache)], check=True,
                           capture_output=True, text=True, timeout=300)
        except subprocess.CalledProcessError as e:
            raise OSError(f"pip download {package} failed: {e.stderr.strip()[-200:]}"
                          ) from None
        except subprocess.TimeoutExpired:
            raise OSError(f"pip download {package} timed out") from None
        found = sorted(cache.glob(f"{package}-*.whl"))
        if not found:
            raise OSError(f"pip download gave no {package} wheel")
    return found[-1]


def zebrazoom_examples(cache: Path = CACHE) -> list[str]:
    """The example folders (``example1`` ...) in the zebrazoom wheel that hold results."""
    with zipfile.ZipFile(wheel(cache, "zebrazoom")) as z:
        have = set(z.namelist())
    names = {n[len(ZZ_DATA):].split("/")[0] for n in have if n.startswith(ZZ_DATA)}
    return sorted(e for e in names if f"{ZZ_DATA}{e}/results_{e}.txt" in have)


def extract_zebrazoom(example: str, folder: Path, cache: Path = CACHE) -> Path:
    """ZebraZoom's ``example`` results and config into ``folder``/zebrazoom/``example``/;
    returns the results file."""
    out = folder / "zebrazoom" / example
    out.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(wheel(cache, "zebrazoom")) as z:
        for name in ZZ_FILES:
            name = name.format(example)
            (out / name).write_bytes(z.read(f"{ZZ_DATA}{example}/{name}"))
    return out / f"results_{example}.txt"


def extract(name: str, folder: Path, cache: Path = CACHE) -> Path:
    """Recording ``name`` from the wheel's data folder, written into ``folder``."""
    with zipfile.ZipFile(wheel(cache)) as z:
        data = z.read(DATA + name)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_bytes(data)
    return path


def names(cache: Path = CACHE) -> list[str]:
    """The .npy recordings inside the wheel."""
    with zipfile.ZipFile(wheel(cache)) as z:
        return sorted(n[len(DATA):] for n in z.namelist()
                      if n.startswith(DATA) and n.endswith(".npy"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/recordings", help="folder for the recordings")
    args = ap.parse_args(argv)
    try:
        for name in names():
            print(extract(name, Path(args.out)))
        for example in zebrazoom_examples():
            print(extract_zebrazoom(example, Path(args.out)))
    except OSError as e:
        print(f"fetch_recordings: {e}; check the network to PyPI or set "
              "LIFEFISH_DATA_CACHE to a folder holding the wheel", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
