"""The reference cases of tests/test_reference.py, and how they are compared.

    python tests/reference_cases.py     # write tests/data/reference/<case>.npz

Each case is small (a few fish, a few seconds). One reference set serves every numpy
version and every CPU: numpy's transcendental functions differ in the last bits between
releases (1.26 against 2.4) and between SIMD paths of one release (AVX2 against AVX-512),
which moves these runs by at most about 2e-13. So floats are compared to ``ATOL``,
integer channels exactly, and the per-fish step counters to a stated slack (``differences``).
Regenerate only in a commit that changes behaviour on purpose, and say why in its message.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from lifefish_addon.core.params import load_preset  # noqa: E402
from lifefish_addon.core.simulate import Points, SdfGrid, SimConfig, Tank, simulate  # noqa: E402

OUT_DIR = ROOT / "tests" / "data" / "reference"
TANK = Tank(np.eye(4), np.array([0.9, 0.45, 0.45]))
FPS = 24


def _frames(seconds: float) -> int:
    return int(seconds * FPS) + 1


def _rotated_tank() -> Tank:
    """A tank turned 30 degrees about Z and moved: the non-aligned code paths."""
    a = np.radians(30.0)
    m = np.eye(4)
    m[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    m[:3, 3] = [0.2, -0.1, 0.05]
    return Tank(m, np.array([0.9, 0.45, 0.45]))


def _rock(tank: Tank, radius: float = 0.07, h: float = 0.015) -> SdfGrid:
    """A sphere at the tank's centre on a grid covering the tank."""
    c = tank.matrix[:3, 3]
    lo, hi = c - 0.5, c + 0.5
    axes = [np.arange(lo[i], hi[i] + h, h) for i in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    return SdfGrid(lo, h, np.linalg.norm(g - c, axis=-1) - radius)


def _world_case():
    """Food, an obstacle, a predator and a goal, in a rotated tank, sensing every 50 ms."""
    tank = _rotated_tank()
    c = tank.matrix[:3, 3]
    fp = (load_preset("sapphire_devil").replace("startle", distance=0.15, calm_time=1.0)
          .replace("goal", weight=0.5, radius=0.05))
    food = Points(np.array([0.0, 4.0]),
                  np.stack([c + [[0.2, 0.05, 0.0], [-0.25, 0.0, 0.1], [0.0, -0.1, -0.1]],
                            c + [[0.2, 0.05, -0.15], [-0.25, 0.0, -0.15],
                                 [0.0, -0.1, -0.15]]]))
    predator = Points(np.array([0.0, 2.0, 4.0]),
                      np.stack([[c + [0.6, 0.0, 0.0]], [c + [0.0, 0.0, 0.0]],
                                [c + [-0.6, 0.0, 0.0]]]))
    goal = Points(np.zeros(1), (c + [0.25, 0.1, 0.0])[None])
    cfg = SimConfig(tank=tank, fps=FPS, n_frames=_frames(4), seed=7, sense_interval=0.05,
                    food=food, obstacles=_rock(tank), predator=predator, goal=goal)
    return [fp] * 6, cfg


def switched_off(fp):
    """A preset with every layer beyond the paper off: bodies, avoidance, thrust and drag
    ramps, habitat and the topological rule (the paper's motion)."""
    return (fp.replace("collision", thickness=0.0, avoidance=0.0)
            .replace("actuator", ramp_time=0.0)
            .replace("habitat", wall_distance=0.0, wall_brake=0.0, depth_width=0.0,
                     bottom_affinity=0.0, cover_affinity=0.0)
            .replace("schooling", topological_k=0))


def cases() -> dict:
    """Name -> (fish list, SimConfig)."""
    out = {}
    for name in ("p1", "p2", "p3", "p4"):
        out[name] = ([load_preset(name)] * 2, SimConfig(tank=TANK, fps=FPS,
                                                        n_frames=_frames(3), seed=1))
    out["sapphire_devil"] = ([load_preset("sapphire_devil")] * 3,
                             SimConfig(tank=TANK, fps=FPS, n_frames=_frames(3), seed=2))
    out["sapphire_devil_paper"] = ([switched_off(load_preset("sapphire_devil"))] * 3,
                                   SimConfig(tank=TANK, fps=FPS, n_frames=_frames(3), seed=2))
    out["neon_tetra"] = ([load_preset("neon_tetra")] * 30,
                         SimConfig(tank=TANK, fps=FPS, n_frames=_frames(1), seed=3))
    out["neon_tetra_grid"] = ([load_preset("neon_tetra")] * 70,
                              SimConfig(tank=TANK, fps=FPS, n_frames=_frames(0.25), seed=4,
                                        sense_interval=0.05))
    out["world"] = _world_case()
    return out


def reference_path(case: str) -> Path:
    return OUT_DIR / f"{case}.npz"


def run_case(case: str) -> dict:
    fish, cfg = cases()[case]
    return simulate(fish, cfg).arrays()


# Floats: metres, radians, seconds and their rates, over runs of 0.25-4 s. The spread
# between numpy releases and SIMD paths is at most about 2e-13 on these runs.
ATOL = 1e-9
# Per-fish counts of steps on which a hard limit acted. A fish resting on the glass sits on
# the tank's boundary to the last bit, so whether a step counts as held flips with it
# (177 against 171 of 240 steps for one fish of the world case, AVX-512 against AVX2),
# while its position stays within ATOL. They may differ by this share of the run's steps.
STEP_COUNTERS = ("contained_count", "separated_count", "collided_count")
COUNTER_SLACK = 0.05


def _steps(want: dict) -> int:
    """The run's simulation steps (at the default 60 Hz)."""
    return int(round(float(want["time"][-1] - want["time"][0]) / SimConfig.dt)) + 1


def differences(got: dict, want: dict) -> list[str]:
    """One line per key of ``want`` that ``got`` does not match to the stated tolerance:
    floats within ATOL (NaN where NaN), step counters within COUNTER_SLACK of the
    run's steps, everything else (modules, modes, counts, text) exactly."""
    out = [f"keys: {sorted(set(got) ^ set(want))}"] if set(got) != set(want) else []
    slack = int(np.ceil(COUNTER_SLACK * _steps(want)))
    for key in sorted(set(got) & set(want)):
        g, w = np.asarray(got[key]), np.asarray(want[key])
        if g.shape != w.shape or g.dtype != w.dtype:
            out.append(f"{key}: {g.dtype}{g.shape} against {w.dtype}{w.shape}")
        elif w.dtype.kind == "f":
            if not np.array_equal(np.isnan(g), np.isnan(w)):
                out.append(f"{key}: NaN in other places")
            elif w.size and (d := np.nanmax(np.abs(g - w), initial=0.0)) > ATOL:
                out.append(f"{key}: {d:.3g} off (tolerance {ATOL:g})")
        elif key in STEP_COUNTERS:
            if w.size and (d := int(np.abs(g.astype(np.int64) - w).max())) > slack:
                out.append(f"{key}: {d} steps off (slack {slack})")
        elif not np.array_equal(g, w):
            out.append(f"{key}: {int(np.sum(g != w))} values differ (exact channel)")
    return out


def main() -> int:
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    for case in cases():
        path = reference_path(case)
        np.savez_compressed(path, **run_case(case))
        print(f"{path.relative_to(ROOT)}: {path.stat().st_size // 1024} KiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
