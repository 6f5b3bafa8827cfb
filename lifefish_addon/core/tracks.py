"""Tracked recordings of real fish in: idtracker.ai / trajectorytools .npy, plain CSV and
ZebraZoom's results (``zebrazoom.py``).

Everything is data only. A ``.npy`` of an object array is a pickle: it is read by a
restricted unpickler that resolves only the numpy globals needed to rebuild plain arrays
and scalars, and the result must be a dict of text keys to numbers, text, numeric arrays
or nested dicts of those. Anything else is refused with one line (``TrackError``).

A recording becomes a ``Recording``: positions (T, N, 2 or 3) in body lengths (BL) on a
regular frame grid, NaN where a fish is not tracked, the arena border as a polygon in
BL, centred on the arena. Gaps up to ``MAX_GAP_S`` are interpolated; longer ones stay
NaN, so every statistic treats them as breaks in the track (nothing is invented). A
tracking jump (``blank_jumps``: one step far longer than both its neighbours) is blanked
to a break as well.
"""

from __future__ import annotations

import csv
import io
import math
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import zebrazoom
from .analysis import border_distance, circle_polygon, fitted_circle

try:  # numpy 2
    from numpy._core import multiarray as _multiarray
except ImportError:  # numpy 1.x
    from numpy.core import multiarray as _multiarray

MAX_GAP_S = 0.25
JUMP_RATIO = 4.0  # a step this many times longer than both its neighbours ...
JUMP_PERCENTILE = 99.0  # ... and longer than this percentile of all steps is a jump
MIN_DATA_S = 2.0
HELD_BL, HELD_SHARE = 0.5, 0.01  # a border holds its tracks: 99% within 0.5 BL of it
EDGE_BL = 0.5  # a tracked centre keeps half a body inside the glass
CHUNK = 4096  # points per pass of the border tests
MAX_FILE_BYTES = 512 * 1024 * 1024
_NUMPY_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"): _multiarray._reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): _multiarray._reconstruct,
    ("numpy.core.multiarray", "scalar"): _multiarray.scalar,
    ("numpy._core.multiarray", "scalar"): _multiarray.scalar,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
}


class TrackError(ValueError):
    """A recording that cannot be used; the message is one line naming the fix."""


@dataclass(frozen=True)
class Recording:
    """Tracks on a regular grid, in body lengths, centred on the arena.

    ``position`` is (T, N, D) with D = 2 (top view x, y) or 3 (z = height), NaN where
    not tracked; ``arena`` is the border polygon (K, 2) in BL; ``unit_per_bl`` the body
    length in the file's units; ``body_length_m`` the real body length in metres.
    """

    position: np.ndarray
    fps: float
    arena: np.ndarray
    body_length_m: float
    unit_per_bl: float
    source: str
    jumps: int = 0  # tracking jumps blanked on loading (``blank_jumps``)

    @property
    def duration_s(self) -> float:
        return (self.position.shape[0] - 1) / self.fps

    def round_arena(self) -> tuple[float, float, float] | None:
        """(cx, cy, r) in BL when the arena's border is a circle (a round arena), else
        None (``analysis.fitted_circle``)."""
        return fitted_circle(self.arena)

    def arena_size_m(self) -> np.ndarray:
        """Width and depth (x, y) of the arena's bounding box in metres."""
        return (self.arena.max(axis=0) - self.arena.min(axis=0)) * self.body_length_m

    def window(self, start_s: float, stop_s: float) -> Recording:
        """The frames from ``start_s`` up to ``stop_s`` (same arena and units)."""
        a, b = int(round(start_s * self.fps)), int(round(stop_s * self.fps))
        return Recording(self.position[a:b].copy(), self.fps, self.arena,
                         self.body_length_m, self.unit_per_bl, self.source, self.jumps)


# ------------------------------------------------------------------ restricted npy
def _latin1(obj: Any, encoding: str = "utf-8") -> bytes:
    """``_codecs.encode`` as protocol-2 pickles use it for raw array bytes only."""
    if not isinstance(obj, str) or encoding.lower() not in ("latin1", "latin-1"):
        raise pickle.UnpicklingError("codecs.encode is allowed only for latin1 bytes")
    return obj.encode("latin1")


class _ArrayUnpickler(pickle.Unpickler):
    """Resolves only numpy's array/scalar reconstruction globals; nothing else runs."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("_codecs", "encode"):
            return _latin1
        found = _NUMPY_GLOBALS.get((module, name))
        if found is None:
            raise pickle.UnpicklingError(f"global {module}.{name} is not allowed")
        return found


def _plain(value: Any, where: str, depth: int = 0) -> Any:
    """``value`` if it is plain data (numbers, text, numeric arrays, dicts), else raise."""
    if isinstance(value, dict) and depth < 4:
        for k, v in value.items():
            if not isinstance(k, str):
                raise TrackError(f"{where}: key {k!r} is not text")
            _plain(v, f"{where}.{k}", depth + 1)
        return value
    if isinstance(value, np.ndarray) and value.dtype.kind in "biufUS":
        return value
    if isinstance(value, (bool, int, float, str, type(None), np.bool_, np.number, np.str_)):
        return value
    raise TrackError(f"{where}: {type(value).__name__} is not plain data (numbers, text, "
                     "numeric arrays); refusing the file")


def _unpickle(fh: io.BufferedReader, source: str) -> dict:
    try:
        obj = _ArrayUnpickler(fh).load()
    except TrackError:
        raise
    except Exception as e:  # any malformed or forbidden pickle: one line
        raise TrackError(f"{source}: refused to unpickle ({e}); only a plain dict of "
                         "arrays and numbers is read") from None
    if isinstance(obj, np.ndarray) and obj.dtype == object and obj.shape == ():
        obj = obj.item()
    if not isinstance(obj, dict):
        raise TrackError(f"{source}: the pickled content is a {type(obj).__name__}, not "
                         "the dict of an idtracker.ai trajectories file")
    return _plain(obj, source)


def read_npy(path: str | Path) -> dict:
    """The dict inside an idtracker.ai .npy, or {'trajectories': array} for a plain one."""
    path = Path(path)
    with open(path, "rb") as fh:
        try:
            version = np.lib.format.read_magic(fh)
            read = {(1, 0): np.lib.format.read_array_header_1_0,
                    (2, 0): np.lib.format.read_array_header_2_0}.get(version)
            if read is None:
                raise ValueError(f"unsupported .npy version {version}")
            shape, fortran, dtype = read(fh)
        except ValueError as e:
            raise TrackError(f"{path.name}: not a .npy file ({e})") from None
        if dtype.hasobject:
            return _unpickle(fh, path.name)
    arr = np.load(path, allow_pickle=False)
    return {"trajectories": arr}


def _number(d: dict, key: str, source: str) -> float | None:
    if key not in d or d[key] is None:
        return None
    v = np.asarray(d[key])
    if v.dtype.kind not in "biuf" or v.size != 1:
        raise TrackError(f"{source}: {key} must be one number, got {d[key]!r}")
    return float(v.ravel()[0])


def _npy_tracks(path: Path) -> tuple[np.ndarray, float | None, float | None, Any]:
    d = read_npy(path)
    if "trajectories" not in d:
        raise TrackError(f"{path.name}: no 'trajectories' array (keys: {sorted(d)})")
    traj = np.asarray(d["trajectories"])
    if traj.dtype.kind not in "iuf" or traj.ndim != 3 or traj.shape[2] not in (2, 3):
        raise TrackError(f"{path.name}: trajectories must be numbers shaped (T, N, 2 or 3),"
                         f" got {traj.dtype} {traj.shape}")
    border = None
    setup = d.get("setup_points")
    if isinstance(setup, dict) and "border" in setup:
        border = np.asarray(setup["border"], dtype=float)
        if border.ndim != 2 or border.shape[1] != 2 or len(border) < 3:
            raise TrackError(f"{path.name}: setup_points.border must be (K >= 3, 2)")
    return (traj.astype(float), _number(d, "frames_per_second", path.name),
            _number(d, "body_length", path.name), border)


# ------------------------------------------------------------------------------ csv
def _cell(text: str, line: int, col: str, source: str) -> float:
    t = text.strip()
    if t == "" or t.lower() == "nan":
        return math.nan
    try:
        v = float(t)
    except ValueError:
        raise TrackError(f"{source} line {line}: {col} = {text!r} is not a number") from None
    if not math.isfinite(v):
        raise TrackError(f"{source} line {line}: {col} = {text!r} must be finite or empty")
    return v


def _csv_rows(path: Path) -> tuple[list[str], str, np.ndarray]:
    """Track ids, the time column's name ('frame' or 'time') and rows (M, 1 + D)."""
    with open(path, newline="", encoding="utf-8-sig") as fh:
        reader = csv.reader(fh)
        header = [h.strip().lower() for h in next(reader, [])]
        tcol = "frame" if "frame" in header else "time"
        missing = [c for c in ("track", tcol, "x", "y") if c not in header]
        if missing:
            raise TrackError(f"{path.name}: missing column(s) {', '.join(missing)}; the "
                             "header must be track,frame,x,y[,z] (or time for frame)")
        cols = [tcol, "x", "y"] + (["z"] if "z" in header else [])
        idx = [header.index(c) for c in cols]
        ids, rows = [], []
        for line, rec in enumerate(reader, start=2):
            if not rec or all(not c.strip() for c in rec):
                continue
            if len(rec) < len(header):
                raise TrackError(f"{path.name} line {line}: {len(rec)} fields, the header "
                                 f"has {len(header)}")
            ids.append(rec[header.index("track")].strip())
            rows.append([_cell(rec[i], line, c, path.name) for i, c in zip(idx, cols)])
    if not rows:
        raise TrackError(f"{path.name}: no data rows under the header")
    return ids, tcol, np.array(rows, dtype=float)


def _csv_tracks(path: Path, fps: float | None) -> tuple[np.ndarray, float]:
    ids, tcol, rows = _csv_rows(path)
    t = rows[:, 0]
    if np.isnan(t).any():
        raise TrackError(f"{path.name}: every row needs a {tcol}")
    if tcol == "time":
        if fps is None:
            steps = np.diff(np.unique(t))
            fps = 1.0 / float(np.median(steps)) if steps.size else math.nan
        frames = np.round(t * fps)
    else:
        frames = t
        if fps is None:
            raise TrackError(f"{path.name}: a frame column needs the frame rate: give --fps")
    if np.any(frames != np.round(frames)):
        raise TrackError(f"{path.name}: frame numbers must be whole numbers")
    names, track = np.unique(np.array(ids), return_inverse=True)
    first = int(frames.min())
    frames = frames.astype(np.int64) - first
    span = int(frames.max()) + 1
    uniq, counts = np.unique(track * span + frames, return_counts=True)
    if np.any(counts > 1):
        k = int(uniq[np.argmax(counts > 1)])
        raise TrackError(f"{path.name}: duplicate rows for track {names[k // span]} at "
                         f"{tcol} {t[(track == k // span) & (frames == k % span)][0]:g}: "
                         f"keep one row per track and {tcol}")
    pos = np.full((int(frames.max()) + 1, len(names), rows.shape[1] - 1), np.nan)
    pos[frames, track] = rows[:, 1:]
    return pos, float(fps)


# ------------------------------------------------------------------------------ gaps
def finite_runs(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and stops (exclusive) of the runs of True in a 1-D boolean array."""
    v = np.concatenate(([False], np.asarray(valid, bool), [False])).astype(np.int8)
    edges = np.flatnonzero(np.diff(v))
    return edges[0::2], edges[1::2]


def fill_gaps(position: np.ndarray, fps: float, max_gap_s: float = MAX_GAP_S) -> np.ndarray:
    """Linear interpolation across interior gaps of at most ``max_gap_s`` per fish.

    A sample is missing when any coordinate is NaN. Longer gaps, and missing samples
    before the first or after the last tracked one, stay NaN (the track is split).
    """
    pos = np.array(position, dtype=float)
    pos[np.isnan(pos).any(axis=-1)] = np.nan
    limit = int(math.floor(max_gap_s * fps + 1e-9))
    for k in range(pos.shape[1]):
        starts, stops = finite_runs(np.isnan(pos[:, k, 0]))
        for a, b in zip(starts, stops):
            if a == 0 or b == pos.shape[0] or b - a > limit:
                continue
            w = (np.arange(a, b) - (a - 1)) / (b - a + 1.0)
            pos[a:b, k] = pos[a - 1, k] + w[:, None] * (pos[b, k] - pos[a - 1, k])
    return pos


def blank_jumps(position: np.ndarray) -> tuple[np.ndarray, int]:
    """Positions (T, N, D) with the tracker's jumps blanked, and how many there were.

    A jump is one step (frame to frame) JUMP_RATIO times longer than both its
    neighbours and longer than the JUMP_PERCENTILE of all steps (a fish's fast, not a
    resting fish's one-pixel flicker), between two steps that move (a tracker that
    holds a resting fish, as ZebraZoom does, times the bout's start itself): the tracker
    lost the fish for a frame and caught it up (the 8 zebrafish: 14.7, 1.9, then 49.2
    and 2.3 BL/s). No fish moves so: a burst's speed rises over frames and its coast
    lasts tenths of a second. Both ends of the step become NaN, a break that stays (not
    interpolated).
    """
    pos = np.array(position, dtype=float)
    step = np.sqrt(np.sum(np.diff(pos, axis=0) ** 2, axis=-1))  # (T - 1, N)
    if step.shape[0] < 3 or not np.isfinite(step).any():
        return pos, 0
    mid, around = step[1:-1], np.fmax(step[:-2], step[2:])  # fmax: one NaN side is skipped
    with np.errstate(invalid="ignore"):
        jump = ((mid > JUMP_RATIO * around) & (mid > np.nanpercentile(step, JUMP_PERCENTILE))
                & (np.fmin(step[:-2], step[2:]) > 0.0))
    t, k = np.nonzero(jump)
    pos[t + 1, k] = np.nan
    pos[t + 2, k] = np.nan
    return pos, int(t.size)


# ----------------------------------------------------------------------------- load
def _arena_polygon(arena: Any, border: Any, pos: np.ndarray, unit: float) -> np.ndarray:
    """Arena polygon in file units: the flag's box or circle, else the file's border
    where it holds the tracks (``holds``), else the water as the tracks show it: their
    bounding box grown by EDGE_BL (a border the fish cross is not the water's edge, and
    a fish's centre keeps half a body from the glass, as a simulated one does)."""
    if arena is not None and len(arena) == 4 and arena[0] == "circle":
        cx, cy, r = (float(v) for v in arena[1:])
        if not (math.isfinite(cx) and math.isfinite(cy) and math.isfinite(r) and r > 0):
            raise TrackError(f"arena circle {cx:g},{cy:g},{r:g}: need a finite centre and "
                             "a positive radius R")
        return circle_polygon(cx, cy, r)
    if arena is not None:
        x0, y0, x1, y1 = (float(v) for v in arena)
        if not (x1 > x0 and y1 > y0):
            raise TrackError(f"arena {x0:g},{y0:g},{x1:g},{y1:g}: need X0 < X1 and Y0 < Y1")
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    xy = pos[..., :2].reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    if border is not None and holds(np.asarray(border, dtype=float), xy, unit):
        return np.asarray(border, dtype=float)
    lo, hi = xy.min(axis=0) - EDGE_BL * unit, xy.max(axis=0) + EDGE_BL * unit
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def holds(polygon: np.ndarray, xy: np.ndarray, unit: float = 1.0) -> bool:
    """Whether at most HELD_SHARE of the points (M, 2) lie more than HELD_BL (``unit``
    file units per BL) outside the closed polygon (K, 2). In chunks of CHUNK points
    (the edge tables are M x K), the distance only for the points outside."""
    if not xy.size:
        return True
    far = 0
    for part in np.array_split(xy, max(1, len(xy) // CHUNK)):
        out = part[~inside(part, polygon)]
        far += int(np.count_nonzero(border_distance(out, polygon) > HELD_BL * unit))
    return far <= HELD_SHARE * len(xy)


def inside(xy: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Whether each point (M, 2) is inside the closed polygon (K, 2), by the even-odd
    rule (a ray to +x crosses its edges an odd number of times)."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    x, y = xy[:, :1], xy[:, 1:2]
    spans = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        at = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (np.count_nonzero(spans & (x < at), axis=1) % 2) == 1


def _check(pos: np.ndarray, fps: float | None, unit: float | None, source: str) -> None:
    if fps is None or not (math.isfinite(fps) and fps > 0):
        raise TrackError(f"{source}: frame rate {fps!r} must be a positive number: give "
                         "--fps")
    if unit is None or not (math.isfinite(unit) and unit > 0):
        raise TrackError(f"{source}: body length {unit!r} must be a positive number in "
                         "the file's units: give --body-length")
    longest = 0
    for k in range(pos.shape[1]):
        starts, stops = finite_runs(~np.isnan(pos[:, k, 0]))
        longest = max([longest, *(stops - starts)])
    if longest < MIN_DATA_S * fps:
        raise TrackError(f"{source}: the longest unbroken track is {longest / fps:.2f} s; "
                         f"need at least {MIN_DATA_S:g} s of data")


def load_tracks(path: str | Path, *, body_length_m: float, fps: float | None = None,
                body_length: float | None = None, arena: Any = None) -> Recording:
    """Read a .npy or .csv recording into a ``Recording`` (see the module docstring).

    ``fps`` and ``body_length`` (file units) override the file's own; a CSV without a
    body length is taken to be in metres. ``arena`` is a box (X0, Y0, X1, Y1) or a
    circle ("circle", CX, CY, R) in file units.
    """
    path = Path(path)
    if not path.is_file():
        raise TrackError(f"{path}: no such file")
    if path.stat().st_size > MAX_FILE_BYTES:
        raise TrackError(f"{path.name}: larger than {MAX_FILE_BYTES >> 20} MiB")
    if not (math.isfinite(body_length_m) and body_length_m > 0):
        raise TrackError(f"body length {body_length_m!r} m must be a positive number")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise TrackError(f"--fps {fps!r}: must be a positive number")
    border = None
    if path.suffix.lower() == ".npy":
        pos, file_fps, file_bl, border = _npy_tracks(path)
    elif path.suffix.lower() == ".csv":
        pos, file_fps = _csv_tracks(path, fps)
        file_bl = body_length_m
    elif zebrazoom.is_results(path):
        try:
            pos, file_fps, mm, border = zebrazoom.read_results(path, fps)
        except zebrazoom.ZebraZoomError as e:
            raise TrackError(str(e)) from None
        file_bl = body_length_m * 1000.0 / mm if mm else None  # pixels per BL
    else:
        raise TrackError(f"{path.name}: unknown format; give an idtracker.ai .npy, a "
                         ".csv with track,frame,x,y or ZebraZoom's results_*.txt")
    fps = fps if fps is not None else file_fps
    unit = body_length if body_length is not None else file_bl
    _check(pos, fps, unit, path.name)
    poly = _arena_polygon(arena, border, pos, unit)
    centre = (poly.min(axis=0) + poly.max(axis=0)) / 2.0
    pos, jumps = blank_jumps(fill_gaps(pos, fps))
    pos[..., :2] -= centre
    return Recording(pos / unit, float(fps), (poly - centre) / unit, float(body_length_m),
                     float(unit), path.name, jumps)
