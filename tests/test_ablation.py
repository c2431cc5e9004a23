"""Tests of the ablation runner (agents.ablation, scripts/ablation.py)."""

from __future__ import annotations

import copy
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.ablation import (
    AblationGrid,
    MeasurementChannel,
    cell_key,
    estimation_metrics,
    list_grids,
    load_grid,
    run_ablation,
)

ROOT = Path(__file__).resolve().parents[1]

#: A tiny grid: short runs, cheap observers, every condition kind, closed loop on.
TINY = {
    "name": "tiny-v1",
    "version": 1,
    "run": {
        "dt": 0.01,
        "horizon": 1.0,
        "t_transient": 0.5,
        "tolerance": 0.5,
        "seeds": [0, 1],
        "x0_hat": [3.0, 3.0, 3.0],
        "open_loop": {"u": 2.0, "x0": [0.0, 0.0, 0.0]},
        "closed_loop": {"omega_ref": 3.5, "x0": [0.0, 0.0, 0.0]},
    },
    "observers": {
        "spr": {"substeps": 2},
        "luenberger": {},
        "numdiff": {},
        "oracle": {},
    },
    "conditions": {
        "nominal": {},
        "noise": {"noise_std": 0.001},
        "delay": {"delay": 2, "quantization": 0.0031415926535897933},
        "mismatch": {"plant_scale": {"Tsl": 1.2, "Jl": 1.1}, "x0_hat": [0.0, 1.0, -1.0]},
    },
}


def _tiny(**changes):
    g = copy.deepcopy(TINY)
    for path, value in changes.items():
        node = g
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    return g


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ablation")
    return run_ablation(TINY, out, jobs=1, progress=False), out


# ------------------------------------------------------------------ grid validation
def test_shipped_grids_load():
    assert {"default-v1", "full-v1"} <= set(list_grids())
    g = load_grid("default")
    assert g.name == "default-v1"
    assert set(g.observers) == {"spr", "luenberger", "numdiff", "ekf", "oracle"}
    assert len(g.cells()) == len(g.observers) * len(g.conditions)
    assert load_grid("full").name == "full-v1"
    assert AblationGrid.from_dict(g.to_dict()) == g  # round trip


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"observers": {"kalmann": {}}}, "unknown observer 'kalmann'"),
        ({"observers": {"numdiff": {"cutof_hz": 3.0}}}, r"unknown option\(s\) \['cutof_hz'\]"),
        ({"observers": {"numdiff": {"cutoff_hz": 80.0}}}, "Nyquist"),
        ({"observers": {"x": {"type": "nope"}}}, "unknown observer 'nope'"),
        ({"observers": {"spr": {"substeps": 0}}}, "substeps"),
        ({"observers": {}}, "non-empty"),
        ({"conditions": {"c": {"noise": 0.1}}}, r"unknown key\(s\) \['noise'\]"),
        ({"conditions": {"c": {"noise_std": -0.1}}}, "noise_std must be finite and >= 0"),
        ({"conditions": {"c": {"delay": 1.5}}}, "delay must be an integer"),
        ({"conditions": {"c": {"delay": 500}}}, "not shorter than the run"),
        ({"conditions": {"c": {"plant_scale": {"mass": 1.1}}}}, "not a scalable RotorParams"),
        ({"conditions": {"c": {"plant_scale": {"Jl": -1.0}}}}, "must be finite and > 0"),
        ({"conditions": {"c": {"x0_hat": [1.0, 2.0]}}}, "list of 3 numbers"),
        ({"run__seeds": []}, "non-empty list"),
        ({"run__seeds": [0, 0]}, "duplicates"),
        ({"run__t_transient": 2.0}, "must be < horizon"),
        ({"run__open_loop": {"u": 7.0}}, "hardware limit"),
        ({"run__closed_loop": {"omega_ref": 0.0}}, "non-zero"),
        ({"run__dt": "fast"}, "run.dt must be a number"),
        ({"extra": 1}, r"unknown key\(s\) \['extra'\]"),
    ],
)
def test_bad_grids_raise_clear_errors(changes, match):
    with pytest.raises(ValueError, match=match):
        load_grid(_tiny(**changes))


def test_bad_grid_names_and_files(tmp_path):
    with pytest.raises(ValueError, match="unknown grid 'nope'"):
        load_grid("nope")
    with pytest.raises(ValueError, match="no grid file"):
        load_grid(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_grid(bad)
    g = load_grid(TINY)
    with pytest.raises(ValueError, match="not in grid"):
        g.select(observers=["ekf"])
    with pytest.raises(ValueError, match="backend"):
        run_ablation(TINY, tmp_path, backend="dask", progress=False)
    with pytest.raises(ValueError, match="jobs"):
        run_ablation(TINY, tmp_path, jobs=0, progress=False)


def test_cell_keys_are_stable_and_specific():
    cells = load_grid(TINY).cells()
    assert len({c.key for c in cells}) == len(cells)
    spec = cells[0].spec
    shuffled = json.loads(json.dumps(spec, sort_keys=True))
    assert cell_key(shuffled) == cells[0].key
    assert cell_key(dict(reversed(list(spec.items())))) == cells[0].key
    changed = copy.deepcopy(spec)
    changed["run"]["horizon"] = 2.0
    assert cell_key(changed) != cells[0].key
    # the key does not depend on the condition's label
    renamed = _tiny(conditions={"other-name": {}})
    assert load_grid(renamed).cells()[0].key == cells[0].key


# ------------------------------------------------------------------ metrics and streams
def test_estimation_metrics_on_constructed_errors():
    t = np.arange(11) * 0.1
    x = np.zeros((11, 3))
    xh = np.zeros((11, 3))
    xh[:, 2] = [5, 4, 3, 0.2, 0.6, 0.1, 0.1, 0.05, 0.0, 0.0, 0.0]
    m = estimation_metrics(t, x, xh, t_transient=0.5, tolerance=0.5)
    assert m["convergence_time"] == pytest.approx(0.5)  # 0.6 at t=0.4 is the last violation
    assert m["converged"] == 1.0
    assert m["peak_e3"] == pytest.approx(0.1)
    assert m["rms_e3"] == pytest.approx(np.sqrt((0.01 + 0.01 + 0.0025) / 6))
    assert m["residual"] == pytest.approx(0.025)  # median of (0.1, 0.1, 0.05, 0, 0, 0)
    assert m["rms_e1"] == 0.0
    xh[-1, 0] = 1.0
    m = estimation_metrics(t, x, xh, 0.5, 0.5)
    assert m["convergence_time"] is None and m["converged"] == 0.0
    with pytest.raises(ValueError, match="finite"):
        estimation_metrics(t, x, np.full((11, 3), np.nan), 0.5, 0.5)
    with pytest.raises(ValueError, match="shape"):
        estimation_metrics(t, x[:5], xh, 0.5, 0.5)


def test_measurement_channel_delay_and_noise():
    rng = [np.random.default_rng(0)]
    ch = MeasurementChannel("encoders", 0.0, 2, rng)
    enc = [np.array([[k, 2.0 * k, k]]) for k in range(6)]
    out = [ch.reset(enc[0], np.zeros((1, 3)))] + [ch(e, np.zeros((1, 3))) for e in enc[1:]]
    got = [float(o[0, 0]) for o in out]
    assert got == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0]  # k-sample delay, first sample repeated
    noisy = MeasurementChannel("y", 0.1, 0, [np.random.default_rng(1)])
    full = MeasurementChannel("encoders", 0.1, 0, [np.random.default_rng(1)])
    a = noisy.reset(enc[3], np.zeros((1, 3)))
    b = full.reset(enc[3], np.zeros((1, 3)))
    assert a.shape == (1, 1) and b.shape == (1, 3)
    assert a[0, 0] == b[0, 0] == pytest.approx(b[0, 1] - b[0, 2])  # y = theta_u - theta_l
    assert a[0, 0] != 3.0  # noisy
    state = np.array([[1.0, 2.0, 3.0]])
    oracle = MeasurementChannel("state", 0.1, 3, [np.random.default_rng(1)])
    np.testing.assert_array_equal(oracle.reset(enc[0], state), state)
    np.testing.assert_array_equal(oracle(enc[1], state), state)  # no delay, no noise


# ------------------------------------------------------------------ running
def test_run_writes_tidy_outputs(tiny_run):
    result, out = tiny_run
    for name in ("ablation.csv", "ablation_seeds.csv", "ablation.json", "ablation.md"):
        assert (out / name).is_file()
    for name in ("residual.png", "closed_loop.png", "traces.png"):
        assert (out / name).stat().st_size > 1000
    n_cells = len(TINY["observers"]) * len(TINY["conditions"])
    assert len(list((out / "cells").glob("*.json"))) == n_cells
    lines = (out / "ablation.csv").read_text().splitlines()
    assert len(lines) == 1 + 2 * n_cells  # header + one row per cell and loop
    data = json.loads((out / "ablation.json").read_text())
    assert len(data["rows"]) == 2 * n_cells
    assert data["meta"]["computed"] == n_cells
    # the oracle is exact under every condition; noise cells use both seeds
    for c in TINY["conditions"]:
        assert result.value("oracle", c, "open", "residual") == 0.0
        assert result.value("oracle", c, "closed", "residual") == 0.0
    rows = {(r["observer"], r["condition"], r["loop"]): r for r in result.rows()}
    assert rows[("spr", "noise", "open")]["n_seeds"] == 2
    assert rows[("spr", "nominal", "open")]["n_seeds"] == 1  # deterministic: first seed
    assert rows[("oracle", "noise", "open")]["n_seeds"] == 1
    assert 0.0 <= rows[("spr", "nominal", "closed")]["stuck_fraction"] <= 1.0
    # the delay hurts the SPR observer, noise changes it, mismatch too
    nominal = result.value("spr", "nominal", "open", "rms_e3")
    assert result.value("spr", "delay", "open", "rms_e3") != nominal
    assert "| nominal |" in result.markdown()


def test_resume_skips_finished_cells_and_recomputes_corrupt_ones(tiny_run, tmp_path):
    result, out = tiny_run
    before = (out / "ablation.csv").read_text()
    again = run_ablation(TINY, out, jobs=1, progress=False)
    assert again.computed == 0 and again.reused == len(result.cells)
    assert (out / "ablation.csv").read_text() == before
    # a corrupt cell file: warning, recomputed, same numbers
    victim = out / "cells" / result.cells[0][0].filename
    victim.write_text('{"schema": 1, "key": "trunc')
    with pytest.warns(RuntimeWarning, match="unusable result file"):
        third = run_ablation(TINY, out, jobs=1, progress=False)
    assert third.computed == 1
    assert (out / "ablation.csv").read_text() == before
    # a changed grid only recomputes the changed cells
    sub = run_ablation(
        _tiny(conditions={"nominal": {}, "delay3": {"delay": 3}}), out, jobs=1, progress=False
    )
    assert sub.computed == len(TINY["observers"]) and sub.reused == len(TINY["observers"])


def test_force_recomputes(tmp_path):
    g = _tiny(observers={"luenberger": {}}, conditions={"nominal": {}})
    run_ablation(g, tmp_path, jobs=1, progress=False, plots=False)
    again = run_ablation(g, tmp_path, jobs=1, progress=False, plots=False, force=True)
    assert again.computed == 1 and again.reused == 0


def test_process_pool_equals_serial(tiny_run, tmp_path):
    result, _ = tiny_run
    g = load_grid(TINY).select(observers=["spr", "numdiff"], conditions=["noise", "delay"])
    run_ablation(g, tmp_path, jobs=2, progress=False, plots=False)
    serial = {r["key"] + r["loop"]: r for r in result.rows()}
    pooled = json.loads((tmp_path / "ablation.json").read_text())["rows"]
    assert len(pooled) == 8
    for r in pooled:
        assert r == serial[r["key"] + r["loop"]]


def test_ray_backend_equals_local(tmp_path):
    if importlib.util.find_spec("ray") is None:
        pytest.skip("ray is not installed (optional extra rotor-gym[ray])")
    import ray

    g = load_grid(TINY).select(observers=["spr", "luenberger"], conditions=["nominal", "noise"])
    # the local reference right before the Ray run: Ray workers import the code afresh,
    # so both must see the same source files
    local = run_ablation(g, tmp_path / "local", jobs=1, progress=False, plots=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        res = run_ablation(g, tmp_path / "ray", backend="ray", progress=False, plots=False)
        assert ray.is_initialized()  # an initialised Ray is used, not shut down
    finally:
        ray.shutdown()
    assert res.computed == 4
    assert (tmp_path / "ray" / "ablation.csv").read_text() == (
        tmp_path / "local" / "ablation.csv"
    ).read_text()  # exactly equal, every metric
    assert res.rows() == local.rows()
    for (cell, a), (_, b) in zip(res.cells, local.cells, strict=True):  # per-seed records
        assert a["open_loop"] == b["open_loop"] and a["closed_loop"] == b["closed_loop"], cell


def test_missing_ray_gives_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ImportError, match=r"rotor-gym\[ray\]"):
        run_ablation(TINY, tmp_path, backend="ray", progress=False)


def test_command_line(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("ablation_cli", ROOT / "scripts" / "ablation.py")
    assert spec is not None and spec.loader is not None
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    grid = tmp_path / "g.json"
    grid.write_text(json.dumps(_tiny(observers={"oracle": {}}, conditions={"nominal": {}})))
    code = cli.main(["--grid", str(grid), "--out", str(tmp_path / "o"), "--no-progress"])
    assert code == 0
    assert "| nominal | 0 |" in capsys.readouterr().out
    assert cli.main(["--grid", "nope", "--out", str(tmp_path / "o")]) == 2
    assert "unknown grid" in capsys.readouterr().err
