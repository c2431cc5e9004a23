"""The versioned robustness suite ``mismatch-v1``: what it covers (tied to its description
in docs/mismatch.md and its results in docs/agents.md), the scenario ``disturbance``
field, and a run through the harness and the ``evaluate`` command with the three LQI
baselines."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from agents import LQIController, evaluate
from agents.cli import main
from agents.scenarios import Scenario, list_suites, load_suite
from rotor_gym import DEFAULT_PARAMS
from rotor_gym.disturbance import Disturbance

DOC = Path(__file__).resolve().parents[2] / "docs" / "mismatch.md"
FRICTION = ("Tsl", "T1", "T2", "w1", "w2", "bl")
CURVE = {"Tsl", "T1", "T2", "bl"}  # the torque levels of (13): the curve scaled as a whole
DRIVE = ("Jl", "Ju", "km", "k_theta", "bup")


def test_mismatch_v1_covers_what_it_says() -> None:
    assert "mismatch-v1" in list_suites()
    s = load_suite("mismatch-v1")
    assert s.version == 1 and len(s.scenarios) == 46
    single = {
        (k, v) for sc in s.scenarios if len(sc.plant_scale) == 1 for k, v in sc.plant_scale.items()
    }
    for f in FRICTION:
        assert {(f, x) for x in (0.8, 0.9, 1.1, 1.2)} <= single, f
    for f in DRIVE:
        assert {(f, 0.9), (f, 1.1)} <= single, f
    curve = sorted(
        next(iter(sc.plant_scale.values()))
        for sc in s.scenarios
        if set(sc.plant_scale) == CURVE
        and len(set(sc.plant_scale.values())) == 1
        and sc.quantization == 0.0
    )
    assert curve == [0.8, 0.9, 1.1, 1.2]
    combos = [sc for sc in s.scenarios if len(sc.plant_scale) > 1 and set(sc.plant_scale) != CURVE]
    assert len(combos) == 4 and {sc.omega_ref for sc in combos} == {2.5, 3.5, 5.0}
    quant = [sc for sc in s.scenarios if sc.quantization > 0.0]
    assert [sc.quantization for sc in quant] == [2 * math.pi / 2000] * 2
    dist = [sc for sc in s.scenarios if sc.disturbance is not None]
    assert {sc.name for sc in dist} == {"torque-lower-const", "torque-both-noise"}
    assert all(sc.horizon == 15.0 and sc.t_transient == 10.0 for sc in s.scenarios)
    assert all(sc.x0 == (0.0, 0.0, 0.0) and sc.x0_hat == (3.0, 3.0, 3.0) for sc in s.scenarios)
    # every scenario's plant is valid: its env can be made
    import gymnasium as gym

    for sc in s.scenarios:
        gym.make("RotorFriction-v0", **sc.env_kwargs(DEFAULT_PARAMS)).close()
    assert "(46 scenarios)" in DOC.read_text()
    agents_doc = (DOC.parent / "agents.md").read_text()
    result = agents_doc[agents_doc.index("## Result on `mismatch-v1` (46 scenarios)") :]
    assert "2026-12-21" in result and "--suite mismatch-v1" in result


def test_scenario_disturbance_field() -> None:
    sc = Scenario.from_dict(
        {
            "name": "d",
            "omega_ref": 3.5,
            "disturbance": {"lower": {"kind": "constant", "value": 0.02}},
        }
    )
    assert isinstance(sc.disturbance, Disturbance)
    assert sc.env_kwargs()["disturbance"] == sc.disturbance
    d = json.loads(json.dumps(sc.as_dict()))
    assert d["disturbance"] == {"lower": {"kind": "constant", "value": 0.02}}
    assert Scenario.from_dict(d) == sc
    assert "disturbance" not in Scenario("n", 3.5).env_kwargs()  # unchanged without one
    with pytest.raises(ValueError, match=r"scenario 'd'.*disturbance\['lower'\]\['kind'\]"):
        Scenario.from_dict(
            {"name": "d", "omega_ref": 3.5, "disturbance": {"lower": {"kind": "x"}}}
        )


def test_disturbance_scenario_runs_and_biases_the_spr_estimate() -> None:
    """An unknown constant torque on the lower disc: the LQI on the SPR estimate keeps the
    disc slipping but tracks with an offset (the observer's model has no such torque); on
    differentiated encoder angles (no model) it tracks."""
    spr = evaluate(LQIController(), "mismatch-v1", scenarios=["torque-lower-const"], record=False)
    enc = evaluate(
        LQIController(),
        "mismatch-v1",
        scenarios=["torque-lower-const"],
        record=False,
        observer_kwargs={"estimator": "numdiff"},
    )
    a, b = spr.results[0].metrics, enc.results[0].metrics
    assert a["stuck_fraction"] == 0.0 and b["stuck_fraction"] == 0.0
    assert a["tracking_rms"] > 0.05 and b["tracking_rms"] < 1e-3


def test_evaluate_command_with_the_lqi_baselines(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "lb"
    argv = ["evaluate", "--suite", "mismatch-v1", "--scenarios", "Tsl+10", "--no-plots"]
    assert main([*argv, "--policy", "lqi", "--policy", "lqi-numdiff", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [r["policy"] for r in summary] == [
        "LQI (x_hat)",
        "LQI (x_hat, numerical differentiation)",
    ]
    rms = [r["aggregate"]["tracking_rms"] for r in summary]
    assert rms[1] < rms[0]  # the model-free speed estimate is not biased by the friction
    assert "1 scenarios in" in capsys.readouterr().out
    bad = [*argv, "--policy", "lqi-numdiff", "--measurement", "encoders", "--out", str(out)]
    assert main(bad) == 2
    assert np.isfinite(rms).all()
