"""Headless entry points of ``python -m lifefish_addon bake|render`` (need bpy)."""

from __future__ import annotations

import functools
import re
import shutil
import time
from pathlib import Path

import bpy

from ..core.params import list_presets, load_preset
from .bake import bake
from .blender_log import BlenderLog
from .clip_check import Swapped, check_clip, fish_bodies
from .errors import BakeError
from .keys import find_fcurve
from .props import set_params
from .sheet import contact_sheet
from .write import owned_channels

__all__ = ["bake_file", "render_file", "adopt_conventions"]

ADDON_PACKAGE = __package__.rpartition(".")[0]


def ensure_registered() -> bool:
    """Register the add-on's classes and properties unless they already are; True if now."""
    if hasattr(bpy.types.Scene, "lifefish"):
        return False
    from . import register

    register()
    return True


def with_addon(func):
    """Run ``func`` with the add-on registered; unregister after if it was not before.

    bpy 4.5 hangs when the interpreter exits with the add-on still registered from here.
    """
    @functools.wraps(func)
    def run(*args, **kwargs):
        registered = ensure_registered()
        try:
            return func(*args, **kwargs)
        finally:
            if registered:
                from . import unregister

                unregister()
    return run


# How a .blend starts: plain, gzip- or zstd-compressed.
BLEND_MAGIC = (b"BLENDER", b"\x1f\x8b", b"\x28\xb5\x2f\xfd")


def _open(blend) -> None:
    """Open ``blend``; a missing file or one Blender cannot read is a BakeError."""
    path = Path(blend)
    if not path.is_file():
        raise BakeError(f"{path}: no such .blend file")
    fix = "give a .blend file saved by Blender (sample: sample_blend/aquarium.blend)"
    with open(path, "rb") as fh:
        if not fh.read(8).startswith(BLEND_MAGIC):
            raise BakeError(f"{path}: Blender cannot open it (not a Blender file): {fix}")
    try:
        with BlenderLog():  # Blender's own lines; the error says it in one
            bpy.ops.wm.open_mainfile(filepath=str(path.resolve()), load_ui=False)
    except RuntimeError as e:
        why = re.sub(r' in file ".*"', "", str(e).strip().removeprefix("Error:").strip())
        why = why.splitlines()[0] if why else "unreadable"
        raise BakeError(f"{path}: Blender cannot open it ({why}): {fix}") from None


def adopt_conventions(scene) -> list[str]:
    """Fill in a sample-style scene: tank 'Tank', food 'Food', fish in 'School'.

    Only what is unset is filled in; School fish get the 'sapphire_devil' preset when it
    is shipped. Returns one note per change.
    """
    notes = []
    st = scene.lifefish
    if st.tank is None and scene.objects.get("Tank") is not None:
        st.tank = scene.objects["Tank"]
        notes.append("tank: using object 'Tank'")
    if st.food is None and bpy.data.collections.get("Food") is not None:
        st.food = bpy.data.collections["Food"]
        notes.append("food: using collection 'Food'")
    school = bpy.data.collections.get("School")
    if school is not None and not any(o.lifefish.enabled for o in scene.objects):
        fish = [o for o in school.all_objects if o.type == "ARMATURE"] or \
            [o for o in school.all_objects if o.parent is None]
        preset = "sapphire_devil" if "sapphire_devil" in list_presets() else ""
        params = load_preset(preset) if preset else None
        for k, o in enumerate(sorted(fish, key=lambda o: o.name)):
            o.lifefish.enabled = True
            o.lifefish.seed = k
            if params is not None and not o.lifefish.preset:
                set_params(o.lifefish.params, params)
                o.lifefish.preset = preset
        notes.append(f"fish: enabled {len(fish)} objects of collection 'School'"
                     + (f" with preset '{preset}'" if preset else ""))
    return notes


@with_addon
def bake_file(blend_in, blend_out=None, *, seed: int | None = None) -> dict:
    """Open ``blend_in``, bake every enabled fish, save to ``blend_out`` (default: in place).

    Returns {'blend', 'fish', 'frames', 'keys', 'warnings', 'seconds'}; raises BakeError
    with a clear message when the scene cannot be baked (nothing is saved then).
    """
    t0 = time.perf_counter()
    _open(blend_in)
    scene = bpy.context.scene
    notes = adopt_conventions(scene)
    if seed is not None:
        scene.lifefish.seed = int(seed)
    result = bake(scene)
    out = Path(blend_out if blend_out is not None else blend_in).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    with BlenderLog():
        bpy.ops.wm.save_as_mainfile(filepath=str(out), check_existing=False)
    return {"blend": str(out), "fish": result.fish, "frames": result.frames,
            "keys": count_keys(scene.objects[n] for n in result.fish),
            "warnings": notes + result.warnings, "seconds": time.perf_counter() - t0}


def count_keys(objects) -> int:
    """Keys on the channels LifeFish owns, over ``objects``."""
    n = 0
    for obj in objects:
        for path, index in owned_channels(obj):
            fc = find_fcurve(obj, path, index)
            n += 0 if fc is None else len(fc.keyframe_points)
    return n



def eevee_engine() -> str:
    """EEVEE's engine id: BLENDER_EEVEE_NEXT in 4.2-4.5, BLENDER_EEVEE from 5.0."""
    return "BLENDER_EEVEE_NEXT" if bpy.app.version < (5, 0, 0) else "BLENDER_EEVEE"


def _oidn() -> bool:
    """True when this Cycles build has OpenImageDenoise (then low-sample renders are clean)."""
    try:
        import _cycles
    except ImportError:
        return False
    return bool(getattr(_cycles, "with_openimagedenoise", False))


def _engine_tag(name: str) -> str:
    name = name.upper()
    if name == "CYCLES":
        return "cycles"
    if name.startswith("EEVEE") or name.startswith("BLENDER_EEVEE"):
        return "eevee"
    raise BakeError(f"unknown render engine {name!r}: use CYCLES or EEVEE")


def _engine(scene, tag: str, samples: int, fast: bool = False) -> None:
    """Engine and samples; ``fast``: OIDN without denoising its albedo and normal inputs
    (half the time per frame at one sample, a little softer; OIDN's own fast quality
    loses the fish's eyes: 18 of 31 seen against 33 of 33).
    Cycles renders every frame with the same seed, so what does not move keeps its
    noise (no shimmer in a clip)."""
    if tag == "cycles":
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.samples = samples
        scene.cycles.use_animated_seed = False
        scene.cycles.use_denoising = _oidn()
        if fast:
            scene.cycles.denoising_prefilter = "FAST"
    else:
        scene.render.engine = eevee_engine()
        scene.eevee.taa_render_samples = samples


def _png(scene) -> None:
    s = scene.render.image_settings
    if hasattr(s, "media_type"):  # 5.0: the media type comes before the file format
        s.media_type = "IMAGE"
    s.file_format = "PNG"
    s.color_mode = "RGB"


def _mp4(scene) -> None:
    s = scene.render.image_settings
    if hasattr(s, "media_type"):
        s.media_type = "VIDEO"
    s.file_format = "FFMPEG"
    ff = scene.render.ffmpeg
    ff.format = "MPEG4"
    ff.codec = "H264"
    ff.constant_rate_factor = "HIGH"


def _render(log: BlenderLog, **kw) -> None:
    try:
        bpy.ops.render.render(**kw)
    except RuntimeError as e:
        raise BakeError(f"render failed ({str(e).strip()}): see {log.path}") from None


def _still(scene, tag: str, samples: int, frame: int, path: Path, log: BlenderLog,
           fast: bool = False) -> str:
    t0 = time.perf_counter()
    _engine(scene, tag, samples, fast)
    scene.frame_set(int(frame))
    _png(scene)
    scene.render.filepath = str(path)
    _render(log, write_still=True)
    log.say(f"{tag} still, frame {frame}: {time.perf_counter() - t0:.0f} s")
    return str(path)


def _clip_range(scene, clip_frames) -> tuple:
    if clip_frames is None:
        return (scene.frame_start, scene.frame_end)
    if isinstance(clip_frames, int) and not isinstance(clip_frames, bool):
        return (scene.frame_start, scene.frame_start + clip_frames - 1) \
            if clip_frames > 0 else ()
    return tuple(clip_frames) if clip_frames else ()


def _unshadowed(scene) -> Swapped:
    """The fish cast no shadows in the clip and the sheet (see ``_clip``)."""
    return Swapped([(o, "visible_shadow", False) for o in fish_bodies(scene)])


def _clip(scene, frames: tuple, samples: int, out: Path, log: BlenderLog) -> list:
    """PNG frames ``frames`` (first, last) into ``out``/clip/ with Cycles; progress every
    10% (24 frames or more). Returns the frames' paths. The fish cast no shadows in the
    clip: at one sample a soft shadow is speckle that moves with the fish, and the sand
    and the rocks would shimmer under it (0.6/255 a frame with, 0.25 without)."""
    _engine(scene, "cycles", samples, fast=True)
    _png(scene)
    first, last = int(frames[0]), int(frames[1])
    start, end = scene.frame_start, scene.frame_end
    scene.frame_start, scene.frame_end = first, last
    (out / "clip").mkdir(exist_ok=True)
    scene.render.filepath = str(out / "clip" / "frame_")
    scene.render.use_file_extension = True
    n, t0 = last - first + 1, time.perf_counter()

    def done(sc, *_):
        k = sc.frame_current - first + 1
        if k == n or k % max(24, n // 10) == 0:
            log.say(f"clip: frame {k}/{n}, {time.perf_counter() - t0:.0f} s")

    bpy.app.handlers.render_post.append(done)
    try:
        with _unshadowed(scene):
            _render(log, animation=True)
    finally:
        bpy.app.handlers.render_post.remove(done)
        scene.frame_start, scene.frame_end = start, end
    return [out / "clip" / f"frame_{f:04d}.png" for f in range(first, last + 1)]


def _encode(scene, paths: list, path: Path, log: BlenderLog) -> str:
    """The PNG frames ``paths`` as one H.264 MP4 at the scene's size and frame rate (a
    scene of their own in Blender's sequencer; their colours kept as they are)."""
    enc = bpy.data.scenes.new("LifeFishEncode")
    try:
        r, src = enc.render, scene.render
        r.resolution_x, r.resolution_y = src.resolution_x, src.resolution_y
        r.resolution_percentage = src.resolution_percentage
        r.fps, r.fps_base = src.fps, src.fps_base
        enc.view_settings.view_transform = "Standard"
        enc.view_settings.look = "None"
        sed = enc.sequence_editor_create()
        strips = sed.strips if hasattr(sed, "strips") else sed.sequences  # 4.4: strips
        strip = strips.new_image("frames", str(paths[0]), 1, 1)
        for p in paths[1:]:
            strip.elements.append(Path(p).name)
        enc.frame_start, enc.frame_end = 1, len(paths)
        _mp4(enc)
        r.filepath = str(path)
        r.use_file_extension = False
        _render(log, animation=True, scene=enc.name)
    finally:
        bpy.data.scenes.remove(enc)
    return str(path)


def _sheet(scene, frames: tuple, count: int, samples: int, out: Path,
           log: BlenderLog, clip: dict) -> str:
    """``count`` frames spread over ``frames``, rendered like the clip (those of the
    rendered clip, ``clip``: frame -> PNG, reused), on one PNG."""
    picks = sorted({int(round(f)) for f in
                    [frames[0] + (frames[1] - frames[0]) * k / max(1, count - 1)
                     for k in range(count)]})
    (out / "frames").mkdir(exist_ok=True)
    paths = []
    for f in picks:
        path = out / "frames" / f"frame_{f:04d}.png"
        if f in clip:
            shutil.copyfile(clip[f], path)
        else:
            with _unshadowed(scene):
                _still(scene, "cycles", samples, f, path, log, fast=True)
        paths.append(str(path))
    return contact_sheet(paths, out / "contact_sheet.png")


def _camera(scene, name: str | None):
    """The scene's camera, or the camera object ``name`` (a BakeError if there is none)."""
    if name is None:
        return scene.camera
    cam = bpy.data.objects.get(name)
    if cam is None or cam.type != "CAMERA":
        have = ", ".join(sorted(o.name for o in bpy.data.objects if o.type == "CAMERA"))
        raise BakeError(f"no camera object named {name!r} in this file: give one of "
                        f"{have or 'its cameras (it has none)'}")
    return cam


@with_addon
def render_file(blend, out_dir, *, engines=("CYCLES", "EEVEE"), still_frame: int | None = None,
                clip_frames: int | tuple[int, int] | None = None, samples: int = 16,
                clip_samples: int = 1, resolution_percentage: int | None = None,
                sheet: int = 0, clip_camera: str | None = None,
                check: bool = False) -> dict:
    """Render PNG stills (one per engine), an MP4 clip and a contact sheet (Cycles).

    ``still_frame`` defaults to the middle of the scene range. ``clip_frames`` is a
    (first, last) pair, or a count of frames from the scene's start; None: the scene
    range; 0, ``()`` or False: no clip. The clip's frames stay as PNGs in ``clip/``.
    ``sheet`` frames spread over the clip (or the scene range) go on
    ``contact_sheet.png``. ``clip_camera``: the camera object of the clip and the sheet
    (default: the scene's camera, which the stills use). ``check``: also measure the
    clip (``clip_check.check_clip``) into ``check.json``. Blender's own output goes to
    ``render.log``. Returns {'cycles_still', 'eevee_still', 'clip', 'sheet', 'check'}
    -> written path, for what was rendered.
    """
    tags = [_engine_tag(name) for name in engines]
    _open(blend)
    scene = bpy.context.scene
    if scene.camera is None:
        raise BakeError(f"{blend}: scene '{scene.name}' has no camera: add one and set it "
                        "as the scene's camera (Properties > Scene > Camera)")
    close = _camera(scene, clip_camera)
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if resolution_percentage is not None:
        scene.render.resolution_percentage = int(resolution_percentage)
    scene.render.use_persistent_data = True  # shaders and static objects kept per frame
    if still_frame is None:
        still_frame = (scene.frame_start + scene.frame_end) // 2
    clip = _clip_range(scene, clip_frames)
    written, frames = {}, {}
    with BlenderLog(out / "render.log") as log:
        for tag in tags:
            written[f"{tag}_still"] = _still(scene, tag, samples, still_frame,
                                             out / f"still_{tag}.png", log)
        wide, scene.camera = scene.camera, close
        if clip:
            paths = _clip(scene, clip, clip_samples, out, log)
            frames = dict(zip(range(int(clip[0]), int(clip[1]) + 1), paths))
            written["clip"] = _encode(scene, paths, out / "clip.mp4", log)
        if sheet:
            span = clip or (scene.frame_start, scene.frame_end)
            written["sheet"] = _sheet(scene, span, sheet, clip_samples, out, log, frames)
        if check and frames:
            written["check"] = check_clip(scene, frames, wide, out, log,
                                          functools.partial(_render, log))
    return written
