"""Measures of a rendered clip: fish size, still scenery, visible detail, ghosts, colours.

Read from the clip's PNG frames, the fish's projected meshes and an object-index render
(every object drawn flat in a shade of its ``pass_index``). The scene's conventions are
the sample aquarium's: static scenery in the collection ``Decor`` (``Sand`` and the
rocks), fish as meshes skinned by an armature, and the camera rays' clear surfaces
``Glass`` and ``Water`` (hidden in the object-index render).
"""

from __future__ import annotations

import json
from pathlib import Path

import bpy
import numpy as np

STATIC, CLEAR = "Decor", ("Glass", "Water")
SAND, ROCK, FISH0 = 1, 2, 10  # pass indices of the object-index render
SHEET = 6  # frames checked for detail and colour


def fish_bodies(scene) -> list:
    """The fish: visible meshes skinned by an armature, by name."""
    return sorted((o for o in scene.objects if o.type == "MESH" and not o.hide_render
                   and any(m.type == "ARMATURE" for m in o.modifiers)),
                  key=lambda o: o.name)


def size_px(scene) -> tuple:
    r = scene.render
    k = r.resolution_percentage / 100.0
    return round(r.resolution_x * k), round(r.resolution_y * k)


def project(scene, cam, points: np.ndarray) -> np.ndarray:
    """Pixel (x from the left, y from the top) and depth of world ``points`` (n, 3), as
    ``bpy_extras.object_utils.world_to_camera_view`` maps them."""
    m = np.array(cam.matrix_world.inverted())
    local = points @ m[:3, :3].T + m[:3, 3]
    frame = np.array([tuple(v) for v in cam.data.view_frame(scene=scene)])
    depth = -local[:, 2]
    lo, hi = frame[:, :2].min(0), frame[:, :2].max(0)
    xy = local[:, :2] / (depth / -frame[0, 2])[:, None]
    uv = (xy - lo) / (hi - lo)
    w, h = size_px(scene)
    return np.column_stack([uv[:, 0] * w, (1.0 - uv[:, 1]) * h, depth])


def fish_outlines(scene, cam, frame: int) -> dict:
    """name -> (length px, whole fish in frame, box x0, y0, x1, y1) at ``frame``: the
    length is the projected mesh's extent along its principal axis."""
    scene.frame_set(int(frame))
    dg = bpy.context.evaluated_depsgraph_get()
    w, h = size_px(scene)
    out = {}
    for obj in fish_bodies(scene):
        ev = obj.evaluated_get(dg)
        me = ev.to_mesh()
        co = np.empty(len(me.vertices) * 3)
        me.vertices.foreach_get("co", co)
        ev.to_mesh_clear()
        m = np.array(ev.matrix_world)
        p = project(scene, cam, co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3])
        xy = p[:, :2] - p[:, :2].mean(0)
        axis = np.linalg.eigh(xy.T @ xy)[1][:, -1]
        along = xy @ axis
        x0, y0 = p[:, :2].min(0)
        x1, y1 = p[:, :2].max(0)
        inside = bool(x0 >= 0 and y0 >= 0 and x1 <= w and y1 <= h and p[:, 2].min() > 0)
        out[obj.name] = (float(along.max() - along.min()), inside, x0, y0, x1, y1)
    return out


def image_pixels(path) -> np.ndarray:
    """(h, w, channels) of the image file at ``path`` as Blender stores it, top row first."""
    img = bpy.data.images.load(str(path))
    try:
        px = np.empty(img.size[0] * img.size[1] * img.channels, np.float32)
        img.pixels.foreach_get(px)
        return px.reshape(img.size[1], img.size[0], img.channels)[::-1]
    finally:
        bpy.data.images.remove(img)


def read_png(path) -> np.ndarray:
    """(h, w, 3) values 0-255, top row first."""
    return image_pixels(path)[..., :3] * 255.0


def read_ids(path) -> np.ndarray:
    """(h, w) pass indices of an object-index render (``index_image``) saved at ``path``."""
    return np.rint(image_pixels(path)[..., 0] * 256.0).astype(int)


def box_mask(outlines: dict, shape, pad: int = 3) -> np.ndarray:
    """True inside every fish's box, grown by ``pad`` px."""
    mask = np.zeros(shape, bool)
    for _, _, x0, y0, x1, y1 in outlines.values():
        mask[max(0, int(y0) - pad):max(0, int(y1) + pad + 1),
             max(0, int(x0) - pad):max(0, int(x1) + pad + 1)] = True
    return mask


class Swapped:
    """Set ``(owner, attribute, value)`` triples for a ``with`` block, then restore them."""

    def __init__(self, triples):
        self.triples = [(o, a, v) for o, a, v in triples if hasattr(o, a)]

    def __enter__(self):
        self.saved = [(o, a, getattr(o, a)) for o, a, _ in self.triples]
        for o, a, v in self.triples:
            setattr(o, a, v)
        return self

    def __exit__(self, *_):
        for o, a, v in self.saved:  # in order: a file format before its depth
            setattr(o, a, v)


def flat_material():
    """Emission of grey level pass_index / 256 (Object Info > Object Index)."""
    mat = bpy.data.materials.new("LifeFishObjectIndex")
    if mat.node_tree is None:  # bpy < 5.0
        mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.remove(nodes["Principled BSDF"])
    info = nodes.new("ShaderNodeObjectInfo")
    scale = nodes.new("ShaderNodeMath")
    scale.operation, scale.inputs[1].default_value = "DIVIDE", 256.0
    glow = nodes.new("ShaderNodeEmission")
    links.new(info.outputs["Object Index"], scale.inputs[0])
    links.new(scale.outputs["Value"], glow.inputs["Color"])
    links.new(glow.outputs["Emission"], nodes["Material Output"].inputs["Surface"])
    return mat


def index_image(scene, frame: int, path: Path, render) -> np.ndarray:
    """(h, w) pass index of the object each pixel's centre sees at ``frame`` (0: none):
    SAND, ROCK, FISH0 + k for ``fish_bodies``[k]."""
    decor = bpy.data.collections.get(STATIC)
    marks = [(o, "pass_index", SAND if o.name.startswith("Sand") else ROCK)
             for o in (decor.all_objects if decor else ())]
    marks += [(o, "pass_index", FISH0 + k) for k, o in enumerate(fish_bodies(scene))]
    marks += [(bpy.data.objects[n], "hide_render", True) for n in CLEAR
              if n in bpy.data.objects]
    mat = flat_material()
    c, r, s = scene.cycles, scene.render, scene.render.image_settings
    try:
        with Swapped(marks + [(scene.view_layers[0], "material_override", mat),
                              (c, "samples", 1), (c, "use_denoising", False),
                              (c, "filter_width", 0.01), (r, "film_transparent", True),
                              (r, "use_persistent_data", False),
                              (s, "file_format", "OPEN_EXR"), (s, "color_depth", "32"),
                              (r, "filepath", str(path))]):
            scene.frame_set(int(frame))
            render(write_still=True)
    finally:
        bpy.data.materials.remove(mat)
    return read_ids(path)


def fish_lengths(outlines: dict, least: float = 60.0) -> dict:
    """Lengths (px) of the whole fish in frame over ``outlines`` (frame -> fish_outlines):
    their median, the lowest frame's median, the fish in view a frame and the percent of
    frames whose median is ``least`` or more."""
    per = [[o[0] for o in frame.values() if o[1]] for frame in outlines.values()]
    every = [x for got in per for x in got]
    medians = np.array([np.median(got) if got else 0.0 for got in per])
    return {"median": float(np.median(every)) if every else 0.0,
            "min_frame_median": float(medians.min()),
            "in_view": float(len(every) / len(per)),
            "frames_over_pct": float(100.0 * (medians >= least).mean()), "least": least}


def stillness(frames: dict, outlines: dict, ids: np.ndarray) -> dict:
    """Mean absolute change (of 255) between consecutive clip frames on the sand and on
    the rocks (their pixels in ``ids``, one pixel in from their edges), away from every
    fish's box in either frame (``outlines``: frame -> fish_outlines); the mean over the
    pairs and the worst pair."""
    inner = ids.copy()
    for axis in (0, 1):
        for step in (-1, 1):
            inner[np.roll(ids, step, axis) != ids] = 0
    keys = sorted(frames)
    prev, boxes = read_png(frames[keys[0]]), outlines[keys[0]]
    change = {SAND: [], ROCK: []}
    for f in keys[1:]:
        cur, now = read_png(frames[f]), outlines[f]
        free = ~(box_mask(boxes, ids.shape) | box_mask(now, ids.shape))
        diff = np.abs(cur - prev).mean(2)
        for idx, got in change.items():
            sel = free & (inner == idx)
            if sel.any():
                got.append(float(diff[sel].mean()))
        prev, boxes = cur, now
    return {name: {"mean": float(np.mean(v)) if v else None,
                   "worst": float(np.max(v)) if v else None, "pairs": len(v)}
            for name, v in (("sand", change[SAND]), ("rocks", change[ROCK]))}


def hsv(rgb: np.ndarray) -> tuple:
    """Hue (degrees), saturation and value of (n, 3) colours in 0-1."""
    mx, mn = rgb.max(1), rgb.min(1)
    d = np.where(mx > mn, mx - mn, 1.0)
    r, g, b = rgb.T
    h = np.select([mx == r, mx == g], [(g - b) / d % 6, (b - r) / d + 2], (r - g) / d + 4)
    return h * 60.0, np.where(mx > 0, (mx - mn) / np.where(mx > 0, mx, 1.0), 0.0), mx


def fish_detail(png: np.ndarray, ids: np.ndarray, outlines: dict, min_area: int) -> dict:
    """name -> (eye seen, yellow fin seen, body hue, body value) for each whole fish in
    frame that covers ``min_area`` px: an eye is 2+ px darker than half the fish's median
    brightness, a fin 3+ saturated yellow px (hue 25-75 degrees), the body its blue px."""
    out = {}
    for k, (name, (_, inside, *_)) in enumerate(outlines.items()):
        sel = ids == FISH0 + k
        if not inside or sel.sum() < min_area:
            continue
        rgb = png[sel] / 255.0
        luma = rgb @ np.array([0.2126, 0.7152, 0.0722])
        h, s, v = hsv(rgb)
        blue = (h > 180) & (h < 280) & (s > 0.25)
        yellow = (h > 25) & (h < 75) & (s > 0.35) & (v > 0.3)
        out[name] = (int((luma < 0.5 * np.median(luma)).sum()) >= 2, int(yellow.sum()) >= 3,
                     float(np.median(h[blue])) if blue.any() else None,
                     float(np.median(v[blue])) if blue.any() else None)
    return out


def ghost_share(png: np.ndarray, ids: np.ndarray, grow: int = 4) -> float:
    """Fish-blue pixels (hue 215-250 degrees, saturation over 0.55) farther than ``grow``
    px from every fish in ``ids``, per fish-blue pixel on the fish, in percent: a second
    (reflected or refracted) image of the school shows as blue fish where there are none.
    """
    h, s, v = hsv(png.reshape(-1, 3) / 255.0)
    blue = ((h > 215) & (h < 250) & (s > 0.55) & (v > 0.3)).reshape(ids.shape)
    fish = ids >= FISH0
    near = fish.copy()
    for _ in range(grow):
        g = near.copy()
        g[1:] |= near[:-1]
        g[:-1] |= near[1:]
        g[:, 1:] |= near[:, :-1]
        g[:, :-1] |= near[:, 1:]
        near = g
    return 100.0 * float((blue & ~near).sum()) / max(1, int((blue & fish).sum()))


def wide_ghost(scene, wide, frame: int, out: Path, render) -> float:
    """``ghost_share`` of the stills' camera ``wide`` at ``frame``, rendered like the clip."""
    path = out / f"wide_{frame:04d}.png"
    with Swapped([(scene, "camera", wide), (scene.render, "filepath", str(path))]):
        scene.frame_set(int(frame))
        render(write_still=True)
        ids = index_image(scene, frame, out / f"wide_ids_{frame:04d}.exr", render)
    return ghost_share(read_png(path), ids)


def spread(values) -> float:
    values = [v for v in values if v is not None]
    return float(max(values) - min(values)) if len(values) > 1 else 0.0


def measure(scene, frames: dict, wide, out: Path, render) -> dict:
    """The figures of ``check_clip`` (see there), as a dict."""
    cam, keys = scene.camera, sorted(frames)
    picks = sorted({keys[round(k * (len(keys) - 1) / max(1, SHEET - 1))]
                    for k in range(SHEET)})
    w, h = size_px(scene)
    min_area = max(8, round(w * h / 1500))
    outlines = {f: fish_outlines(scene, cam, f) for f in keys}
    seen, detail, ids0, ghosts = {}, {"fish": 0, "eyes": 0, "fins": 0}, None, []
    for f in picks:
        ids = index_image(scene, f, out / f"ids_{f:04d}.exr", render)
        ids0, png = ids if ids0 is None else ids0, read_png(frames[f])
        ghosts.append(ghost_share(png, ids))
        for name, (eye, fin, hue, val) in fish_detail(png, ids, outlines[f],
                                                      min_area).items():
            detail["fish"] += 1
            detail["eyes"] += eye
            detail["fins"] += fin
            seen.setdefault(name, []).append((hue, val))
    hues = [np.mean([x for x, _ in v if x is not None] or [np.nan]) for v in seen.values()]
    vals = [np.mean([y for _, y in v if y is not None] or [np.nan]) for v in seen.values()]
    hues, vals = [x for x in hues if x == x], [y for y in vals if y == y]
    mid = picks[len(picks) // 2]
    return {"frames": picks, "size": [w, h],
            "fish_px": fish_lengths(outlines, 60.0 * w / 640.0),
            "still": stillness(frames, outlines, ids0), "detail": detail,
            "ghost_pct": {"clip": float(np.mean(ghosts)),
                          "wide": wide_ghost(scene, wide, mid, out, render)},
            "hue_spread_deg": spread(hues),
            "value_spread_pct": 100.0 * spread(vals) / np.mean(vals) if vals else 0.0}


def summary(m: dict) -> str:
    """One line of the figures in ``m``."""
    fp, st, d, g = m["fish_px"], m["still"], m["detail"], m["ghost_pct"]

    def fig(x):
        return "n/a" if x["mean"] is None else f"{x['mean']:.2f}/255 (worst {x['worst']:.2f})"

    return (f"clip check: fish {fp['median']:.0f} px long at {m['size'][0]}x"
            f"{m['size'][1]} (median; {fp['in_view']:.1f} in view a frame; a frame's median "
            f"{fp['least']:.0f} px or more in {fp['frames_over_pct']:.0f}% of the "
            f"{st['sand']['pairs'] + 1} frames, lowest {fp['min_frame_median']:.0f})"
            f"; sand changes {fig(st['sand'])}, rocks {fig(st['rocks'])} a frame; eyes on "
            f"{d['eyes']}/{d['fish']} fish, yellow fins on {d['fins']}/{d['fish']} (in "
            f"{len(m['frames'])} frames); ghost "
            f"school {g['clip']:.1f}% of the fish's blue off them ({g['wide']:.1f}% in the "
            f"wide shot); fish hue spread {m['hue_spread_deg']:.0f} deg, value spread "
            f"{m['value_spread_pct']:.0f}%")


def check_clip(scene, frames: dict, wide, out: Path, log, render) -> str:
    """Measure the clip ``frames`` (frame -> PNG) rendered by the scene's camera; ``wide``
    is the stills' camera (checked for ghosts too); ``render(**kw)`` renders like
    ``bpy.ops.render.render``. Writes ``check/check.json`` and says its one-line
    summary; returns the JSON's path."""
    (out / "check").mkdir(exist_ok=True)
    m = measure(scene, frames, wide, out / "check", render)
    m["summary"] = summary(m)
    path = out / "check" / "check.json"
    path.write_text(json.dumps(m, indent=1))
    log.say(m["summary"])
    return str(path)
