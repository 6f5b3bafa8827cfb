"""LifeFish benchmark: simulation throughput and bake cost, each case in a fresh process.

    python benchmarks/bench.py                 # everything (bake cases need bpy)
    python benchmarks/bench.py --sim-only      # simulator only, no bpy needed
    python benchmarks/bench.py --markdown out/bench.md
    python benchmarks/bench.py --docs          # refresh the table in docs/BENCHMARKS.md

Peak memory is the case process's maximum resident set size.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SIM_CASES = [(1, 60), (10, 60), (100, 60), (1000, 60), (5000, 10)]
# Schooling reefs (neon tetras: every fish in range of every other), looking every step
# and every 50 ms: (fish, seconds, sensing interval).
# The last two are issue 11's targets: 1000 x 60 s sensed every step in 30 s or less,
# 5000 x 60 s at 50 ms sensing in 3 minutes or less (topological rule, bodies on).
SCHOOL_CASES = [(100, 60, 0.0), (1000, 10, 0.0), (1000, 10, 0.05), (5000, 2, 0.05),
                (1000, 60, 0.0), (5000, 60, 0.05)]
BAKE_CASES = [(10, 60), (100, 10), (100, 60), (100, 300), (1000, 60), (5000, 10)]
# Issue 11's reef target as a bake: 1000 schooling neon tetras x 60 s, every step sensed.
BAKE_SCHOOL_CASES = [(1000, 60)]
# Issue 20's instanced schools (one object, Geometry Nodes instances): (fish, seconds,
# preset, sensing interval s, cache step). Targets: 1000 x 60 s bakes in 15 s and plays
# at 20 ms a frame; 10,000 schooling fish x 60 s at 50 ms sensing bake in 5 minutes and
# 8 GB, play at 100 ms a frame, and save in 300 MB (a cache of every 2nd frame).
INSTANCED_CASES = [(1000, 60, "default", 0.0, 1), (10000, 60, "neon_tetra", 0.05, 2)]
# Where the 100-fish x 60 s simulation's time goes: the Sapphire devil with the layers
# beyond the paper switched off one after another (each row also has the ones above off).
LAYER_CASE = (100, 60)
LAYER_ROUNDS = 3
FPS = 24


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def case_sim(n: int, seconds: float, preset: str = "sapphire_devil",
             sense: float = 0.0) -> dict:
    """Simulate n fish for seconds; fish-steps per second at the default step."""
    import numpy as np

    from lifefish_addon.core.params import load_preset
    from lifefish_addon.core.simulate import SimConfig, Tank, simulate

    tank = Tank(np.eye(4), np.array([0.9, 0.45, 0.45]) * max(1.0, (n / 100) ** (1 / 3)))
    cfg = SimConfig(tank=tank, fps=FPS, n_frames=int(seconds * FPS) + 1, sense_interval=sense)
    fp = load_preset(preset)
    t0 = time.perf_counter()
    simulate([fp] * n, cfg)
    el = time.perf_counter() - t0
    steps = round(seconds / cfg.dt) + 1
    return {"case": "sim", "preset": preset, "sense": sense, "fish": n, "seconds": seconds,
            "time_s": el, "per_sim_second_s": el / seconds,
            "fish_steps_per_s": n * steps / el, "us_per_fish_step": el / (n * steps) * 1e6,
            "peak_mb": _peak_mb()}


def _layer_variants():
    """(label, parameters): the shipped Sapphire devil, then one layer off at a time."""
    from lifefish_addon.core.params import load_preset

    p = load_preset("sapphire_devil")
    out = [("shipped (every layer on)", p)]
    p = p.replace("collision", avoidance=0.0)
    out.append(("body steering off (collision.avoidance 0)", p))
    p = p.replace("collision", thickness=0.0)
    out.append(("bodies off (collision.thickness 0)", p))
    p = p.replace("habitat", wall_distance=0.0, wall_brake=0.0, depth_weight=0.0,
                  bottom_affinity=0.0, cover_affinity=0.0)
    out.append(("habitat off (each habitat behaviour switched off)", p))
    p = p.replace("actuator", ramp_time=0.0)
    out.append(("ramps off (actuator.ramp_time 0): the paper's motion", p))
    return out


def case_layers(n: int, seconds: float) -> dict:
    """CPU seconds of simulate() for each of ``_layer_variants``, the median of
    LAYER_ROUNDS interleaved rounds (one process: the variants share its noise)."""
    import numpy as np

    from lifefish_addon.core.simulate import SimConfig, Tank, simulate

    tank = Tank(np.eye(4), np.array([0.9, 0.45, 0.45]))
    cfg = SimConfig(tank=tank, fps=FPS, n_frames=int(seconds * FPS) + 1)
    variants = _layer_variants()
    times: list[list[float]] = [[] for _ in variants]
    for _ in range(LAYER_ROUNDS):
        for k, (_, params) in enumerate(variants):
            t0 = time.process_time()
            simulate([params] * n, cfg)
            times[k].append(time.process_time() - t0)
    return {"case": "layers", "fish": n, "seconds": seconds,
            "rows": [[label, float(np.median(t))] for (label, _), t in zip(variants, times)]}


def _school(n: int, seconds: float, preset: str | None = None):
    """An empty scene with a tank and n armature fish (one fin bone each), each with
    ``preset``'s parameters (the defaults when None)."""
    import bpy
    import numpy as np

    from lifefish_addon.blender.props import set_params
    from lifefish_addon.core.params import load_preset

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scale = max(1.0, (n / 100) ** (1 / 3))
    size = np.array([0.9, 0.45, 0.45]) * scale
    bpy.ops.mesh.primitive_cube_add(size=1.0)
    tank = bpy.context.active_object
    tank.name = "Tank"
    tank.scale = size
    arm = bpy.data.armatures.new("FishRig")
    holder = bpy.data.objects.new("RigHolder", arm)
    scene.collection.objects.link(holder)
    bpy.context.view_layer.objects.active = holder
    bpy.ops.object.mode_set(mode="EDIT")
    b = arm.edit_bones.new("caudal_fin")
    b.head, b.tail = (-0.02, 0, 0), (-0.035, 0, 0)
    bpy.ops.object.mode_set(mode="OBJECT")
    rng = np.random.default_rng(0)
    fish = []
    for i in range(n):
        o = bpy.data.objects.new(f"Fish.{i:04d}", arm)
        scene.collection.objects.link(o)
        o.location = rng.uniform(-0.35, 0.35, 3) * size
        o.lifefish.enabled = True
        o.lifefish.seed = i
        if preset is not None:
            set_params(o.lifefish.params, load_preset(preset))
        fish.append(o)
    bpy.data.objects.remove(holder)
    bpy.context.view_layer.update()  # builds the pose of the new armature objects
    scene.lifefish.tank = tank
    scene.frame_start, scene.frame_end = 1, int(seconds * FPS) + 1
    scene.render.fps, scene.render.fps_base = FPS, 1.0
    return scene, fish


def case_bake(n: int, seconds: float, insert_reference: bool,
              preset: str | None = None) -> dict:
    """Bake n fish: simulate / map / write split, a re-bake and the raw bulk writes of
    the same keys; with ``insert_reference`` also ``keyframe_insert`` for them."""
    import bpy
    import numpy as np

    import lifefish_addon
    from lifefish_addon.blender import bake, keys, write

    lifefish_addon.register()
    scene, fish = _school(n, seconds, preset)
    t0 = time.perf_counter()
    p = bake.plan(scene, fish)
    t1 = time.perf_counter()
    res = bake.simulate_plan(p)
    t2 = time.perf_counter()
    chans = bake.map_channels(p, res)
    t3 = time.perf_counter()
    write.write(p, chans)
    t4 = time.perf_counter()
    n_keys = sum(len(c) for c in chans) * len(p.frames)
    out = {"case": "bake", "preset": preset or "default", "fish": n, "seconds": seconds,
           "keys": n_keys,
           "plan_s": t1 - t0, "simulate_s": t2 - t1, "map_s": t3 - t2, "write_s": t4 - t3,
           "total_s": t4 - t0, "peak_mb": _peak_mb()}
    # The animator's loop: bake again over the existing bake (replaces its keys).
    t_re = time.perf_counter()
    bake.bake(scene, fish)
    out["rebake_s"] = time.perf_counter() - t_re
    frames = p.frames
    # Raw bulk writes of the same arrays on fresh objects: the floor for any bake.
    raw_objs = [bpy.data.objects.new(f"Raw.{i}", o.data) for i, o in enumerate(fish)]
    for o in raw_objs:
        scene.collection.objects.link(o)
    t5 = time.perf_counter()
    for o, c in zip(raw_objs, chans):
        o.animation_data_create()
        o.animation_data.action = bpy.data.actions.new(o.name)
        fcs = keys.channelbag_fcurves(o, create=True)
        for (path, index), vals in c.items():
            fc = fcs.new(path, index=index)
            fc.keyframe_points.add(len(frames))
            co = np.empty(2 * len(frames), dtype=np.float32)
            co[0::2], co[1::2] = frames, vals
            fc.keyframe_points.foreach_set("co", co)
            fc.update()
    out["raw_foreach_set_s"] = raw = time.perf_counter() - t5
    out["bake_over_raw"] = out["total_s"] / raw
    out["beyond_raw"] = (out["total_s"] - raw) / raw
    if insert_reference:
        # keyframe_insert on a subset of the same keys, scaled per key (it is linear).
        sub = max(1, n // 20)
        ki_objs = [bpy.data.objects.new(f"KI.{i}", o.data) for i, o in enumerate(fish[:sub])]
        for o in ki_objs:
            scene.collection.objects.link(o)
            o.rotation_mode = "QUATERNION"
        bpy.context.view_layer.update()
        t6 = time.perf_counter()
        ki_keys = 0
        for o, c in zip(ki_objs, chans[:sub]):
            for (path, index), vals in c.items():
                if path.startswith("pose.bones"):
                    owner, prop = o.pose.bones[path.split('"')[1]], path.rsplit(".", 1)[1]
                else:
                    owner, prop = o, path
                for f, v in zip(frames, vals):
                    getattr(owner, prop)[index] = v
                    owner.keyframe_insert(prop, index=index, frame=f)
                ki_keys += len(frames)
        ki = time.perf_counter() - t6
        out["keyframe_insert_s"] = ki * n_keys / ki_keys
        out["keyframe_insert_measured_keys"] = ki_keys
        out["speedup_vs_keyframe_insert"] = out["keyframe_insert_s"] / out["total_s"]
    return out


def case_instanced(n: int, seconds: float, preset: str | None = None,
                   sense: float = 0.0, step: int = 1) -> dict:
    """Bake n fish as one instanced school; then play the whole clip (frame_set, the
    evaluated depsgraph) and save the file. The fish are armatures without meshes, so
    the school draws the add-on's placeholder model."""
    import os
    import tempfile

    import bpy
    import numpy as np

    import lifefish_addon
    from lifefish_addon.blender import bake, instances

    lifefish_addon.register()
    scene, fish = _school(n, seconds, preset)
    scene.lifefish.sense_interval = 1000.0 * sense
    scene.lifefish.instance_step = step
    for o in fish:
        o.lifefish.bake_as = "INSTANCE"
    t0, c0 = time.perf_counter(), time.process_time()
    p = bake.plan(scene, fish)
    t1 = time.perf_counter()
    res = bake.simulate_plan(p)
    t2 = time.perf_counter()
    made = instances.write(p, res, p.instanced)
    t3, c3 = time.perf_counter(), time.process_time()
    school = made[0]
    frames = range(scene.frame_start, scene.frame_end + 1)
    per = []
    for f in frames:
        t = time.perf_counter()
        scene.frame_set(f)
        bpy.context.evaluated_depsgraph_get()
        per.append(time.perf_counter() - t)
    dg = bpy.context.evaluated_depsgraph_get()
    drawn = sum(1 for i in dg.object_instances if i.is_instance and i.parent is not None
                and i.parent.name == school.name)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "reef.blend")
        bpy.ops.wm.save_as_mainfile(filepath=path)
        size = os.path.getsize(path)
    return {"case": "instanced", "preset": preset or "default", "sense": sense,
            "cache_step": step, "fish": n,
            "seconds": seconds, "frames": len(frames), "schools": len(made),
            "instances": drawn, "bake_s": t3 - t0, "bake_cpu_s": c3 - c0, "plan_s": t1 - t0,
            "simulate_s": t2 - t1, "write_s": t3 - t2,
            "playback_ms": 1000 * float(np.mean(per)),
            "playback_max_ms": 1000 * float(np.max(per)),
            "file_mb": size / 2 ** 20, "peak_mb": _peak_mb()}


def _run_case(args: list[str]) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--case", *args], capture_output=True,
                          text=True)
    if proc.returncode != 0:
        return {"case": args[0], "error": proc.stderr.strip().splitlines()[-1:]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def markdown(rows: list[dict]) -> str:
    """The tables of docs/BENCHMARKS.md."""
    try:
        import bpy
        bpy_v = bpy.app.version_string
    except ImportError:
        bpy_v = "not installed"
    lines = [f"Machine: {platform.processor() or platform.machine()}, "
             f"{__import__('os').cpu_count()} cores, Python {platform.python_version()}, "
             f"bpy {bpy_v}; {FPS} fps output, default 1/60 s simulation step.", "",
             "| simulation | fish | seconds | time (s) | fish-steps/s | us/fish-step | peak MB |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r.get("case") == "sim" and r.get("preset", "sapphire_devil") == "sapphire_devil" \
                and "error" not in r:
            lines.append(f"| sim | {r['fish']} | {r['seconds']:g} | {r['time_s']:.2f} | "
                         f"{r['fish_steps_per_s']:.3g} | {r['us_per_fish_step']:.3g} | "
                         f"{r['peak_mb']:.0f} |")
    lines += ["", "| schooling (neon tetra) | fish | seconds | sensing (ms) | time (s) | "
              "s per simulated s | peak MB |", "|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r.get("case") == "sim" and r.get("preset") == "neon_tetra" and "error" not in r:
            lines.append(f"| school | {r['fish']} | {r['seconds']:g} | {1000 * r['sense']:g} | "
                         f"{r['time_s']:.2f} | {r['per_sim_second_s']:.3g} | "
                         f"{r['peak_mb']:.0f} |")
    lines += ["", "| bake | fish | seconds | keys | plan | simulate | map | write | total (s) | "
              "re-bake (s) | raw foreach_set (s) | total/raw | beyond raw / raw | "
              "keyframe_insert (s) | speed-up | peak MB |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r.get("case") == "bake" and "error" not in r:
            ki = (f"{r['keyframe_insert_s']:.1f} | {r['speedup_vs_keyframe_insert']:.0f}x |"
                  if "keyframe_insert_s" in r else "- | - |")
            label = "bake" if r.get("preset", "default") == "default" else \
                f"bake, {r['preset'].replace('_', ' ')}"
            lines.append(f"| {label} | {r['fish']} | {r['seconds']:g} | {r['keys']:,} | "
                         f"{r['plan_s']:.2f} | {r['simulate_s']:.2f} | {r['map_s']:.2f} | "
                         f"{r['write_s']:.2f} | {r['total_s']:.2f} | {r['rebake_s']:.2f} | "
                         f"{r['raw_foreach_set_s']:.2f} | {r['bake_over_raw']:.2f} | "
                         f"{r['beyond_raw']:.2f} | {ki} {r['peak_mb']:.0f} |")
    inst = [r for r in rows if r.get("case") == "instanced" and "error" not in r]
    if inst:
        lines += ["", "| instanced school | fish | seconds | sensing (ms) | cache step | "
                  "bake (s) | "
                  "simulate (s) | write (s) | bake CPU (s) | playback (ms/frame, mean) | "
                  "worst frame (ms) | saved .blend (MB) | peak MB |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        lines += [f"| {r['preset'].replace('_', ' ')} | {r['fish']} | {r['seconds']:g} | "
                  f"{1000 * r['sense']:g} | {r.get('cache_step', 1)} | {r['bake_s']:.2f} | "
                  f"{r['simulate_s']:.2f} | "
                  f"{r['write_s']:.2f} | {r['bake_cpu_s']:.2f} | {r['playback_ms']:.1f} | "
                  f"{r['playback_max_ms']:.1f} | {r['file_mb']:.0f} | {r['peak_mb']:.0f} |"
                  for r in inst]
    for r in rows:
        if r.get("case") == "layers" and "error" not in r:
            lines += ["", f"| simulation, {r['fish']} Sapphire devils x {r['seconds']:g} s, "
                      "layers off one after another | CPU (s) | share of the shipped |",
                      "|---|---:|---:|"]
            top = r["rows"][0][1]
            lines += [f"| {label} | {t:.2f} | {t / top:.0%} |" for label, t in r["rows"]]
    for r in rows:
        if "error" in r:
            lines.append(f"\n{r['case']} failed: {r['error']}")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", nargs="+", help=argparse.SUPPRESS)
    ap.add_argument("--from-log", help="rebuild the table from a previous run's JSON lines")
    ap.add_argument("--sim-only", action="store_true", help="skip the bake cases")
    ap.add_argument("--markdown", help="also write the table to this file")
    ap.add_argument("--docs", action="store_true",
                    help="also put the table into docs/BENCHMARKS.md between the bench markers")
    args = ap.parse_args()
    if args.case:
        kind, n, secs = args.case[0], int(args.case[1]), float(args.case[2])
        if kind == "sim":
            r = case_sim(n, secs)
        elif kind == "school":
            r = case_sim(n, secs, "neon_tetra", float(args.case[3]))
        elif kind == "layers":
            r = case_layers(n, secs)
        elif kind == "bake-school":
            r = case_bake(n, secs, False, "neon_tetra")
        elif kind == "instanced":
            preset = None if args.case[3] == "default" else args.case[3]
            r = case_instanced(n, secs, preset, float(args.case[4]), int(args.case[5]))
        else:
            r = case_bake(n, secs, n <= 100 and secs <= 60)
        print(json.dumps(r))
        return 0
    rows = []
    if args.from_log:
        rows = [json.loads(line) for line in Path(args.from_log).read_text().splitlines()
                if line.startswith("{")]
    for n, s in [] if args.from_log else SIM_CASES:
        rows.append(_run_case(["sim", str(n), str(s)]))
        print(json.dumps(rows[-1]), flush=True)
    for n, s, sense in [] if args.from_log else SCHOOL_CASES:
        rows.append(_run_case(["school", str(n), str(s), str(sense)]))
        print(json.dumps(rows[-1]), flush=True)
    if not args.from_log:
        rows.append(_run_case(["layers", *map(str, LAYER_CASE)]))
        print(json.dumps(rows[-1]), flush=True)
    if not (args.sim_only or args.from_log):
        for kind, cases in (("bake", BAKE_CASES), ("bake-school", BAKE_SCHOOL_CASES)):
            for n, s in cases:
                rows.append(_run_case([kind, str(n), str(s)]))
                print(json.dumps(rows[-1]), flush=True)
        for n, s, preset, sense, step in INSTANCED_CASES:
            rows.append(_run_case(["instanced", str(n), str(s), preset, str(sense),
                                   str(step)]))
            print(json.dumps(rows[-1]), flush=True)
    table = markdown(rows)
    print(table)
    if args.markdown:
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(table)
    if args.docs:
        page = ROOT / "docs" / "BENCHMARKS.md"
        text = page.read_text(encoding="utf-8")
        head, rest = text.split("<!-- bench:begin -->", 1)
        tail = rest.split("<!-- bench:end -->", 1)[1]
        page.write_text(f"{head}<!-- bench:begin -->\n{table}<!-- bench:end -->{tail}",
                        encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
