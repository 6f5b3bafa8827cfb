"""Crop the largest whole fish out of the demo clip's middle checked frame, at 3x.

Usage (bpy's Python, from the repository root):
  PYTHONPATH=. .venv-bpy501/bin/python tools/closeup.py out/render docs/img/fish_closeup.png
Reads out/render/check/check.json and its object-index image, and out/render/clip/.
"""

import json
import sys
from pathlib import Path

import bpy
import numpy as np

from lifefish_addon.blender.clip_check import FISH0, read_ids, read_png


def main(render_dir: str, out_path: str, pad: int = 12, scale: int = 3) -> None:
    root = Path(render_dir)
    check = json.loads((root / "check" / "check.json").read_text())
    f = check["frames"][len(check["frames"]) // 2]
    ids = read_ids(root / "check" / f"ids_{f:04d}.exr")
    h, w = ids.shape
    best = None
    for k in np.unique(ids[ids >= FISH0]):
        ys, xs = np.nonzero(ids == k)
        if ys.min() > 0 and xs.min() > 0 and ys.max() < h - 1 and xs.max() < w - 1:
            if best is None or ys.size > best[0]:
                best = (ys.size, ys.min(), ys.max(), xs.min(), xs.max())
    if best is None:
        sys.exit(f"no whole fish in frame {f}")
    _, y0, y1, x0, x1 = best
    y0, x0 = max(0, y0 - pad), max(0, x0 - pad)
    y1, x1 = min(h, y1 + pad + 1), min(w, x1 + pad + 1)
    crop = read_png(root / "clip" / f"frame_{f:04d}.png")[y0:y1, x0:x1] / 255.0
    crop = np.repeat(np.repeat(crop, scale, 0), scale, 1)
    ch, cw = crop.shape[:2]
    out = bpy.data.images.new("closeup", cw, ch)
    out.pixels.foreach_set(np.dstack([crop, np.ones((ch, cw))])[::-1].ravel()
                           .astype(np.float32))
    out.filepath_raw, out.file_format = str(Path(out_path).resolve()), "PNG"
    out.save()
    print(f"wrote {out_path}: frame {f}, {x1 - x0}x{y1 - y0} px at {scale}x")


if __name__ == "__main__":
    main(*sys.argv[1:3])
