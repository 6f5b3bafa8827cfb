"""Before/after: bench.py's simulation rows of two checkouts, interleaved in one run.

    git worktree add --detach out/base COMMIT      # the checkout to compare against
    python benchmarks/compare.py out/base . --rounds 3 --markdown out/compare.md
    python benchmarks/compare.py out/base . --case sapphire_devil:100:60

Each case is bench.py's ``case_sim`` of that checkout in a fresh process, alternating which
checkout goes first; the table gives each side's median wall time (bench.py's measure) and
CPU time of the simulating thread (less sensitive to other load on a shared machine;
BLAS worker threads excluded), and the ratios.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench import SCHOOL_CASES, SIM_CASES  # noqa: E402

_SNIPPET = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
import bench
import lifefish_addon.core.params, lifefish_addon.core.simulate  # imported before the clock
n, secs, preset, sense = int(sys.argv[2]), float(sys.argv[3]), sys.argv[4], float(sys.argv[5])
c0 = time.thread_time()
r = bench.case_sim(n, secs, preset, sense)
r["cpu_s"] = time.thread_time() - c0
print(json.dumps(r))
"""


def _case(root: Path, n: int, secs: float, preset: str, sense: float) -> tuple[float, float]:
    """Wall time (bench.py's own measure) and CPU time of one case of that checkout."""
    proc = subprocess.run([sys.executable, "-c", _SNIPPET, str(root / "benchmarks"), str(n),
                           str(secs), preset, str(sense)], capture_output=True, text=True,
                          check=True)
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    return r["time_s"], r["cpu_s"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--markdown", type=Path)
    ap.add_argument("--max-fish-seconds", type=float, default=float("inf"),
                    help="skip the cases of more fish x simulated seconds than this")
    ap.add_argument("--case", action="append", default=[], metavar="PRESET:N:S[:SENSE]",
                    help="run only these cases (repeatable), e.g. sapphire_devil:100:60")
    a = ap.parse_args()
    cases = ([(n, s, "sapphire_devil", 0.0) for n, s in SIM_CASES]
             + [(n, s, "neon_tetra", x) for n, s, x in SCHOOL_CASES])
    if a.case:
        cases = [(int(c.split(":")[1]), float(c.split(":")[2]), c.split(":")[0],
                  float(c.split(":")[3]) if c.count(":") > 2 else 0.0) for c in a.case]
    cases = [c for c in cases if c[0] * c[1] <= a.max_fish_seconds]
    rows = ["| preset | fish | s | sense (s) | wall before | wall after | after / before "
            "| CPU before | CPU after | after / before |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for case in cases:
        wall: dict[str, list[float]] = {"before": [], "after": []}
        cpu: dict[str, list[float]] = {"before": [], "after": []}
        for r in range(a.rounds):
            order = ("before", "after") if r % 2 == 0 else ("after", "before")
            for side in order:
                w, c = _case(getattr(a, side), *case)
                wall[side].append(w)
                cpu[side].append(c)
        wb, wa = (statistics.median(wall[k]) for k in ("before", "after"))
        cb, ca = (statistics.median(cpu[k]) for k in ("before", "after"))
        n, secs, preset, sense = case
        rows.append(f"| {preset} | {n} | {secs:g} | {sense:g} | {wb:.3f} | {wa:.3f} | "
                    f"{wa / wb:.3f} | {cb:.3f} | {ca:.3f} | {ca / cb:.3f} |")
        print(rows[-1], json.dumps({"wall": wall, "cpu": cpu}), flush=True)
    note = (f"\nMedian of {a.rounds} interleaved runs per side, each case a fresh process; "
            f"Python {platform.python_version()}, {platform.machine()}.\n")
    table = "\n".join(rows) + "\n" + note
    print(table)
    if a.markdown:
        a.markdown.parent.mkdir(parents=True, exist_ok=True)
        a.markdown.write_text(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
