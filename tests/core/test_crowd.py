"""The instanced school's pose cache (core/crowd.py): packing, rotations, poses."""

import math

import numpy as np
import pytest

from lifefish_addon.core import crowd
from lifefish_addon.core.mapping import quat_to_matrix
from lifefish_addon.core.params import load_preset
from lifefish_addon.core.simulate import SimConfig, Tank, simulate


@pytest.fixture(scope="module")
def res():
    tank = Tank(np.eye(4), np.array([0.9, 0.45, 0.45]))
    cfg = SimConfig(tank=tank, fps=24, n_frames=49, seed=3)
    return simulate([load_preset("neon_tetra")] * 5, cfg, fish_seeds=list(range(5)))


def test_euler_round_trip():
    rng = np.random.default_rng(0)
    e = np.stack([rng.uniform(-3, 3, 200), rng.uniform(-1.4, 1.4, 200),
                  rng.uniform(-3, 3, 200)], -1)
    m = crowd.euler_to_matrix(e)
    # Rz @ Ry @ Rx, built by hand for one of them
    a, b, c = e[7]
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    assert np.allclose(m[7], rz @ ry @ rx, atol=1e-12)
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    back = crowd.euler_to_matrix(crowd.quat_to_euler(q))
    assert np.allclose(back, quat_to_matrix(q), atol=1e-9)


def test_pack_layout_matches_the_simulation(res):
    t, n = res.fin_phase.shape
    scale = res.body_length / 0.03
    rnd = crowd.fish_random(np.arange(n), 0)
    c = crowd.pack(res.position * 10.0, res.quaternion, res.fin_phase, scale, rnd)
    assert c.points == (t + 1) * n == len(c.position) == len(c.euler) == len(c.phase)
    assert c.position.dtype == np.float32
    assert np.allclose(c.position[:n, 0], scale, rtol=1e-6)
    assert np.allclose(c.position[:n, 1], rnd, atol=1e-7)
    f, i = 17, 3
    k = (1 + f) * n + i
    assert np.allclose(c.position[k], res.position[f, i] * 10.0, atol=1e-5)
    rot = crowd.euler_to_matrix(c.euler[k].astype(np.float64))
    assert np.allclose(rot, quat_to_matrix(res.quaternion[f, i]), atol=1e-5)
    e = c.euler.reshape(t + 1, n, 3)[1:]
    assert np.abs(np.diff(e, axis=0)).max() < 0.5  # continuous: a blend is the motion
    ph = c.phase.reshape(t + 1, n)[1:]
    assert np.allclose(np.mod(ph - res.fin_phase + math.pi, 2 * math.pi) - math.pi, 0,
                       atol=1e-3)
    assert np.abs(np.diff(ph, axis=0)).max() < math.pi


def test_pack_refuses_too_many_points():
    t, n = 10, crowd.MAX_POINTS // 10
    with pytest.raises(ValueError, match="split the school"):
        crowd.pack(np.zeros((t, n, 3)), np.zeros((t, n, 4)), np.zeros((t, n)),
                   np.ones(n), np.zeros(n))


def test_chunks_cover_the_school_within_the_limit():
    parts = crowd.chunks(10_000, 1441)
    assert [i for r in parts for i in r] == list(range(10_000))
    assert all((1441 + 1) * len(r) <= crowd.MAX_POINTS for r in parts)
    parts = crowd.chunks(25_000, 1441)
    assert len(parts) == 3 and all((1441 + 1) * len(r) <= crowd.MAX_POINTS for r in parts)


def test_fish_random_is_per_fish_and_deterministic():
    a = crowd.fish_random(np.arange(1000), 7)
    assert np.all((a >= 0) & (a < 1)) and len(np.unique(a)) == 1000
    assert abs(a.mean() - 0.5) < 0.05
    assert np.array_equal(crowd.fish_random(np.array([5, 3]), 7), a[[5, 3]])
    assert not np.allclose(crowd.fish_random(np.arange(10), 8), a[:10])


def test_pose_index_nearest_copy_and_wraps():
    k = 12
    ph = crowd.pose_phases(k)
    assert np.array_equal(crowd.pose_index(ph, k), np.arange(k))
    assert np.array_equal(crowd.pose_index(ph + 4 * math.pi, k), np.arange(k))
    assert crowd.pose_index(-0.01, k) == 0 and crowd.pose_index(-ph[1], k) == k - 1
    assert crowd.pose_index(ph[3] + 0.49 * ph[1], k) == 3


def test_bend_moves_the_tail_not_the_head():
    x = np.linspace(-0.5, 0.5, 11)
    v = np.stack([x, np.zeros(11), np.zeros(11)], -1)
    for phase in (0.3, 2.0, 4.5):
        b = crowd.bend(v, phase, 0.1)
        assert np.allclose(b[:, [0, 2]], v[:, [0, 2]])
        assert b[0, 1] == pytest.approx(0.1 * math.sin(phase))  # tail tip (u = 0)
        assert b[-1, 1] == pytest.approx(0.0, abs=1e-12)  # head
    whole = crowd.bend(v, 1.0, 0.1)
    part = crowd.bend(v[5:], 1.0, 0.1, extent=(-0.5, 0.5))
    assert np.allclose(part, whole[5:])


def _min_distance(p):
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    d[np.diag_indices(len(p))] = np.inf
    return d.min()


def test_fill_spots_count_no_overlap_inside_the_box():
    rng = np.random.default_rng(1)
    half = np.array([0.45, 0.225, 0.225])
    p = crowd.fill_spots(half, 0.05, rng, count=600)
    assert p.shape == (600, 3)
    assert _min_distance(p) >= 0.05 - 1e-9
    assert np.all(np.abs(p) <= half - 0.025 + 1e-9)
    with pytest.raises(ValueError, match="only .* fish fit"):
        crowd.fill_spots(half, 0.05, rng, count=100_000)


def test_fill_spots_density_volume_and_taken():
    rng = np.random.default_rng(2)
    half = np.array([0.5, 0.5, 0.5])
    p = crowd.fill_spots(half, 0.02, rng, density_cell=0.05)  # 8000 per m^3
    assert len(p) == 20 ** 3 and _min_distance(p[:2000]) >= 0.02 - 1e-9
    ball = crowd.fill_spots(half, 0.02, rng, density_cell=0.05,
                            inside=lambda x: np.linalg.norm(x, axis=1) < 0.4)
    assert np.all(np.linalg.norm(ball, axis=1) < 0.4)
    assert abs(len(ball) / (4 / 3 * math.pi * 0.4 ** 3) - 8000) < 0.1 * 8000
    taken = np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.1]])
    q = crowd.fill_spots(half, 0.05, rng, count=500, taken=taken)
    assert np.linalg.norm(q[:, None] - taken[None], axis=-1).min() >= 0.05
    with pytest.raises(ValueError, match="lower the density"):
        crowd.fill_spots(half, 0.1, rng, density_cell=0.05)


def test_cached_frames_every_step_to_the_end():
    assert crowd.cached_frames(1441, 1).tolist() == list(range(1441))
    assert crowd.cached_frames(1441, 2).tolist() == list(range(0, 1441, 2))
    assert crowd.cached_frames(24, 2).tolist() == [*range(0, 24, 2), 23]
    assert crowd.cached_frames(1, 3).tolist() == [0]
