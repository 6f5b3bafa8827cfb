"""The commands run in-process through ``cli.main``: what ``simulate`` writes, and bad
arguments answered with one line and exit status 2, changing nothing."""

import numpy as np
import pytest

from lifefish_addon import cli
from lifefish_addon.core import analysis


def test_npz_contract(tmp_path):
    out = tmp_path / "s.npz"
    from lifefish_addon.cli import main
    assert main(["simulate", "--preset", "p2", "--fish", "4", "--seconds", "3", "--fps", "24",
                 "--seed", "7", "--out", str(out)]) == 0
    d = np.load(out)
    T, N = 73, 4
    assert d["time"].shape == (T,) and d["position"].shape == (T, N, 3)
    assert d["quaternion"].shape == (T, N, 4)
    for k in ("speed", "module", "mode", "fin_angle"):
        assert d[k].shape == (T, N), k
    assert d["tank_matrix"].shape == (4, 4) and d["tank_size"].shape == (3,)
    assert d["body_length"].shape == (N,)
    assert '"P2"' in str(d["params"])
    assert set(np.unique(d["module"])) <= {0, 1, 2, 3}
    assert np.allclose(np.linalg.norm(d["quaternion"], axis=2), 1.0)


def test_cli_errors_are_one_line_exit_2(tmp_path, capsys):
    from lifefish_addon.cli import main
    bad = tmp_path / "bad.json"
    bad.write_text('{"accelerate": {"force": -1}}')
    for argv in (["simulate", "--preset", str(bad), "--out", "x.npz"],
                 ["simulate", "--fish", "0", "--out", "x.npz"],
                 ["simulate", "--tank", "1,2", "--out", "x.npz"],
                 ["simulate", "--bogus"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("lifefish: error:") and "\n" not in err


def test_simulate_command_makes_a_cylinder(tmp_path):
    out = tmp_path / "round.npz"
    assert cli.main(["simulate", "--tank-shape", "cylinder", "--tank", "0.4,0.2",
                     "--seconds", "2", "--fish", "2", "--out", str(out)]) == 0
    with np.load(out, allow_pickle=False) as d:
        assert str(d["tank_shape"]) == "cylinder"
        np.testing.assert_allclose(d["tank_size"], [0.4, 0.4, 0.2])
        pos, arena = analysis.simulation_topview(d)
    assert analysis.fitted_circle(arena) == pytest.approx((0.0, 0.0, 0.2 / np.median(
        np.load(out)["body_length"])), abs=1e-9)


@pytest.mark.parametrize("argv, words", [
    (["simulate", "--tank-shape", "cylinder"], "must be equal"),
    (["simulate", "--tank-shape", "cylinder", "--tank", "0.4"], "DIAMETER,HEIGHT"),
    (["simulate", "--tank-shape", "cylinder", "--tank", "0.4,-0.2"], "positive"),
    (["simulate", "--tank-shape", "ball"], "invalid choice"),
    (["fit", "T", "--arena", "circle:1,2"], "circle:CX,CY,R"),
    (["fit", "T", "--arena", "circle:1,2,x"], "circle:CX,CY,R"),
    (["fit", "T", "--arena", "circle:0,0,0"], "radius R must be positive"),
    (["fit", "T", "--arena", "circle0,0,1"], "circle:CX,CY,R"),
    (["fit", "T", "--arena", "1,2,3"], "X0,Y0,X1,Y1"),
    (["compare", "A", "B", "--arena", "circle:0,0,nan"], "finite"),
])
def test_cli_parse_errors_are_one_line_and_exit_2(argv, words, tmp_path, capsys):
    csv = tmp_path / "t.csv"
    csv.write_text("track,time,x,y\n" + "".join(f"1,{i / 25},{0.01 * i},0\n"
                                                  for i in range(100)))
    argv = [str(csv) if a in ("T", "A", "B") else a for a in argv]
    argv += ["--out", str(tmp_path / ("o.npz" if argv[0] == "simulate" else "o.json"))]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lifefish: error:") and words in err[0], err
    assert not (tmp_path / "o.json").exists() and not (tmp_path / "o.npz").exists()
