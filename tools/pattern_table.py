"""Prints docs/MODEL.md's table of measured statistics for the presets (10 fish, 60 s).

    python tools/pattern_table.py
"""

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lifefish_addon.core import analysis  # noqa: E402
from lifefish_addon.core.params import load_preset  # noqa: E402
from lifefish_addon.core.simulate import SimConfig, Tank, simulate  # noqa: E402


def main() -> int:
    tank = Tank(np.eye(4), np.array([0.9, 0.45, 0.45]))
    print("| preset | speed (BL/s) | accel. std (m/s^2) | accel. skewness | turn rate, free "
          "swimming (rad/s) | level (pitch < 30 deg) | spectrum slope h / v (position) |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for name in ("p1", "p2", "p3", "p4", "sapphire_devil"):
        res = simulate([load_preset(name)] * 10,
                       SimConfig(tank=tank, fps=24, n_frames=60 * 24 + 1, seed=3))
        m = analysis.summarize(res.arrays())
        turn = analysis.turn_rates(res.quaternion, res.fps)[res.mode[1:] == 0].mean()
        sp = m["spectra"]
        print(f"| `{name}` | {m['speed']['bl_per_s']['mean']:.2f} | "
              f"{m['acceleration']['std']:.3f} | {m['acceleration']['skewness']:.3f} | "
              f"{turn:.2f} | {m['level_pitch_fraction']:.1%} | "
              f"{sp['horizontal_slope']:.2f} / {sp['vertical_slope']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
