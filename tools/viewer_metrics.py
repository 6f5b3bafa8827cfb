"""What a viewer sees, measured (issue 11): bodies through bodies, tank use, jolts.

    python tools/viewer_metrics.py            # today's figures as a markdown table

The functions take the arrays of a ``SimResult`` (``res.arrays()`` or an npz) and use
numpy only, so the tests can call them on any run.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lifefish_addon.core import analysis, collision  # noqa: E402
from lifefish_addon.core.neighbours import close_pairs  # noqa: E402

TANK_SIZE = (0.9, 0.45, 0.45)


def forward(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Body forward axes (..., 3) from yaw and pitch."""
    cp = np.cos(pitch)
    return np.stack([cp * np.cos(yaw), cp * np.sin(yaw), np.sin(pitch)], axis=-1)


def body_contacts(data, thickness: float = 0.25, axis_bl: float = 0.2) -> dict:
    """Shares of frames with two capsules intersecting and with two axes closer than
    ``axis_bl`` body lengths (each axis one body length along the forward axis)."""
    pos, length = np.asarray(data["position"]), np.asarray(data["body_length"])
    fwd = forward(np.asarray(data["yaw"]), np.asarray(data["pitch"]))
    th = np.full(len(length), float(thickness))
    bare = np.zeros(len(length))
    hit, close = np.zeros(len(pos), bool), np.zeros(len(pos), bool)
    for t in range(len(pos)):
        p, f = pos[t].T, fwd[t].T  # a frame's (N, 3) rows as the core's (3, n) columns
        i, j = close_pairs(p, float(length.max()) * (1.0 + axis_bl))
        i, j = i[i < j], j[i < j]
        a, b, r = collision.capsules(p, f, length, th)
        hit[t] = np.any(collision.gaps(a, b, r, i, j)[0] < 0)
        a, b, r = collision.capsules(p, f, length, bare)
        axis = collision.gaps(a, b, r, i, j)[0]
        close[t] = np.any(axis < axis_bl * 0.5 * (length[i] + length[j]))
    return {"intersecting_frames": float(hit.mean()), "axes_close_frames": float(close.mean())}


def tank_use(data) -> dict:
    """Height used (5-95 percentiles of the centres, share of the tank height) and the
    share of samples within 1 BL of the glass, the bottom or the surface."""
    local = analysis.tank_frame_positions(np.asarray(data["position"]),
                                          np.asarray(data["tank_matrix"]))
    size = np.asarray(data["tank_size"])
    z = local[..., 2]
    lo, hi = np.percentile(z, [5, 95])
    gap = size / 2.0 - np.abs(local)  # to the nearest face along each axis
    near = np.any(gap < np.asarray(data["body_length"])[None, :, None], axis=2)
    return {"height_used": float((hi - lo) / size[2]), "near_boundary": float(near.mean())}


def containment_share(data) -> float:
    """Hard-containment uses per fish-step (tank and obstacles)."""
    cfg = json.loads(str(data["params"]))["config"]
    steps = int(np.floor((cfg["n_frames"] - 1) / cfg["fps"] / cfg["dt"] + 1e-9)) + 1
    return float(np.sum(data["contained_count"]) / (len(data["body_length"]) * steps))


def skewness_pair(data) -> tuple[float, float]:
    """Acceleration skewness (eq. 1) from the held ``speed`` channel, and from the speed
    sampled consistently with the positions (|dp| * fps between frames)."""
    fps = float(data["fps"])
    held = analysis.skewness(analysis.accelerations(np.asarray(data["speed"]), fps).ravel())
    pos = np.asarray(data["position"])
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=2) * fps
    return held, analysis.skewness(analysis.accelerations(speed, fps).ravel())


def _run(preset: str, n: int, fps: float, seconds: float = 60.0, seed: int = 0):
    from lifefish_addon.core.params import load_preset
    from lifefish_addon.core.simulate import SimConfig, Tank, simulate

    tank = Tank(np.eye(4), np.array(TANK_SIZE))
    cfg = SimConfig(tank=tank, fps=fps, n_frames=int(seconds * fps) + 1, seed=seed)
    return simulate([load_preset(preset)] * n, cfg).arrays()


def main() -> int:
    print("| run | intersecting frames (0.25 BL capsules) | axes < 0.2 BL | height used "
          "(5-95%) | within 1 BL of glass/bottom/surface | hard containment per "
          "fish-step |")
    print("|---|---:|---:|---:|---:|---:|")
    for preset, n in (("sapphire_devil", 12), ("neon_tetra", 40), ("p4", 12)):
        d = _run(preset, n, 24.0)
        c, u = body_contacts(d), tank_use(d)
        print(f"| {preset} x {n}, 60 s, 24 fps | {c['intersecting_frames']:.1%} | "
              f"{c['axes_close_frames']:.1%} | {u['height_used']:.0%} | "
              f"{u['near_boundary']:.1%} | {containment_share(d):.3%} |")
    print()
    print("| preset (10 fish, 60 s) | fps | skewness, held speed | skewness, speed from "
          "positions |")
    print("|---|---:|---:|---:|")
    for preset in ("p4", "sapphire_devil"):
        for fps in (24.0, 30.0, 60.0):
            held, consistent = skewness_pair(_run(preset, 10, fps, seed=3))
            print(f"| {preset} | {fps:g} | {held:+.2f} | {consistent:+.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
