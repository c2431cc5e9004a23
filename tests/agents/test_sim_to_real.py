"""The sim-to-real loop (agents.sim_to_real, scripts/sim_to_real.py) on one scenario."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from agents.sim_to_real import hidden_plant, sim_to_real
from rotor_gym import RotorParams
from rotor_gym.identify import FRICTION_FIELDS

ROOT = Path(__file__).resolve().parents[2]


def test_hidden_plant_scales_only_the_friction_law() -> None:
    p, h = RotorParams(), hidden_plant(3, 0.2)
    for f in FRICTION_FIELDS:
        assert 0.8 <= getattr(h, f) / getattr(p, f) <= 1.2
    assert h.replace(**{f: getattr(p, f) for f in FRICTION_FIELDS}) == p
    assert hidden_plant(3, 0.2) == h and hidden_plant(4, 0.2) != h
    with pytest.raises(ValueError, match="spread"):
        hidden_plant(0, 1.5)


def test_the_fitted_model_fixes_the_observer_on_the_real_plant() -> None:
    """Identified from the staircase, the friction curve is within 1 % of the real one
    (Table I is ~30 % off); the LQI on the SPR observer built on the fitted model tracks
    the real plant at least 10x better than on Table I, stick-slip free."""
    res = sim_to_real(hidden_plant(0, 0.2), policies=("lqi",), scenarios=["paper-w3.5"])
    assert res.curve_error_fitted < 0.01 < 0.2 < res.curve_error_nominal
    table_i, fitted = res.rows
    assert (table_i["model"], fitted["model"]) == ("Table I", "fitted")
    assert fitted["n_stick_slip_free"] == fitted["n_scenarios"] == 1
    assert fitted["stuck_fraction"] == 0.0
    assert fitted["tracking_rms"] * 10 < table_i["tracking_rms"]
    assert "| Tsl |" in res.parameter_table() and "| fitted |" in res.results_table()


def test_bad_arguments_fail_before_the_long_parts() -> None:
    with pytest.raises(ValueError, match="unknown built-in policy"):
        sim_to_real(RotorParams(), policies=("pid",))
    with pytest.raises(ValueError, match="not among"):
        sim_to_real(RotorParams(), scenarios=["mismatch-drive-w3.5"])
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "sim_to_real.py"), "--spread", "2"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2 and "spread" in out.stderr


@pytest.mark.slow
def test_the_script_end_to_end(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "sim_to_real.py"), "--jobs", "2",
         "--out", str(tmp_path / "s2r.json")],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert "| LQI (x_hat) | fitted | 9/9 |" in out.stdout
    assert (tmp_path / "s2r.json").exists()
