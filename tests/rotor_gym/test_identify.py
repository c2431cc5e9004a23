"""rotor_gym.identify: recovery of the friction law from encoder records, the guess,
the experiment helpers, the CSV files and every bad-data error.

The default suite recovers the six friction fields to round-off from a short noise-free
staircase; the ``slow`` tests run the documented staircase with 2000-count encoders on
hidden parameter sets (friction fields +-25 %), with noise, and the held-out stick-slip
period.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import rotor_gym  # noqa: F401  (registers RotorFriction-v0)
from rotor_gym.friction import friction_torque
from rotor_gym.identify import (
    FITTABLE_FIELDS,
    FRICTION_FIELDS,
    MIN_SAMPLES,
    check_experiment,
    fit_friction_curve,
    fit_params,
    read_csv,
    record_experiment,
    record_stick_slip_period,
    staircase,
    steady_points,
    steady_voltage,
    stick_slip_period,
    write_csv,
)
from rotor_gym.identify import data as data_mod
from rotor_gym.identify.fit import _Coordinates, _Objective
from rotor_gym.identify.shooting import ShootingProblem, segment_bounds
from rotor_gym.params import RotorParams

TABLE_I = RotorParams()
Q = 2.0 * math.pi / 2000
#: A short staircase (22 s): slow slip, the stick-slip band, fast slip.
SHORT = (0.5, 0.1, 0.02, 2.0, 8.0)
HIDDEN = TABLE_I.replace(Tsl=0.18, T1=0.07, T2=-0.2, w1=5.0, w2=0.33, bl=0.012)


def hidden_params(seed: int, spread: float = 0.25) -> RotorParams:
    """Table I with each friction field scaled by a factor in ``1 +- spread``."""
    rng = np.random.default_rng(seed)
    return TABLE_I.replace(
        **{f: getattr(TABLE_I, f) * (1.0 + rng.uniform(-spread, spread)) for f in FRICTION_FIELDS}
    )


@pytest.fixture(scope="module")
def short_record() -> tuple[np.ndarray, ...]:
    s = staircase(SHORT, hold=4.0, breakaway=2.0)
    r = record_experiment(s.u, HIDDEN, counts=None)
    return r.t, r.u, r.theta_u, r.theta_l


# ------------------------------------------------------------------ recovery
def test_noise_free_short_staircase_recovers_the_law_to_round_off(short_record) -> None:
    res = fit_params(*short_record)
    assert res.success
    assert res.free == FRICTION_FIELDS
    for f in FRICTION_FIELDS:
        assert getattr(res.params, f) == pytest.approx(getattr(HIDDEN, f), rel=1e-6), f
    assert res.friction_error(HIDDEN) < 1e-6
    assert res.rms < 1e-8
    assert not any(res.undetermined.values())
    assert set(res.stderr) == set(FRICTION_FIELDS)
    assert all(0.0 <= e < 1e-6 for e in res.stderr.values())
    # the fields that are not free are those of initial
    for f in ("Ju", "km", "bup", "k_theta", "Jl", "u_max"):
        assert getattr(res.params, f) == getattr(TABLE_I, f)
    assert res.initial == TABLE_I
    assert res.cost == pytest.approx(0.5 * float(res.residual @ res.residual))
    assert res.n_fev >= 1 and res.n_segments >= 5 and res.elapsed_s > 0.0
    d = res.as_dict()
    assert d["params"]["Tsl"] == res.params.Tsl and d["free"] == list(FRICTION_FIELDS)
    assert "| Tsl |" in res.table()


def test_a_rate_without_its_amplitude_is_flagged_undetermined() -> None:
    """With ``T1 = 0`` the rate ``w1`` changes nothing: flagged, standard error inf."""
    plant = HIDDEN.replace(T1=0.0)
    s = staircase(SHORT, hold=4.0, breakaway=2.0)
    r = record_experiment(s.u, plant, counts=None)
    res = fit_params(r.t, r.u, r.theta_u, r.theta_l, initial=plant.replace(Tsl=0.178),
                     free=("Tsl", "w1"))  # fmt: skip
    assert res.undetermined == {"Tsl": False, "w1": True}
    assert math.isinf(res.stderr["w1"]) and res.stderr["Tsl"] < 1e-6
    assert res.params.Tsl == pytest.approx(plant.Tsl, rel=1e-6)


@pytest.mark.slow
def test_scaling_invariance_is_flagged_undetermined(short_record) -> None:
    """Scaling every torque and inertia of (12) by one factor changes no angle: those
    fields are flagged (standard error inf); the rates w1, w2 are still determined."""
    res = fit_params(*short_record, free=FITTABLE_FIELDS, max_nfev=20)
    scaled = {"Ju", "km", "bup", "k_theta", "Jl", "Tsl", "T1", "T2", "bl"}
    assert {f for f, v in res.undetermined.items() if v} == scaled
    assert all(math.isinf(res.stderr[f]) for f in scaled)
    for f in ("w1", "w2"):
        assert res.params.__getattribute__(f) == pytest.approx(getattr(HIDDEN, f), rel=1e-6)
        assert math.isfinite(res.stderr[f])


def test_free_subset_keeps_the_rest_from_initial(short_record) -> None:
    start = HIDDEN.replace(Tsl=0.15)
    res = fit_params(*short_record, initial=start, free="Tsl")
    assert res.free == ("Tsl",)
    assert res.params.Tsl == pytest.approx(HIDDEN.Tsl, rel=1e-6)
    assert res.params.replace(Tsl=HIDDEN.Tsl) == HIDDEN


def test_a_field_that_starts_at_zero_is_found(short_record) -> None:
    """``bl = 0`` in ``initial`` (on its bound) does not freeze the search."""
    res = fit_params(*short_record, initial=HIDDEN.replace(bl=0.0, Tsl=0.15), free="Tsl,bl")
    assert res.params.bl == pytest.approx(HIDDEN.bl, rel=1e-6)
    assert res.params.Tsl == pytest.approx(HIDDEN.Tsl, rel=1e-6)


def test_invalid_trial_parameters_get_the_penalty_residual(short_record) -> None:
    exp = check_experiment(*short_record)
    prob = ShootingProblem(exp, 2.0)
    coords = _Coordinates(TABLE_I, FRICTION_FIELDS)
    obj = _Objective(prob, coords, prob.initial_states())
    obj.penalty = 7.0
    z = np.zeros(len(FRICTION_FIELDS))
    z[FRICTION_FIELDS.index("w1")] = coords.upper[FRICTION_FIELDS.index("w1")]
    z[FRICTION_FIELDS.index("T1")] = 500.0  # T1 * w1 / 2 / Jl far beyond STIFFNESS_MAX
    with pytest.raises(ValueError, match="too stiff"):
        coords.params(z)
    r = obj.fun(z)
    assert r.shape == (prob.n_residuals,) and np.all(r == 7.0)
    assert np.all(obj.jac(z) == 0.0)


# ------------------------------------------------------------------ bad data
def _valid(n: int = 300) -> list[np.ndarray]:
    t = np.arange(n) * 0.01
    return [t, np.full(n, 1.0), np.linspace(0, 3, n), np.linspace(0, 1, n)]


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda c: c.__setitem__(1, c[1][:-1]), "equal lengths"),
        (lambda c: c[2].__setitem__(17, np.nan), r"theta_u must be finite.*sample 17"),
        (lambda c: c[3].__setitem__(5, np.inf), r"theta_l must be finite.*sample 5"),
        (lambda c: c[1].__setitem__(0, -np.inf), "u must be finite"),
        (lambda c: c[0].__setitem__(50, c[0][50] + 0.003), "uniformly sampled"),
        (lambda c: c[0].__setitem__(50, c[0][49]), "strictly increasing"),
        (lambda c: [c.__setitem__(i, c[i][: MIN_SAMPLES - 1]) for i in range(4)], "too short"),
        (lambda c: c.__setitem__(3, np.zeros_like(c[3])), "no slip"),
        (
            lambda c: c.__setitem__(
                3, np.full_like(c[3], 0.01) + 1e-3 * np.arange(c[3].size) / c[3].size
            ),
            "no slip",
        ),
        (lambda c: c.__setitem__(0, np.stack([c[0], c[0]])), "one-dimensional"),
        (lambda c: c.__setitem__(1, c[1].astype(bool)), "real numbers"),
        (lambda c: c.__setitem__(2, ["a"] * c[2].size), "real number"),
    ],
)
def test_bad_records_are_refused_naming_the_problem(change, match) -> None:
    cols = _valid()
    keep = [np.array(c, copy=True) for c in _valid()]
    change(cols)
    before = [np.array(c, copy=True) if isinstance(c, np.ndarray) else c for c in cols]
    with pytest.raises(ValueError, match=match):
        fit_params(*cols)
    for c, b in zip(cols, before, strict=True):  # the caller's arrays are not changed
        if isinstance(c, np.ndarray) and c.dtype.kind == "f":
            np.testing.assert_array_equal(c, b)
    check_experiment(*keep)  # the unchanged record passes


def test_small_timing_jitter_is_uniform_enough() -> None:
    cols = _valid()
    cols[0] = cols[0] + 1e-6 * np.sin(np.arange(cols[0].size))  # 1e-4 of the period
    assert check_experiment(*cols).dt == pytest.approx(0.01, rel=1e-6)


@pytest.mark.parametrize(
    ("free", "match"),
    [
        (["Tsl", "mu"], r"unknown or unfittable field\(s\) \['mu'\]"),
        (["u_max"], "amplifier limit"),
        (["Tsl", "Tsl"], "twice"),
        ([], "at least one"),
        ("", "at least one"),
        ([3], "strings"),
    ],
)
def test_bad_free_is_refused(short_record, free, match) -> None:
    with pytest.raises(ValueError, match=match):
        fit_params(*short_record, free=free)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"segment": 0.0}, "segment must be > 0"),
        ({"segment": 0.01}, "at least two periods"),
        ({"max_nfev": 0}, "max_nfev"),
        ({"max_nfev": True}, "max_nfev"),
        ({"initial": {"Tsl": 0.1}}, "RotorParams"),
    ],
)
def test_bad_options_are_refused(short_record, kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        fit_params(*short_record, **kwargs)


# ------------------------------------------------------------------ the guess
def test_steady_points_lie_on_the_law_and_the_curve_fit_recovers_it() -> None:
    s = staircase((0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.3), hold=10.0)
    r = record_experiment(s.u, HIDDEN, counts=None)
    exp = check_experiment(r.t, r.u, r.theta_u, r.theta_l)
    pts = steady_points(exp, HIDDEN.k_theta)
    assert len(pts) >= 6
    truth = np.asarray(friction_torque(pts.speed, HIDDEN))
    np.testing.assert_allclose(pts.torque, truth, atol=0.01 * HIDDEN.Tsl)
    # the law fitted to exact points of itself at these speeds is the law
    exact = type(pts)(pts.speed, truth, pts.window)
    fitted = fit_friction_curve(exact, TABLE_I)
    w = np.geomspace(0.01, 0.5, 50)
    np.testing.assert_allclose(
        friction_torque(w, fitted), friction_torque(w, HIDDEN), atol=1e-3 * HIDDEN.Tsl
    )
    assert fit_friction_curve(exact, TABLE_I, fields=()) is TABLE_I


def test_segments_cover_the_record_and_restart_at_steps() -> None:
    s = staircase(SHORT, hold=4.0, breakaway=2.0)
    r = record_experiment(s.u, HIDDEN, counts=None)
    exp = check_experiment(r.t, r.u, r.theta_u, r.theta_l)
    start, length = segment_bounds(exp, 2.0)
    assert start[0] == 0 and int(length.sum()) == exp.n
    np.testing.assert_array_equal(start[1:], (start + length)[:-1])
    assert set(s.starts.tolist()) <= set(start.tolist())
    assert length.min() >= 100 and length.max() <= 300


# ------------------------------------------------------------------ experiments
def test_staircase_levels_are_the_steady_voltages() -> None:
    s = staircase((0.1, 2.0), hold=1.0, dt=0.01, breakaway=0.5)
    assert s.u.size == 150 + 100 and s.t[1] == 0.01
    np.testing.assert_array_equal(s.starts, [0, 150])
    assert s.levels[1] == steady_voltage(2.0)
    # at the steady voltage the slip equilibrium of (12) at that speed is a fixed point
    p = TABLE_I
    x1 = float(friction_torque(2.0, p)) / p.k_theta
    assert p.km * s.levels[1] - p.k_theta * x1 - p.bup * 2.0 == pytest.approx(0.0, abs=1e-12)
    neg = staircase((0.1, 2.0), hold=1.0, breakaway=0.0, negative=True)
    np.testing.assert_array_equal(neg.u[200:], -neg.u[:200])
    default = staircase()
    assert default.u.max() <= TABLE_I.u_max and default.t[-1] > 100.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"speeds": ()}, "at least one"),
        ({"speeds": (0.1, 0.0)}, "non-zero"),
        ({"speeds": (0.1, 12.0)}, r"speeds\[1\] = 12.0 rad/s needs .* beyond u_max"),
        ({"speeds": (0.1, np.nan)}, "finite"),
        ({"hold": 0.05}, "at least 10 samples"),
        ({"hold": -1.0}, "hold must be > 0"),
        ({"breakaway": -1.0}, "breakaway"),
        ({"negative": "yes"}, "negative must be a bool"),
        ({"params": {"Tsl": 0.1}}, "RotorParams"),
    ],
)
def test_bad_staircase_arguments(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        staircase(**kwargs)


def test_recorder_measures_as_the_env_does() -> None:
    """``record_experiment`` gives the encoder angles of ``RotorFriction-v0`` with
    ``observe_encoders`` and 2000-count quantization for the voltages the env applied."""
    env = gym.make("RotorFriction-v0", observe_encoders=True, quantization=Q, params=HIDDEN)
    obs, _ = env.reset(seed=0, options={"state": [0.0, 0.0, 0.0]})
    rng = np.random.default_rng(0)
    angles, us = [obs[1:]], []
    for a in rng.uniform(0.1, 0.8, 300):
        obs, *_, info = env.step(np.array([a], dtype=np.float32))
        angles.append(obs[1:])
        us.append(info["u"])
    rec = record_experiment(np.append(us, 0.0), HIDDEN)
    np.testing.assert_array_equal(np.column_stack((rec.theta_u, rec.theta_l)), angles)
    assert np.all(np.abs(rec.theta_l / Q - np.round(rec.theta_l / Q)) < 1e-9)
    assert rec.theta_l.max() > 10 * Q  # it moved
    noisy = record_experiment(np.append(us, 0.0), HIDDEN, noise_std=1e-3, seed=1)
    assert 5e-4 < np.std(noisy.theta_l - rec.theta_l) < 2e-3


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"counts": 0}, "counts"),
        ({"counts": 2000.0}, "counts"),
        ({"counts": True}, "counts"),
        ({"noise_std": -1.0}, "noise_std"),
        ({"x0": (0.0, 0.0)}, "x0"),
        ({"dt": 0.0}, "dt"),
    ],
)
def test_bad_recorder_arguments(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        record_experiment(np.ones(10), **kwargs)
    with pytest.raises(ValueError, match="u must be"):
        record_experiment(np.ones((2, 2)))


def test_stick_slip_period_of_the_paper_run() -> None:
    ss = stick_slip_period(TABLE_I, 2.0)
    assert 4.0 < ss.period < 5.0 and ss.cycles >= 5 and 0.05 < ss.stuck_fraction < 0.5
    with pytest.raises(ValueError, match=r"no stick-slip limit cycle at u = 0\.2 V"):
        stick_slip_period(TABLE_I, 0.2)
    with pytest.raises(ValueError, match="t_transient"):
        stick_slip_period(TABLE_I, 2.0, t_final=10.0, t_transient=10.0)


@pytest.mark.parametrize("u", [1.5, 2.0, 3.0])
def test_period_measured_on_an_encoder_record_is_the_simulated_one(u: float) -> None:
    rec = record_experiment(np.full(6000, u), TABLE_I)
    measured = record_stick_slip_period(rec.t, rec.theta_l, t_transient=20.0)
    simulated = stick_slip_period(TABLE_I, u)
    assert measured.cycles == simulated.cycles
    assert measured.period == pytest.approx(simulated.period, rel=2e-3)


def test_bad_period_records_are_refused() -> None:
    t = np.arange(1000) * 0.01
    with pytest.raises(ValueError, match="no stick-slip limit cycle in the record"):
        record_stick_slip_period(t, 0.3 * t)  # steady slip
    with pytest.raises(ValueError, match="equal length"):
        record_stick_slip_period(t, t[:-1])
    with pytest.raises(ValueError, match="min_stick"):
        record_stick_slip_period(t, t, min_stick=0.0)


# ------------------------------------------------------------------ CSV
def test_csv_round_trip_is_exact(tmp_path: Path, short_record) -> None:
    path = write_csv(tmp_path / "r.csv", *short_record, comment="rig 1\nstaircase")
    text = path.read_text()
    assert text.startswith("# rig 1\n# staircase\nt,u,theta_u,theta_l\n")
    for a, b in zip(read_csv(path), short_record, strict=True):
        np.testing.assert_array_equal(a, b)
    # column order and extra columns do not matter
    rows = [line.split(",") for line in text.splitlines()[2:]]
    other = "\n".join(",".join((r[3], "x", r[0], r[2], r[1])) for r in rows)
    (tmp_path / "o.csv").write_text(
        other.replace("theta_l,x,t,theta_u,u", "theta_l,x,t,theta_u,u", 1)
    )
    for a, b in zip(read_csv(tmp_path / "o.csv"), short_record, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "no header"),
        ("# only a comment\n", "no header"),
        ("t,u,theta_u\n0,1,2\n", "no column 'theta_l'"),
        ("t,u,theta_u,theta_l,u\n0,1,2,3,4\n", "column 'u' 2 times"),
        ("t,u,theta_u,theta_l\n0,1,2\n", "line 2: 3 cells"),
        (
            "t,u,theta_u,theta_l\n0,1,2,3\n0.01,1,x,3\n",
            "line 3, column theta_u: 'x' is not a number",
        ),
        ("t,u,theta_u,theta_l\n0,1,2,nan\n", "line 2, column theta_l: 'nan' is not finite"),
        ("t,u,theta_u,theta_l\n", "no data rows"),
    ],
)
def test_bad_csv_files_are_refused_naming_the_line(tmp_path: Path, text, match) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_csv(path)


def test_csv_limits_and_missing_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(FileNotFoundError):
        read_csv(tmp_path / "none.csv")
    (tmp_path / "bin.csv").write_bytes(b"t,u,theta_u,theta_l\n\xff\xfe\n")
    with pytest.raises(ValueError, match="not a UTF-8"):
        read_csv(tmp_path / "bin.csv")
    monkeypatch.setattr(data_mod, "MAX_CSV_BYTES", 10)
    (tmp_path / "big.csv").write_text("t,u,theta_u,theta_l\n0,0,0,0\n")
    with pytest.raises(ValueError, match="larger than the limit"):
        read_csv(tmp_path / "big.csv")
    with pytest.raises(ValueError, match="equal lengths"):
        write_csv(tmp_path / "w.csv", [0.0, 1.0], [0.0], [0.0], [0.0])
    assert not (tmp_path / "w.csv").exists()


# ------------------------------------------------------------------ slow: the requirements
@pytest.fixture(scope="module")
def documented_staircase():
    return staircase()


@pytest.mark.slow
def test_noise_free_documented_staircase_recovers_to_round_off(documented_staircase) -> None:
    hidden = hidden_params(0)
    r = record_experiment(documented_staircase.u, hidden, counts=None)
    res = fit_params(r.t, r.u, r.theta_u, r.theta_l)
    for f in FRICTION_FIELDS:
        assert getattr(res.params, f) == pytest.approx(getattr(hidden, f), rel=1e-6), f
    assert res.friction_error(hidden) < 1e-6


def _held_out_period(hidden: RotorParams, fitted: RotorParams) -> float:
    """Relative error of the fitted model's stick-slip period against the period measured
    on a held-out 60 s encoder record of the hidden plant at the first of 2, 1.5, 3 V
    where it stick-slips."""
    for u in (2.0, 1.5, 3.0):
        try:
            stick_slip_period(hidden, u)  # the plant truly sticks there
        except ValueError:
            continue
        rec = record_experiment(np.full(6000, u), hidden)
        true = record_stick_slip_period(rec.t, rec.theta_l, t_transient=20.0).period
        return abs(stick_slip_period(fitted, u).period / true - 1.0)
    raise AssertionError("no stick-slip limit cycle at 1.5, 2 or 3 V")


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_quantized_staircase_meets_the_curve_and_period_requirements(
    documented_staircase, seed: int
) -> None:
    """2000-count encoders, friction fields +-25 %: the fitted curve is within 1 % of Tsl
    (the goal; 3 % required) over [0.01, 10] rad/s, the held-out period within 2 %."""
    hidden = hidden_params(seed)
    r = record_experiment(documented_staircase.u, hidden)
    res = fit_params(r.t, r.u, r.theta_u, r.theta_l)
    assert res.friction_error(hidden) < 0.01
    assert not any(res.undetermined.values())
    assert _held_out_period(hidden, res.params) < 0.02
    # the residual is the quantization's: q / sqrt(12) per angle
    assert res.rms == pytest.approx(Q / math.sqrt(12.0), rel=0.1)


@pytest.mark.slow
def test_standard_errors_match_the_actual_errors() -> None:
    """Over six hidden parameter sets (2000-count encoders), the actual errors divided by
    the stated standard errors have a root mean square near 1 (0.5 to 2)."""
    u = staircase(hold=4.0).u
    z = []
    for seed in range(6):
        hidden = hidden_params(seed)
        r = record_experiment(u, hidden)
        res = fit_params(r.t, r.u, r.theta_u, r.theta_l)
        z += [(getattr(res.params, f) - getattr(hidden, f)) / res.stderr[f] for f in res.free]
    assert 0.5 < float(np.sqrt(np.mean(np.square(z)))) < 2.0


@pytest.mark.slow
def test_any_rich_input_identifies_the_law() -> None:
    """Not only a staircase: random levels held 50 ms (segments cut by time alone)."""
    rng = np.random.default_rng(0)
    u = np.repeat(rng.uniform(0.0, 4.0, 600), 5)
    r = record_experiment(u, HIDDEN)
    res = fit_params(r.t, r.u, r.theta_u, r.theta_l)
    assert res.friction_error(HIDDEN) < 0.01


@pytest.mark.slow
def test_quantized_and_noisy_staircase(documented_staircase) -> None:
    hidden = hidden_params(5)
    r = record_experiment(documented_staircase.u, hidden, noise_std=2e-3, seed=5)
    res = fit_params(r.t, r.u, r.theta_u, r.theta_l)
    assert res.friction_error(hidden) < 0.01
    assert _held_out_period(hidden, res.params) < 0.02
