"""Counter-based random numbers: one independent stream per fish, vectorised.

A draw is a pure function of (fish key, counter, slot), so fish i's numbers depend only
on the seed and i, never on how many other fish share the school or in which order
they are drawn. The mixer is SplitMix64's finaliser over a Weyl sequence.
"""

from __future__ import annotations

import math

import numpy as np

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_SLOT = np.uint64(0xD1B54A32D192ED03)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = (np.uint64(s) for s in (30, 27, 31, 11))


def fish_keys(seed: int, fish_seeds: np.ndarray) -> np.ndarray:
    """One 64-bit key per fish from the scene seed and each fish's own seed."""
    return np.array([np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(s) & 0xFFFFFFFF])
                     .generate_state(1, np.uint64)[0] for s in fish_seeds], dtype=np.uint64)


def uniform(keys: np.ndarray, counter: np.ndarray | int, slot: int) -> np.ndarray:
    """Uniform floats in [0, 1), one per key, for this counter and slot."""
    with np.errstate(over="ignore"):
        x = keys + np.asarray(counter, dtype=np.uint64) * _GAMMA + np.uint64(slot + 1) * _SLOT
        x = (x ^ (x >> _S30)) * _M1
        x = (x ^ (x >> _S27)) * _M2
        x = x ^ (x >> _S31)
    return (x >> _S11).astype(np.float64) * (1.0 / 9007199254740992.0)


def symmetric(keys: np.ndarray, counter: np.ndarray | int, slot: int) -> np.ndarray:
    """Uniform floats in [-1, 1): the paper's R(a) is a * symmetric(...)."""
    return 2.0 * uniform(keys, counter, slot) - 1.0


def normal(keys: np.ndarray, counter: np.ndarray | int, slots: tuple[int, int]) -> np.ndarray:
    """Standard normal floats, one per key, from the uniforms of two slots (Box-Muller)."""
    u1 = uniform(keys, counter, slots[0])
    u2 = uniform(keys, counter, slots[1])
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * math.pi * u2)
