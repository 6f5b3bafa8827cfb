"""Behaviour is unchanged: the same seed gives the saved reference arrays, to a tolerance.

One reference set (tests/data/reference/<case>.npz, written by tests/reference_cases.py)
serves every numpy version and CPU. Floats are compared to ``ATOL`` (1e-9 in metres,
radians, seconds and their rates), modules, modes and event counts exactly, and the
per-fish step counters to a stated slack; ``reference_cases.differences`` says why.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from tests import reference_cases as rc

CASES = list(rc.cases())


def _reference(case: str) -> dict:
    """The saved arrays of ``case``; a missing file fails the test that needs it."""
    path = rc.reference_path(case)
    if not path.exists():
        pytest.fail(f"no reference {path.name}: run `python tests/reference_cases.py` at a "
                    "commit whose behaviour is known good, and commit the file")
    with np.load(path, allow_pickle=False) as ref:
        return {k: ref[k] for k in ref.files}


@pytest.mark.parametrize("case", CASES)
def test_same_seed_gives_the_reference_to_the_tolerance(case):
    assert rc.differences(rc.run_case(case), _reference(case)) == []


def test_every_reference_file_is_a_case():
    """No stale generation of references is kept: every file is read by a test."""
    names = {p.stem for p in rc.OUT_DIR.glob("*.npz")}
    assert names == set(CASES)
    assert not [p for p in rc.OUT_DIR.iterdir() if p.suffix != ".npz"]


def test_the_paper_case_has_every_layer_beyond_the_paper_off():
    fish, _ = rc.cases()["sapphire_devil_paper"]
    assert all(f.collision.thickness == 0.0 and f.actuator.ramp_time == 0.0 for f in fish)
    ref = _reference("sapphire_devil_paper")
    assert not ref["collided_count"].any()


def _perturbed(ref: dict, key: str, by: float) -> dict:
    out = dict(ref)
    a = ref[key].copy()
    a.flat[a.size // 2] += by
    out[key] = a
    return out


@pytest.mark.parametrize("key", ["position", "yaw", "fin_phase"])
def test_the_tolerance_passes_last_bit_noise_and_catches_a_real_change(key):
    ref = _reference("world")
    assert rc.differences(_perturbed(ref, key, 1e-12), ref) == []
    found = rc.differences(_perturbed(ref, key, 1e-6), ref)
    assert len(found) == 1 and found[0].startswith(f"{key}: 1e-06 off")


def test_exact_channels_and_counters_are_judged_as_stated():
    ref = _reference("world")
    moved = dict(ref, module=ref["module"].copy())
    moved["module"][0, 0] = (moved["module"][0, 0] + 1) % 4
    assert rc.differences(moved, ref) == ["module: 1 values differ (exact channel)"]
    slack = int(np.ceil(rc.COUNTER_SLACK * rc._steps(ref)))
    near = dict(ref, contained_count=ref["contained_count"] + slack)
    assert rc.differences(near, ref) == []
    far = dict(ref, contained_count=ref["contained_count"] + slack + 1)
    assert rc.differences(far, ref) == [f"contained_count: {slack + 1} steps off (slack {slack})"]
    nan = dict(ref, food_eaten_time=np.zeros_like(ref["food_eaten_time"]))
    assert rc.differences(nan, ref) == ["food_eaten_time: NaN in other places"]


# numpy picks its SIMD kernels at run time; NPY_DISABLE_CPU_FEATURES switches the AVX-512
# ones off, so an AVX-512 machine runs the kernels of an AVX2-only one (the bits differ:
# world's fin_phase by 4e-14). On an AVX2-only machine the variable changes nothing.
# The names of numpy 1.26 and 2.4 both (a name a release does not know is ignored); the
# same file sets tools/run_tests.sh's second core pass.
AVX512 = (rc.ROOT / "tests" / "data" / "avx512_kernels.txt").read_text().strip()


_AVX_RUN = """
import json, numpy as np
from tests import reference_cases as rc
try:
    from numpy._core._multiarray_umath import __cpu_features__ as cpu
except ImportError:  # numpy 1
    from numpy.core._multiarray_umath import __cpu_features__ as cpu
out = {"avx512": bool(cpu.get("AVX512F")), "bad": {}, "same_bits": True}
for case in ("world", "neon_tetra"):
    got, want = rc.run_case(case), dict(np.load(rc.reference_path(case)))
    out["bad"][case] = rc.differences(got, want)
    out["same_bits"] &= all(np.asarray(got[k]).tobytes() == want[k].tobytes() for k in want)
print(json.dumps(out))
"""


def test_the_references_hold_with_the_avx512_kernels_off():
    """The AVX2 kernels move the floats (on an AVX-512 machine the bits differ, so the
    switch took effect) and every case still matches its reference to the tolerance."""
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=AVX512,
               PYTHONPATH=str(rc.ROOT))
    run = subprocess.run([sys.executable, "-c", _AVX_RUN], env=env, capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["bad"] == {"world": [], "neon_tetra": []}
    if out["avx512"]:
        assert not out["same_bits"], "NPY_DISABLE_CPU_FEATURES changed no kernel"
