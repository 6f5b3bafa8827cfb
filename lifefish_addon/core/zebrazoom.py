"""ZebraZoom results (``results_*.txt``, JSON) as tracks: larvae swimming in bouts.

ZebraZoom (zebrazoom.org) reports each well's animals as a list of bouts, each with the
head's position on every frame of the bout (``HeadX``, ``HeadY``, pixels in the well's
own frame). Between two bouts it saw no movement: the larva rests where its bout ended,
so the track holds that position until the next bout starts. Before the first bout and
after the last the track is NaN (not seen). Each well becomes one track in a shared
well-shaped arena (its wells' largest size), so the recording reads as N fish in one
well; the fish never meet (each swam in its own).

The frame rate (``videoFPS``) and the pixel size in mm (``videoPixelSize``) come from
``configUsed.json`` beside the results, or from --fps (and the positions are then in
pixels with --body-length in pixels). Plain JSON only: nothing in the file is executed.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

MARKER = "wellPoissMouv"


class ZebraZoomError(ValueError):
    """A results file that cannot be used; the message names the fix."""


def is_results(path: Path) -> bool:
    """Whether ``path`` is a JSON file holding ZebraZoom's per-well bouts."""
    if path.suffix.lower() not in (".txt", ".json"):
        return False
    with open(path, "rb") as fh:
        head = fh.read(4096)
    return MARKER.encode() in head


def _config(path: Path) -> dict:
    cfg = path.with_name("configUsed.json")
    if not cfg.is_file():
        return {}
    try:
        d = json.loads(cfg.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise ZebraZoomError(f"{cfg.name}: not JSON ({e})") from None
    return d if isinstance(d, dict) else {}


def _positive(d: dict, key: str) -> float | None:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or v <= 0:
        return None
    return float(v)


def _bouts(d: dict, source: str) -> list[list[dict]]:
    wells = d.get(MARKER)
    if not isinstance(wells, list) or not wells:
        raise ZebraZoomError(f"{source}: '{MARKER}' must be a list of wells")
    tracks = []
    for well in wells:
        if not isinstance(well, list):
            raise ZebraZoomError(f"{source}: each well must be a list of animals")
        tracks.extend(a for a in well if isinstance(a, list) and a)
    if not tracks:
        raise ZebraZoomError(f"{source}: no well has a bout")
    return tracks


def _parsed(bouts: list[dict], first: int, source: str) -> list[tuple[int, int, np.ndarray]]:
    """Each bout as (first frame, last frame, head positions (frames, 2)), frames
    counted from ``first``, in order."""
    out = []
    for b in bouts:
        try:
            a, e = int(b["BoutStart"]) - first, int(b["BoutEnd"]) - first
            xy = np.column_stack([np.asarray(b["HeadX"], float), np.asarray(b["HeadY"], float)])
        except (KeyError, TypeError, ValueError):
            raise ZebraZoomError(f"{source}: a bout needs BoutStart, BoutEnd, HeadX and "
                                 "HeadY (numbers)") from None
        if a < 0 or e < a or len(xy) != e - a + 1:
            raise ZebraZoomError(f"{source}: bout {a + first}-{e + first} has {len(xy)} "
                                 "head positions; need one per frame")
        out.append((a, e, xy))
    return sorted(out, key=lambda bout: bout[0])


def _track(bouts: list[tuple[int, int, np.ndarray]], frames: int) -> np.ndarray:
    """(frames, 2) head positions: the bouts' frames, held at rest between bouts."""
    out = np.full((frames, 2), np.nan)
    for k, (a, e, xy) in enumerate(bouts):
        out[a:e + 1] = xy
        if k + 1 < len(bouts):
            out[e + 1:bouts[k + 1][0]] = xy[-1]  # rest until the next bout
    return out


def read_results(path: Path, fps: float | None) -> tuple[np.ndarray, float | None,
                                                        float | None, np.ndarray | None]:
    """(positions (T, N, 2), fps, mm per file unit or None, the well's box polygon, or
    None without well sizes: the loader then takes the tracks' bounding box)."""
    try:
        d: Any = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise ZebraZoomError(f"{path.name}: not JSON ({e})") from None
    if not isinstance(d, dict):
        raise ZebraZoomError(f"{path.name}: not a ZebraZoom results object")
    cfg = _config(path)
    fps = fps if fps is not None else _positive(cfg, "videoFPS")
    mm = _positive(cfg, "videoPixelSize")
    first = d.get("firstFrame", 1)
    first = first if isinstance(first, int) else 1
    tracks = [_parsed(t, first, path.name) for t in _bouts(d, path.name)]
    frames = max(bout[1] for t in tracks for bout in t) + 1
    pos = np.stack([_track(t, frames) for t in tracks], axis=1)
    sizes = [(w.get("lengthX"), w.get("lengthY")) for w in d.get("wellPositions", [])
             if isinstance(w, dict)]
    sizes = [s for s in sizes if all(isinstance(v, (int, float)) and v > 0 for v in s)]
    if not sizes:
        return pos, fps, mm, None
    wx, wy = np.max(np.asarray(sizes, float), axis=0)
    return pos, fps, mm, np.array([[0.0, 0.0], [wx, 0.0], [wx, wy], [0.0, wy]])
