"""The paper's Table 2: the four patterns P1-P4 separate as it says, sudden (P3, P4)
against calm (P1, P2) by the acceleration, complex (P2, P4) against simple turns."""

import numpy as np
import pytest

from lifefish_addon.core import analysis
from tests.simulation import run


def _stats(preset):
    res = run(preset, n=10, seconds=60, seed=3)
    acc = analysis.accelerations(res.speed, res.fps)
    turn = analysis.turn_rates(res.quaternion, res.fps)
    free = res.mode[1:] == 0  # turning other than wall avoidance
    return float(np.std(acc)), float(turn[free].mean())


@pytest.mark.slow
def test_patterns_separate_as_table_2_says():
    s = {p: _stats(p) for p in ("p1", "p2", "p3", "p4")}
    for sudden in ("p3", "p4"):
        for calm in ("p1", "p2"):
            assert s[sudden][0] >= 2 * s[calm][0], (sudden, calm, s)
    for complex_ in ("p2", "p4"):
        for simple in ("p1", "p3"):
            assert s[complex_][1] >= 2 * s[simple][1], (complex_, simple, s)
