"""The simulation loop (core/simulate.py): a core without bpy, the same seed the same
run, and a school or settings it cannot run refused with a clear error. Each layer's
tests are in the layer's own file (test_senses, test_memory, test_selection,
test_actuator, test_body, test_constraints, test_sampling)."""

import subprocess
import sys

import numpy as np
import pytest

from lifefish_addon.core.params import ParamError, load_preset
from lifefish_addon.core.simulate import SimConfig
from tests.simulation import TANK, run


def test_core_imports_without_bpy():
    code = ("import sys, lifefish_addon.core.simulate, lifefish_addon.core.analysis, "
            "lifefish_addon.cli; assert 'bpy' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_same_seed_identical_other_seed_different():
    a, b, c = run(seed=5), run(seed=5), run(seed=6)
    for k, v in a.arrays().items():
        assert np.array_equal(v, b.arrays()[k]), k
    assert not np.allclose(a.position, c.position)


def test_bad_inputs_are_clear_errors():
    with pytest.raises(ParamError, match="outside the tank"):
        run(n=1, initial_position=[[5.0, 0, 0]])
    with pytest.raises(ParamError, match="larger than the tank"):
        run(load_preset("p4").replace("fin", body_length=1.0), n=1)
    with pytest.raises(ParamError, match="shorter than the simulation step"):
        run(load_preset("p4").replace("selection", decision_interval=0.005), n=1)
    with pytest.raises(ParamError, match="n_frames"):
        SimConfig(tank=TANK, n_frames=0)
    with pytest.raises(ParamError, match="fps"):
        SimConfig(tank=TANK, fps=0.0)
