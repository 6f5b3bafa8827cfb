"""Headless entry points of ``python -m lifefish_addon bake|render`` (need bpy)."""

from __future__ import annotations

import time
from pathlib import Path

import bpy

from ..core.params import list_presets, load_preset
from .bake import BakeError, bake
from .props import set_params

__all__ = ["BakeError", "bake_file", "render_file", "adopt_conventions"]

ADDON_PACKAGE = __package__.rpartition(".")[0]


def ensure_registered() -> None:
    """Register the add-on's classes and properties unless they already are."""
    if not hasattr(bpy.types.Scene, "lifefish"):
        from . import register

        register()


def _open(blend) -> None:
    path = Path(blend)
    if not path.is_file():
        raise BakeError(f"{path}: no such .blend file")
    ensure_registered()
    bpy.ops.wm.open_mainfile(filepath=str(path.resolve()), load_ui=False)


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


def bake_file(blend_in, blend_out=None, *, seed: int | None = None) -> dict:
    """Open ``blend_in``, bake every enabled fish, save to ``blend_out`` (default: in place).

    Returns {'blend', 'fish', 'frames', 'warnings', 'seconds'}; raises BakeError with a
    clear message when the scene cannot be baked (nothing is saved then).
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
    bpy.ops.wm.save_as_mainfile(filepath=str(out), check_existing=False)
    return {"blend": str(out), "fish": result.fish, "frames": result.frames,
            "warnings": notes + result.warnings, "seconds": time.perf_counter() - t0}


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


def _engine(scene, name: str, samples: int) -> str:
    name = name.upper()
    if name == "CYCLES":
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.samples = samples
        scene.cycles.use_denoising = _oidn()
        return "cycles"
    if name.startswith("EEVEE") or name.startswith("BLENDER_EEVEE"):
        scene.render.engine = eevee_engine()
        scene.eevee.taa_render_samples = samples
        return "eevee"
    raise BakeError(f"unknown render engine {name!r}: use CYCLES or EEVEE")


def _png(scene) -> None:
    s = scene.render.image_settings
    if hasattr(s, "media_type"):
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
    ff.constant_rate_factor = "MEDIUM"


def render_file(blend, out_dir, *, engines=("CYCLES", "EEVEE"), still_frame: int | None = None,
                clip_frames: int | tuple[int, int] | None = None, samples: int = 16,
                clip_samples: int = 4, resolution_percentage: int | None = None) -> dict:
    """Render PNG stills (one per engine) and an MP4 clip (Cycles, low samples).

    ``still_frame`` defaults to the middle of the scene range. ``clip_frames`` is a
    (first, last) pair, or a count of frames from the scene's start; None: the scene
    range; 0, ``()`` or False: no clip. Returns {'cycles_still',
    'eevee_still', 'clip'} -> written path, for what was rendered.
    """
    _open(blend)
    scene = bpy.context.scene
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if resolution_percentage is not None:
        scene.render.resolution_percentage = int(resolution_percentage)
    if still_frame is None:
        still_frame = (scene.frame_start + scene.frame_end) // 2
    written = {}
    for name in engines:
        tag = _engine(scene, name, samples)
        scene.frame_set(int(still_frame))
        _png(scene)
        path = out / f"still_{tag}.png"
        scene.render.filepath = str(path)
        bpy.ops.render.render(write_still=True)
        written[f"{tag}_still"] = str(path)
    if clip_frames is None:
        clip_frames = (scene.frame_start, scene.frame_end)
    elif isinstance(clip_frames, int) and not isinstance(clip_frames, bool):
        clip_frames = (scene.frame_start, scene.frame_start + clip_frames - 1) \
            if clip_frames > 0 else ()
    if clip_frames:
        _engine(scene, "CYCLES", clip_samples)
        _mp4(scene)
        scene.frame_start, scene.frame_end = int(clip_frames[0]), int(clip_frames[1])
        path = out / "clip.mp4"
        scene.render.filepath = str(path)
        scene.render.use_file_extension = False
        bpy.ops.render.render(animation=True)
        written["clip"] = str(path)
    return written
