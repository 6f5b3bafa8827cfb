"""Command line: ``simulate`` and ``analyze`` need only numpy; ``bake``/``render`` need bpy."""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import numpy as np

from .core.fit import CANDIDATES, MAX_CANDIDATES
from .core.params import ParamError, load_preset
from .core.simulate import Food, SimConfig, Tank, simulate

# The species preset a fit starts from, and whose body length a recording defaults to.
DEFAULT_SPECIES = "zebrafish"


class CliError(Exception):
    """A problem with the arguments: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        raise CliError(message)


def _floats(text: str, n: int, what: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise CliError(f"{what} {text!r}: expected {n} comma-separated numbers") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise CliError(f"{what} {text!r}: expected {n} finite comma-separated numbers")
    return vals


def _track_flags(p: argparse.ArgumentParser) -> None:
    """The flags that say how to read a recording (see core/tracks.py)."""
    p.add_argument("--fps", type=float, help="frame rate of the recording (else the file's)")
    p.add_argument("--body-length", type=float,
                   help="body length in the file's units (else the file's; CSV: metres)")
    p.add_argument("--body-length-m", type=float,
                   help="real body length in metres (default: the species preset's)")
    p.add_argument("--arena", metavar="X0,Y0,X1,Y1",
                   help="arena in file units: a box X0,Y0,X1,Y1 or a round arena "
                        "circle:CX,CY,R (else the file's border, else the tracks' "
                        "bounding box)")


def _arena(text: str) -> tuple:
    """--arena: a box X0,Y0,X1,Y1 or a circle circle:CX,CY,R (file units)."""
    if text.strip().lower().startswith("circle"):
        body = text.strip()[len("circle"):]
        if not body.startswith(":"):
            raise CliError(f"--arena {text!r}: a round arena is circle:CX,CY,R")
        cx, cy, r = _floats(body[1:], 3, "--arena circle:CX,CY,R")
        if r <= 0:
            raise CliError(f"--arena {text!r}: the radius R must be positive")
        return ("circle", cx, cy, r)
    return tuple(_floats(text, 4, "--arena X0,Y0,X1,Y1 (or circle:CX,CY,R)"))


def _track_kwargs(args) -> dict:
    blm = args.body_length_m
    if blm is None:
        blm = load_preset(getattr(args, "preset", None) or DEFAULT_SPECIES).fin.body_length
    arena = _arena(args.arena) if args.arena else None
    return {"fps": args.fps, "body_length": args.body_length, "body_length_m": blm,
            "arena": arena}


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="python -m lifefish_addon",
                 description="LifeFish: life-like fish motion after Satoi et al.")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("simulate", help="simulate a school and write an .npz (no bpy)")
    s.add_argument("--preset", default="sapphire_devil",
                   help="preset name (p1..p4, sapphire_devil) or a JSON file path")
    s.add_argument("--fish", type=int, default=1, help="number of fish")
    s.add_argument("--seconds", type=float, default=60.0, help="duration in seconds")
    s.add_argument("--fps", type=float, default=24.0, help="output frames per second")
    s.add_argument("--seed", type=int, default=0, help="random seed")
    s.add_argument("--dt", type=float, default=SimConfig.dt, help="simulation step in seconds")
    s.add_argument("--sense-interval", type=float, default=SimConfig.sense_interval,
                   help="seconds between two looks of the senses (0: every step)")
    s.add_argument("--tank", default="0.9,0.45,0.45",
                   help="tank inner size X,Y,Z in metres (centred at the origin); a "
                        "cylinder: DIAMETER,HEIGHT (or X,Y,Z with X = Y)")
    s.add_argument("--tank-shape", choices=("box", "cylinder"), default="box",
                   help="box, or an upright cylinder (round arena)")
    s.add_argument("--food", action="append", default=[], metavar="X,Y,Z",
                   help="a food point in world metres (repeatable)")
    s.add_argument("--out", required=True, help="output .npz path")
    a = sub.add_parser("analyze", help="metrics.json and figures from a simulation .npz or "
                       "a recording (.npy, .csv or ZebraZoom results .txt)")
    a.add_argument("npz", help="simulation .npz, idtracker.ai .npy, track,frame,x,y .csv or "
                   "ZebraZoom results .txt")
    a.add_argument("--out", required=True, help="output folder")
    a.epilog = ("Without matplotlib only metrics.json is written: a note says the figures "
                "were skipped, exit status 0.")
    _track_flags(a)
    c = sub.add_parser("compare", help="overlay recordings and simulations; metric table")
    c.add_argument("inputs", nargs="+", help="two or more .npz / .npy / .csv files (one "
                   "recording and any .npz with --discriminate)")
    c.add_argument("--out", required=True, help="output folder")
    _track_flags(c)
    from .discriminate import add_arguments

    add_arguments(c)
    f = sub.add_parser("fit", help="infer a preset from a recording (no bpy)")
    f.add_argument("tracks", help="idtracker.ai .npy or track,frame,x,y .csv")
    f.add_argument("--out", required=True, help="preset .json to write")
    _track_flags(f)
    f.add_argument("--seed", type=int, default=0, help="random seed of the refinement")
    f.add_argument("--preset", default=DEFAULT_SPECIES,
                   help="species preset the fit starts from (mass, drag, fins, ...)")
    f.add_argument("--name", help="preset name (default: from the output file)")
    f.add_argument("--rounds", type=int, default=30, help="refinement simulations (max)")
    f.add_argument("--candidates", type=int, default=CANDIDATES,
                   help="fits from as many seeds; the one whose 4 s windows look likest "
                   f"to the recording's is kept (default {CANDIDATES}; 1: one fit)")
    b = sub.add_parser("bake", help="open a .blend, bake its school, save it (needs bpy)")
    b.add_argument("blend")
    b.add_argument("--out", help="save to this path instead of overwriting")
    b.add_argument("--seed", type=int, help="override the scene's seed")
    r = sub.add_parser("render", help="render stills and a clip of a .blend (needs bpy)")
    r.add_argument("blend")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--engines", default="CYCLES",
                   help="comma-separated engines for the stills: CYCLES, EEVEE")
    r.add_argument("--frame", type=int, help="frame for the stills")
    r.add_argument("--samples", type=int, default=16, help="samples of the stills")
    r.add_argument("--clip-frames", type=int, default=48,
                   help="frames in the MP4 clip from the scene's start (0: no clip)")
    r.add_argument("--clip-samples", type=int, default=1,
                   help="Cycles samples per clip frame (denoised)")
    r.add_argument("--sheet", type=int, default=0,
                   help="frames across the clip on contact_sheet.png (0: none)")
    r.add_argument("--resolution", type=int, default=50,
                   help="render size in percent of the scene's resolution")
    r.add_argument("--clip-camera",
                   help="camera object of the clip and the sheet (default: the scene's)")
    r.add_argument("--check", action="store_true",
                   help="measure the clip (fish size, still scenery, detail, ghosts, "
                        "colours) into check/check.json and print one summary line")
    return ap


def _tank(text: str, shape: str) -> Tank:
    """--tank with --tank-shape: a box X,Y,Z, or a cylinder D,H (or X,Y,Z with X = Y)."""
    if shape == "box":
        return Tank(np.eye(4), np.array(_floats(text, 3, "--tank")))
    n = len(text.split(","))
    vals = _floats(text, 2 if n == 2 else 3, "--tank DIAMETER,HEIGHT (cylinder)")
    if n == 3 and not math.isclose(vals[0], vals[1], rel_tol=1e-9):
        raise CliError(f"--tank {text} with --tank-shape cylinder: X and Y are its diameter "
                       "and must be equal (or give DIAMETER,HEIGHT)")
    return Tank.cylinder(np.eye(4), vals[0] / 2.0, vals[-1])


def cmd_simulate(args) -> int:
    if args.fish < 1:
        raise CliError(f"--fish {args.fish}: need at least one fish")
    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise CliError(f"--seconds {args.seconds}: must be a positive number")
    if not (math.isfinite(args.fps) and args.fps > 0):
        raise CliError(f"--fps {args.fps}: must be a positive number")
    tank = _tank(args.tank, args.tank_shape)
    food = None
    if args.food:
        food = Food(np.zeros(1), np.array([_floats(f, 3, "--food") for f in args.food]))
    params = load_preset(args.preset)
    out = Path(args.out)
    if out.is_dir():
        raise CliError(f"--out {out}: is a folder; give a file path such as {out}/school.npz")
    cfg = SimConfig(tank=tank, fps=args.fps, n_frames=int(math.floor(args.seconds * args.fps
                                                                     + 1e-9)) + 1,
                    seed=args.seed, dt=args.dt, sense_interval=args.sense_interval,
                    food=food)
    res = simulate([params] * args.fish, cfg)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        res.save_npz(out)
    except OSError as e:
        raise CliError(f"--out {out}: cannot write ({e.strerror}): choose a writable path"
                       ) from None
    print(f"wrote {args.out}: {args.fish} fish, {len(res.time)} frames at {args.fps:g} fps, "
          f"hard containment used {int(res.contained_count.sum())} times")
    return 0


def cmd_analyze(args) -> int:
    """analyze: metrics.json and figures of a simulation .npz or a recording."""
    from .core.tracks import TrackError
    from .report import NoMatplotlib, analyze

    figures, flags = True, {} if args.npz.lower().endswith(".npz") else _track_kwargs(args)
    try:
        metrics = analyze(args.npz, args.out, **flags)
    except NoMatplotlib as e:
        metrics, figures = e.metrics, False
    except TrackError as e:
        raise CliError(str(e)) from None
    except (OSError, KeyError, ValueError) as e:
        raise CliError(f"{args.npz}: cannot analyse ({e})") from None
    if metrics.get("source") == "recording":
        t = metrics["topview"]
        what = (f"{metrics['n_fish']} fish, {metrics['duration_s']:.1f} s; "
                f"speed median {t['speed_median']:.3g} BL/s")
    else:
        what = f"acceleration skewness {(metrics.get('acceleration') or {}).get('skewness')}"
    print(f"wrote {Path(args.out) / 'metrics.json'}{' and figures' if figures else ''}; {what}")
    if not figures:
        print("lifefish: note: figures skipped, this Python has no matplotlib: "
              "pip install matplotlib (tools/lifefish has it)", file=sys.stderr)
    return 0


def _discriminate(args) -> int:
    from .core.tracks import TrackError
    from .discriminate import NoSklearn, run, table_markdown

    try:
        result = run(args, _track_kwargs(args), DEFAULT_SPECIES)
    except (NoSklearn, TrackError, ValueError, OSError, KeyError) as e:
        raise CliError(str(e)) from None
    print(table_markdown(result), end="")
    print(f"wrote {args.out}/blind.md, blind.json")
    return 0


def cmd_compare(args) -> int:
    if not args.discriminate and (args.simulate or args.span or args.repeats != 1):
        raise CliError("--simulate, --span and --repeats belong to the blind test: add "
                       "--discriminate")
    if args.discriminate and len(args.inputs) == 1:
        return _discriminate(args)
    if len(args.inputs) < 2:
        raise CliError("compare needs at least two files")
    if args.discriminate:
        _discriminate(args)
    from .compare import compare, table_markdown
    from .core.analysis import jsonable
    from .core.tracks import TrackError

    try:
        table = compare(args.inputs, args.out, **_track_kwargs(args))
    except (TrackError, OSError, KeyError) as e:
        raise CliError(str(e)) from None
    except RuntimeError as e:
        raise CliError(f"wrote {args.out}/table.md; {e}") from None
    print(table_markdown(jsonable(table)), end="")
    print(f"wrote {args.out}/table.md, table.json, distributions.png, spectra.png, "
          "occupancy.png")
    return 0


def _progress_bar(fraction: float, text: str) -> None:
    filled = int(round(30 * fraction))
    print(f"\rfit [{'#' * filled}{'.' * (30 - filled)}] {100 * fraction:3.0f}% {text:<34}",
          end="\n" if fraction >= 1.0 else "", file=sys.stderr, flush=True)


def cmd_fit(args) -> int:
    import os

    from .core.fit import fit, table
    from .core.params import save_preset
    from .core.tracks import JUMP_RATIO, TrackError, load_tracks

    folder = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(folder):
        raise CliError(f"--out {args.out}: folder {folder} does not exist; create it first")
    if not 0 <= args.rounds <= 200:
        raise CliError(f"--rounds {args.rounds}: must be 0..200")
    if not 1 <= args.candidates <= MAX_CANDIDATES:
        raise CliError(f"--candidates {args.candidates}: must be 1..{MAX_CANDIDATES}")
    base = load_preset(args.preset)
    try:
        rec = load_tracks(args.tracks, **_track_kwargs(args))
    except (TrackError, OSError) as e:
        raise CliError(str(e)) from None
    if rec.jumps:
        print(f"lifefish: {rec.jumps} tracking jump(s) blanked (a step over "
              f"{JUMP_RATIO:g}x both its neighbours: the tracker lost the fish)")
    name = args.name or os.path.splitext(os.path.basename(args.out))[0]
    try:
        result = fit(rec, base, seed=args.seed, rounds=args.rounds, name=name,
                     progress=lambda f, t: _progress_bar(f, t), candidates=args.candidates)
    except KeyboardInterrupt:  # Ctrl-C: one line, nothing written
        print(f"\nlifefish: fit cancelled: {args.out} not written", file=sys.stderr)
        return 130
    _progress_bar(1.0, "done")
    print(table(result))
    part = f"{args.out}.part"
    try:  # written whole or not at all
        save_preset(result.params, part)
        os.replace(part, args.out)
    except KeyboardInterrupt:
        if os.path.exists(part):
            os.remove(part)
        print(f"lifefish: fit cancelled: {args.out} not written", file=sys.stderr)
        return 130
    print(f"wrote {args.out}")
    return 0


def _need_bpy():
    try:
        from .blender import cli_bpy
    except ImportError as e:
        raise CliError(f"this command needs Blender's Python module: pip install bpy ({e})"
                       ) from None
    return cli_bpy


def cmd_bake(args) -> int:
    info = _need_bpy().bake_file(args.blend, args.out, seed=args.seed)
    first, last = info["frames"]
    print(f"baked {len(info['fish'])} fish, frames {first}-{last}, {info['keys']:,} keys "
          f"in {info['seconds']:.1f} s: {args.out or args.blend}")
    for w in info["warnings"]:
        print(f"  warning: {w}")
    return 0


def cmd_render(args) -> int:
    engines = tuple(e.strip().upper() for e in args.engines.split(",") if e.strip())
    if not 1 <= args.resolution <= 100:
        raise CliError(f"--resolution {args.resolution}: must be 1..100 percent")
    for name in ("samples", "clip_samples"):
        if getattr(args, name) < 1:
            raise CliError(f"--{name.replace('_', '-')} {getattr(args, name)}: need 1 or more")
    if args.clip_frames < 0 or args.sheet < 0:
        raise CliError("--clip-frames and --sheet: need 0 or more")
    paths = _need_bpy().render_file(args.blend, args.out, engines=engines,
                                    still_frame=args.frame, clip_frames=args.clip_frames,
                                    samples=args.samples, clip_samples=args.clip_samples,
                                    resolution_percentage=args.resolution, sheet=args.sheet,
                                    clip_camera=args.clip_camera, check=args.check)
    for p in (paths.values() if isinstance(paths, dict) else paths):
        print(f"wrote {p}")
    return 0


COMMANDS = {"simulate": cmd_simulate, "analyze": cmd_analyze, "bake": cmd_bake,
            "render": cmd_render, "compare": cmd_compare, "fit": cmd_fit}


def _bake_error() -> type:
    """The Blender layer's user-facing error, when bpy is importable."""
    try:
        from .blender.errors import BakeError
    except ImportError:
        return CliError
    return BakeError


def exit_past_blender(code: int) -> None:
    """Exit now, without Blender's own exit: with Python classes registered the PyPI bpy
    4.2 and 4.3 crash there and 4.5 hangs. Everything is written by then; this removes
    the session's temporary folder, which Blender's exit would have."""
    import shutil

    import bpy

    sys.stdout.flush()
    sys.stderr.flush()
    if bpy.app.tempdir:
        shutil.rmtree(bpy.app.tempdir, ignore_errors=True)
    os._exit(code)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; errors print one line and return 2.

    As the process's own command line (``argv`` None), a command that loaded bpy ends
    the process here (see ``exit_past_blender``).
    """
    try:
        code = _main(argv)
    except BaseException:  # a bug or Ctrl+C: the traceback, then the same way out
        if argv is None and "bpy" in sys.modules:
            import traceback

            traceback.print_exc()
            exit_past_blender(1)
        raise
    if argv is None and "bpy" in sys.modules:
        exit_past_blender(code)
    return code


def _main(argv: list[str] | None) -> int:
    try:
        args = _parser().parse_args(argv)
        scene_errors = (_bake_error(),) if args.command in ("bake", "render") else ()
        try:
            return COMMANDS[args.command](args)
        except scene_errors as e:
            raise CliError(str(e)) from None
    except (CliError, ParamError) as e:
        print(f"lifefish: error: {e}", file=sys.stderr)
        return 2
