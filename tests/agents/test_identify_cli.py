"""``rotor-gym identify``: a record in, the fitted table, the plot and the JSON out; every
user error exits 2 with one line naming it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.cli import main
from rotor_gym.identify import record_experiment, staircase, write_csv
from rotor_gym.params import RotorParams

HIDDEN = RotorParams().replace(Tsl=0.18, T1=0.07, T2=-0.2, w1=5.0, w2=0.33, bl=0.012)


@pytest.fixture(scope="module")
def record(tmp_path_factory: pytest.TempPathFactory) -> Path:
    s = staircase((0.5, 0.1, 0.02, 2.0, 8.0), hold=4.0, breakaway=2.0)
    r = record_experiment(s.u, HIDDEN, counts=None)
    path = tmp_path_factory.mktemp("rec") / "rig.csv"
    write_csv(path, r.t, r.u, r.theta_u, r.theta_l, comment="simulated, hidden parameters")
    return path


def test_identify_prints_the_table_and_writes_plot_and_json(
    record: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ident"
    js = tmp_path / "fit.json"
    assert main(["identify", str(record), "--out", str(out), "--json", str(js)]) == 0
    text = capsys.readouterr().out
    assert "| field | fitted | stderr | initial | undetermined |" in text
    for f in ("Tsl", "T1", "T2", "w1", "w2", "bl"):
        assert f"| {f} |" in text
    assert (out / "rig_friction.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads(js.read_text())
    assert data["free"] == ["Tsl", "T1", "T2", "w1", "w2", "bl"]
    for f in data["free"]:
        assert data["params"][f] == pytest.approx(getattr(HIDDEN, f), rel=1e-6)
    assert data["initial"]["Tsl"] == RotorParams().Tsl


def test_identify_json_of_undetermined_fields(
    record: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Every field free: the scaling-invariant ones are flagged; their stderr is null."""
    js = tmp_path / "all.json"
    argv = ["identify", str(record), "--free", "Ju,km,bup,k_theta,Jl,Tsl,T1,T2,w1,w2,bl"]
    assert main([*argv, "--no-plot", "--max-nfev", "3", "--json", str(js)]) == 0
    assert "undetermined by this record: Ju, km, bup, k_theta, Jl, Tsl, T1, T2, bl" in (
        capsys.readouterr().out
    )
    data = json.loads(js.read_text())
    assert data["stderr"]["Tsl"] is None and data["undetermined"]["Tsl"] is True
    assert data["stderr"]["w1"] is not None


def test_identify_free_initial_and_no_plot(
    record: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    init = tmp_path / "rig.json"
    init.write_text(json.dumps({"Tsl": 0.17, "T1": 0.07, "T2": -0.2, "w1": 5.0,
                                "w2": 0.33, "bl": 0.012}))  # fmt: skip
    argv = ["identify", str(record), "--free", "Tsl", "--initial", str(init), "--no-plot"]
    assert main([*argv, "--out", str(tmp_path / "o")]) == 0
    text = capsys.readouterr().out
    assert "| Tsl | 0.18 |" in text and "| T1 |" not in text
    assert not list((tmp_path / "o").glob("*.png"))


@pytest.mark.parametrize(
    ("setup", "extra", "match"),
    [
        (lambda d: d / "none.csv", [], "no such record"),
        (lambda d: _write(d / "bad.csv", "t,u,theta_u\n0,1,2\n"), [], "no column 'theta_l'"),
        (lambda d: _write(d / "short.csv", "t,u,theta_u,theta_l\n0,1,2,3\n"), [], "too short"),
        (None, ["--free", "Tsl,mu"], "unknown or unfittable"),
        (None, ["--free", ","], "--free names no field"),
        (None, ["--initial", "{init}"], "unknown RotorParams field"),
    ],
)
def test_identify_user_errors_exit_2(
    record: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], setup, extra, match
) -> None:
    path = record if setup is None else setup(tmp_path)
    init = _write(tmp_path / "init.json", '{"Tsl": 0.1, "friction": 2}')
    extra = [a.replace("{init}", str(init)) for a in extra]
    assert main(["identify", str(path), "--no-plot", *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rotor-gym identify: error: ") and match in err
    assert err.count("\n") == 1


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path
