"""Fit a preset to the first half of a recording, as tests/validation/test_half_split.py
does, so that the blind test can judge it against the second half (README, "Blind
test")::

    python tools/fit_first_half.py RECORDING.npy OUT.json [--seed 0] [--body-length-m 0.035]

then ``python -m lifefish_addon compare RECORDING.npy --discriminate --simulate OUT.json
--span HALF,END --out DIR`` (the second half's span is printed).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from lifefish_addon.core import fit, params, tracks  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tracks")
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--body-length-m", type=float, default=0.035)
    ap.add_argument("--rounds", type=int, default=fit.ROUNDS, help="refinement simulations")
    ap.add_argument("--preset", default="sapphire_devil",
                    help="preset the fit starts from (as the shipped zebrafish fit)")
    args = ap.parse_args(argv)
    rec = tracks.load_tracks(args.tracks, body_length_m=args.body_length_m)
    half = rec.duration_s / 2.0
    name = Path(args.out).stem
    result = fit.fit(rec.window(0.0, half), params.load_preset(args.preset), seed=args.seed,
                     rounds=args.rounds, name=name)
    print(fit.table(result))
    params.save_preset(result.params, args.out)
    print(f"wrote {args.out}; judge it on the second half: --span {half:.3f},"
          f"{rec.duration_s:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
