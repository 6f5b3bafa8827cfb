"""A fit whose cost does not grow with the recording: a window sample of a long
recording, a fixed simulation per round, a progress bar, and Ctrl-C."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lifefish_addon.core import analysis, fit, tracks
from lifefish_addon.core.params import load_preset

ROOT = Path(__file__).resolve().parent.parent
FPS = 25.0
BL = 0.035


def walk(seconds: float, n_fish: int = 1, seed: int = 0) -> np.ndarray:
    """A smooth random walk (T, N, 2) in metres inside a 0.6 m box, at FPS."""
    rng = np.random.default_rng(seed)
    n_t = int(seconds * FPS) + 1
    heading = np.cumsum(rng.normal(0, 0.15, (n_t, n_fish)), axis=0)
    speed = 0.05 + 0.04 * np.abs(np.sin(np.arange(n_t) / 7.0))[:, None]
    step = np.stack([np.cos(heading), np.sin(heading)], -1) * (speed / FPS)[..., None]
    pos = np.cumsum(step, axis=0)
    return 0.3 - np.abs((pos % 1.2) - 0.6)  # folded back into [-0.3, 0.3]


def recording(seconds: float, n_fish: int = 1) -> tracks.Recording:
    pos = walk(seconds, n_fish) / BL
    arena = np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]) / BL
    return tracks.Recording(pos, FPS, arena, BL, BL, "walk")


def test_a_long_recording_is_read_from_evenly_spread_windows():
    rec = recording(20 * 60)
    sample = fit.sample_windows(rec)
    width = max(int(fit.WINDOW_S * FPS), fit.WINDOW_SEGMENTS * analysis.WELCH_SEGMENT)
    count = int(fit.SAMPLE_S * FPS) // width
    assert sample.position.shape == (count * width + 2 * (count - 1), 1, 2)
    gaps = np.flatnonzero(np.isnan(sample.position[:, 0, 0]))
    ends = np.arange(1, count) * (width + 2) - 2  # two NaN frames after each window
    np.testing.assert_array_equal(gaps, np.sort(np.concatenate([ends, ends + 1])))
    # the first window is the recording's start, the last its end
    np.testing.assert_array_equal(sample.position[:width], rec.position[:width])
    np.testing.assert_array_equal(sample.position[-width:], rec.position[-width:])
    assert count * width / FPS <= fit.SAMPLE_S
    short = recording(60)
    assert fit.sample_windows(short) is short
    # the statistics of the sample are those of the whole, within their tolerances
    whole = analysis.topview_metrics(rec.position, FPS, rec.arena)
    part = analysis.topview_metrics(sample.position, FPS, sample.arena)
    for k in ("speed_median", "speed_cv", "turn_rate_median", "spectrum_slope", "wall_share"):
        assert fit.mismatch(k, part[k], whole[k]) < 0.5, k


def test_each_round_simulates_the_same_however_long_the_recording(monkeypatch):
    """The simulation a round runs (fish, frames) is fixed: SIM_S seconds of the
    recording's fish count held within MIN_SIM_FISH..MAX_SIM_FISH."""
    seen = []

    class Stop(Exception):
        pass

    def spy(fish, config, **kw):
        seen.append((len(fish), config.n_frames))
        raise Stop

    monkeypatch.setattr(fit, "simulate", spy)
    p = load_preset("zebrafish")
    for seconds, n in ((20, 1), (20 * 60, 1), (30, 12), (5 * 60, 40)):
        with pytest.raises(Stop):
            fit.simulated_stats(p, recording(seconds, n), seed=0)
    frames = int(fit.SIM_S * FPS) + 1
    assert seen == [(fit.MIN_SIM_FISH, frames), (fit.MIN_SIM_FISH, frames), (12, frames),
                    (fit.MAX_SIM_FISH, frames)]


def _read_until(proc, stream, marker: bytes, timeout: float) -> bytes:
    """What the process wrote on ``stream`` until ``marker`` (or the timeout)."""
    os.set_blocking(stream.fileno(), False)
    got, end = b"", time.monotonic() + timeout
    while marker not in got and time.monotonic() < end and proc.poll() is None:
        chunk = stream.read()
        if chunk:
            got += chunk
        else:
            time.sleep(0.05)
    return got


def test_ctrl_c_ends_the_fit_with_one_line_and_no_preset(tmp_path):
    """A fit of a 20-minute recording shows its progress bar; SIGINT (Ctrl-C) then ends
    it with one line, exit status 130 and no preset (nor a partial one)."""
    npy, out = tmp_path / "long.npy", tmp_path / "fitted.json"
    np.save(npy, walk(20 * 60))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "lifefish_addon", "fit", str(npy), "--out", str(out),
         "--fps", str(FPS), "--body-length", str(BL), "--body-length-m", str(BL)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        # as from a terminal: a job started in the background inherits SIGINT ignored,
        # and Python then leaves it ignored (no KeyboardInterrupt to test)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        err = _read_until(proc, proc.stderr, b"fit [", timeout=240)
        assert b"fit [" in err, err
        proc.send_signal(signal.SIGINT)
        rest_out, rest_err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130
    text = (err + rest_err).decode()
    lines = [ln for ln in text.replace("\r", "\n").splitlines() if ln.strip()]
    assert lines[-1] == f"lifefish: fit cancelled: {out} not written"
    assert not [ln for ln in lines if not ln.startswith("fit [")][:-1], text
    assert "Traceback" not in text and not rest_out.strip()
    assert not out.exists() and not Path(f"{out}.part").exists()
