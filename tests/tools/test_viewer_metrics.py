"""The viewer metrics of tools/viewer_metrics.py on runs with known answers."""

import json

import numpy as np
import pytest

from tools import viewer_metrics as vm


def synthetic(T=10, fps=10.0):
    """Two fish, L = 0.1 m, side by side along x: 5 mm apart for the first half of the
    frames, 10 cm apart after; fish 0 at the bottom, fish 1 in the middle."""
    pos = np.zeros((T, 2, 3))
    pos[:, 0] = [0.0, 0.0, -0.2]
    pos[:, 1] = [0.0, 0.1, -0.2]
    pos[: T // 2, 1, 1] = 0.005
    pos[:, :, 0] = np.arange(T)[:, None] * 0.01  # both swim +x at 0.1 m/s
    return {"position": pos, "yaw": np.zeros((T, 2)), "pitch": np.zeros((T, 2)),
            "body_length": np.full(2, 0.1), "tank_matrix": np.eye(4),
            "tank_size": np.array([0.9, 0.45, 0.45]), "speed": np.full((T, 2), 0.1),
            "fps": fps, "contained_count": np.array([3, 0]),
            "params": json.dumps({"config": {"n_frames": T, "fps": fps, "dt": 0.05}})}


def test_body_contacts_counts_the_frames_with_bodies_inside_each_other():
    c = vm.body_contacts(synthetic())
    assert c["intersecting_frames"] == 0.5 and c["axes_close_frames"] == 0.5
    far = synthetic()
    far["position"][:, 1, 1] = 0.03  # 0.3 BL apart: capsules of 0.25 BL touch no more
    c = vm.body_contacts(far)
    assert c["intersecting_frames"] == 0.0 and c["axes_close_frames"] == 0.0


def test_tank_use_and_containment_share():
    d = synthetic()
    u = vm.tank_use(d)
    assert u["near_boundary"] == 1.0  # both are within 1 BL of the bottom (z = -0.2)
    assert u["height_used"] == pytest.approx(0.0, abs=1e-12)
    d["position"][:, 1, 2] = 0.0
    assert vm.tank_use(d)["near_boundary"] == 0.5
    assert vm.containment_share(d) == pytest.approx(3 / (2 * 19))  # 19 steps of 0.05 s


def test_skewness_from_positions_agrees_with_a_smooth_speed():
    T, fps = 200, 30.0
    t = np.arange(T) / fps
    x = 0.1 * t + 0.02 * np.sin(t)  # speed 0.1 + 0.02 cos t
    d = synthetic(T, fps)
    d["position"][:, 0, 0] = x
    d["position"][:, 1, 0] = x
    d["speed"] = np.stack([0.1 + 0.02 * np.cos(t)] * 2, axis=1)
    held, consistent = vm.skewness_pair(d)
    assert consistent == pytest.approx(held, abs=0.05)
