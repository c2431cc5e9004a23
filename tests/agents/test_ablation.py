"""Tests of the ablation runner (agents.ablation, scripts/ablation.py)."""

from __future__ import annotations

import copy
import importlib.util
import json
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import hostile
import numpy as np
import pytest

import agents.ablation.grid as grid_module
from agents.ablation import (
    AblationGrid,
    MeasurementChannel,
    RayOptions,
    VersionMismatchError,
    cell_key,
    cell_versions,
    estimation_metrics,
    list_grids,
    load_grid,
    record_checksum,
    run_ablation,
    run_cell,
    validate_record,
)
from agents.ablation import versions as versions_module
from agents.io import MAX_JSON_BYTES, CorruptFileError

ROOT = Path(__file__).resolve().parents[2]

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
        "noise": {"encoder_noise_std": 0.001},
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
    assert set(g.observers) == {"spr", "luenberger", "numdiff", "ekf", "oracle", "encoder"}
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
        ({"conditions": {"c": {"encoder_noise_std": -0.1}}}, "encoder_noise_std must be >= 0"),
        ({"conditions": {"c": {"delay": 1.5}}}, "delay must be an integer"),
        ({"conditions": {"c": {"delay": 500}}}, "not shorter than the run"),
        ({"conditions": {"c": {"plant_scale": {"mass": 1.1}}}}, "not a scalable RotorParams"),
        ({"conditions": {"c": {"plant_scale": {"Jl": -1.0}}}}, "Jl must be > 0"),
        ({"conditions": {"c": {"x0_hat": [1.0, 2.0]}}}, "list of 3 numbers"),
        ({"run__seeds": []}, "non-empty list"),
        ({"run__seeds": [0, 0]}, "duplicates"),
        ({"run__t_transient": 2.0}, "must be < horizon"),
        ({"run__open_loop": {"u": 7.0}}, "hardware limit"),
        ({"run__closed_loop": {"omega_ref": 0.0}}, "non-zero"),
        ({"run__dt": "fast"}, "run.dt must be a real number"),
        ({"run__dt": "0.01"}, "run.dt must be a real number"),
        ({"run__open_loop": {"u": True}}, "open_loop.u must be a real number, not a bool"),
        ({"conditions": {"c": {"delay": True}}}, "delay must be an integer"),
        ({"conditions": {"c": {"quantization": [0.1]}}}, "quantization must be a real number"),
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


@pytest.mark.slow  # starting Ray takes 10-20 s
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
        res = run_ablation(
            g, tmp_path / "ray", backend="ray", jobs=1, progress=False, plots=False,
            ray_options={"num_cpus": 1, "max_retries": 1,
                         "runtime_env": {"env_vars": {"ROTOR_GYM_ABLATION_TEST": "1"}}},
        )  # fmt: skip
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


def test_command_line_ray_options_are_checked(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("ablation_cli", ROOT / "scripts" / "ablation.py")
    assert spec is not None and spec.loader is not None
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    out = str(tmp_path / "o")
    assert cli.main(["--out", out, "--ray-max-retries", "2"]) == 2
    assert "need --backend ray" in capsys.readouterr().err
    assert cli.main(["--out", out, "--backend", "ray", "--ray-runtime-env", "{nope"]) == 2
    assert "--ray-runtime-env must be a JSON object" in capsys.readouterr().err
    assert cli.main(["--out", out, "--backend", "ray", "--ray-resources", "[1]"]) == 2
    assert "--ray-resources must be a JSON object" in capsys.readouterr().err


# ------------------------------------------------------------------ condition names
def test_old_noise_std_condition_name_is_read_with_a_warning():
    with pytest.warns(DeprecationWarning, match="encoder_noise_std"):
        old = load_grid(_tiny(conditions={"noise": {"noise_std": 0.001}}))
    new = load_grid(_tiny(conditions={"noise": {"encoder_noise_std": 0.001}}))
    assert old == new
    assert [c.key for c in old.cells()] == [c.key for c in new.cells()]


# ------------------------------------------------------------------ the cell cache
#: One cheap deterministic cell (a single seed), for the damage tests.
ONE = _tiny(observers={"luenberger": {}}, conditions={"nominal": {}})


@pytest.fixture(scope="module")
def one_cell_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("one-cell")
    result = run_ablation(ONE, out, jobs=1, progress=False, plots=False)
    return result, out


def _damage_open_loop_int(rec: dict[str, Any]) -> None:
    rec["open_loop"] = 5


def _damage_aggregate_string(rec: dict[str, Any]) -> None:
    rec["open_loop"]["aggregate"] = "0.811"


def _damage_missing_closed_loop(rec: dict[str, Any]) -> None:
    del rec["closed_loop"]


def _damage_edited_plausible_value(rec: dict[str, Any]) -> None:
    # an edit that keeps the record self-consistent: only the checksum tells
    rec["open_loop"]["seeds"][0]["residual"] = 12345.678
    rec["open_loop"]["aggregate"]["residual"] = 12345.678


def _damage_edited_aggregate(rec: dict[str, Any]) -> None:
    rec["closed_loop"]["aggregate"]["tracking_rms"] = 0.001


def _damage_negative_rms(rec: dict[str, Any]) -> None:
    rec["open_loop"]["seeds"][0]["rms_e1"] = -1.0


def _damage_fraction_out_of_range(rec: dict[str, Any]) -> None:
    rec["closed_loop"]["seeds"][0]["stuck_fraction"] = 1.5


def _damage_extra_key(rec: dict[str, Any]) -> None:
    rec["open_loop"]["aggregate"]["bonus"] = 1.0


def _damage_wrong_seed(rec: dict[str, Any]) -> None:
    rec["open_loop"]["seeds"][0]["seed"] = 7


def _damage_short_trace(rec: dict[str, Any]) -> None:
    rec["open_loop"]["trace"]["error_norm"].pop()


def _damage_old_schema(rec: dict[str, Any]) -> None:
    rec["schema"] = 1


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        (_damage_open_loop_int, "open_loop: must be an object"),
        (_damage_aggregate_string, "aggregate: must be an object"),
        (_damage_missing_closed_loop, r"wrong keys \(missing \['closed_loop'\]"),
        (_damage_edited_plausible_value, "checksum mismatch"),
        (_damage_edited_aggregate, "differs from the aggregate of the seed records"),
        (_damage_negative_rms, "rms_e1: -1.0 is not finite and within"),
        (_damage_fraction_out_of_range, "stuck_fraction: 1.5 is not finite"),
        (_damage_extra_key, r"unexpected \['bonus'\]"),
        (_damage_wrong_seed, "seed: must be 0"),
        (_damage_short_trace, "error_norm: must be a list of"),
        (_damage_old_schema, "schema 1, expected"),
    ],
)
def test_damaged_cell_is_recomputed_with_a_warning_naming_the_file(
    one_cell_run, tmp_path, damage, reason
):
    result, src = one_cell_run
    out = tmp_path / "run"
    shutil.copytree(src, out)
    victim = out / "cells" / result.cells[0][0].filename
    rec = json.loads(victim.read_text())
    damage(rec)
    victim.write_text(json.dumps(rec))
    with pytest.warns(RuntimeWarning, match=rf"unusable result file {victim}.*{reason}"):
        again = run_ablation(ONE, out, jobs=1, progress=False, plots=False)
    assert again.computed == 1 and again.reused == 0
    assert (out / "ablation.csv").read_text() == (src / "ablation.csv").read_text()
    assert "12345.678" not in (out / "ablation.csv").read_text()
    # the recomputed file is intact again: the next run reuses it
    assert run_ablation(ONE, out, jobs=1, progress=False, plots=False).reused == 1


def _deep_value(rec: dict[str, Any]) -> str:
    rec["open_loop"]["trace"]["t"] = json.loads(hostile.deep_json(150))
    return json.dumps(rec)


def _padded(rec: dict[str, Any]) -> str:
    return json.dumps(rec) + " " * (MAX_JSON_BYTES + 2**20)


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        (lambda rec: hostile.deep_json(100_000), "nests JSON arrays/objects more than 100 deep"),
        (_deep_value, "nests JSON arrays/objects more than 100 deep"),
        (_padded, r"more than the 83\d{5} bytes"),
    ],
    ids=["nested 10^5 deep", "a value nested 150 deep", "over 8 MiB"],
)
def test_hostile_cell_file_is_recomputed(one_cell_run, tmp_path, damage, reason):
    result, src = one_cell_run
    out = tmp_path / "run"
    shutil.copytree(src, out)
    victim = out / "cells" / result.cells[0][0].filename
    victim.write_text(damage(json.loads(victim.read_text())))
    with pytest.warns(RuntimeWarning, match=rf"unusable result file {victim}.*{reason}"):
        again = run_ablation(ONE, out, jobs=1, progress=False, plots=False)
    assert again.computed == 1 and again.reused == 0
    assert (out / "ablation.csv").read_text() == (src / "ablation.csv").read_text()


def test_non_finite_value_in_a_cell_file_is_rejected(one_cell_run, tmp_path):
    result, _ = one_cell_run
    cell, rec = result.cells[0]
    text = json.dumps(rec).replace(json.dumps(rec["open_loop"]["seeds"][0]["rms_e2"]), "NaN", 1)
    path = tmp_path / "cell.json"
    path.write_text(text)
    with pytest.raises(CorruptFileError, match="rms_e2: nan is not finite"):
        validate_record(json.loads(text), cell, str(path))


def test_intact_record_validates_and_checksum_covers_every_value(one_cell_run):
    result, _ = one_cell_run
    cell, rec = result.cells[0]
    assert validate_record(rec, cell) == rec
    assert rec["checksum"] == record_checksum(rec)
    edited = copy.deepcopy(rec)
    edited["wall_time"] += 1.0
    assert record_checksum(edited) != rec["checksum"]


def test_cells_are_keyed_by_code_and_physics_version(one_cell_run, tmp_path, monkeypatch):
    result, src = one_cell_run
    out = tmp_path / "run"
    shutil.copytree(src, out)
    spec = result.cells[0][0].spec
    assert spec["versions"] == cell_versions()
    assert spec["versions"]["physics"]["nominal"]["Tsl"] == 0.1642
    # a physics change (here: another nominal model) gives new keys: nothing is reused
    changed = copy.deepcopy(cell_versions())
    changed["physics"]["nominal"]["Tsl"] = 0.2
    monkeypatch.setattr(grid_module, "cell_versions", lambda: changed)
    cells = load_grid(ONE).cells()
    assert cells[0].key != result.cells[0][0].key
    # and a worker running other code refuses the cell instead of computing stale numbers
    with pytest.raises(VersionMismatchError, match="install the same rotor-gym"):
        run_cell(cells[0].spec)
    code = copy.deepcopy(cell_versions())
    code["code"] = "0" * 16
    monkeypatch.setattr(grid_module, "cell_versions", lambda: code)
    with pytest.raises(VersionMismatchError):
        run_ablation(ONE, out, jobs=1, progress=False, plots=False)


@pytest.mark.slow  # a fresh interpreter imports everything
def test_code_fingerprint_covers_every_module_a_cell_imports(tmp_path):
    grid = tmp_path / "g.json"
    grid.write_text(json.dumps(_tiny(run__horizon=0.2, run__t_transient=0.1)))
    script = (
        "import json, sys\n"
        "from agents.ablation import load_grid, run_cell\n"
        f"run_cell(load_grid({str(grid)!r}).cells()[0].spec)\n"
        "print(json.dumps(sorted(m for m in sys.modules\n"
        "                        if m.split('.')[0] in ('agents', 'observers', 'rotor_gym'))))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, cwd=ROOT
    )
    imported = json.loads(res.stdout.strip().splitlines()[-1])
    assert "agents.baselines" in imported and "rotor_gym.envs.vector" in imported
    covered = {name for name, _ in versions_module.cell_source_files()}
    for module in imported:
        path = "/".join(module.split("."))
        assert f"{path}.py" in covered or f"{path}/__init__.py" in covered, module


# ------------------------------------------------------------------ Ray options and cluster
def test_ray_options_are_validated():
    for kwargs, match in [
        ({"num_cpus": -1}, "ray num_cpus must be >= 0"),
        ({"memory": 0}, "ray memory must be a positive integer"),
        ({"resources": {"rotor": 0}}, r"ray resources\['rotor'\] must be > 0"),
        ({"max_retries": -1}, "ray max_retries must be an integer >= 0"),
        ({"runtime_env": "pip"}, "ray runtime_env must be a mapping"),
        ({"connect_timeout": 0}, "ray connect_timeout must be > 0"),
        ({"address": ""}, "ray address must be a non-empty string"),
    ]:
        with pytest.raises(ValueError, match=match):
            RayOptions(**kwargs)
    opts = RayOptions(
        num_cpus=2, memory=10**9, resources={"rotor": 1}, max_retries=1,
        runtime_env={"env_vars": {"A": "1"}},
    )  # fmt: skip
    assert opts.task_options() == {
        "num_cpus": 2,
        "num_gpus": 0.0,
        "max_retries": 1,
        "retry_exceptions": False,
        "memory": 10**9,
        "resources": {"rotor": 1},
        "runtime_env": {"env_vars": {"A": "1"}},
    }


class _FakeRay:
    """Just enough of the ray API to watch what the backend submits."""

    def __init__(self) -> None:
        self.initialised = False
        self.init_kwargs: dict[str, Any] = {}
        self.options: dict[str, Any] = {}
        self.in_flight = 0
        self.max_in_flight = 0
        self.results: dict[int, Any] = {}

    def is_initialized(self) -> bool:
        return self.initialised

    def init(self, **kwargs: Any) -> None:
        self.initialised = True
        self.init_kwargs = kwargs

    def shutdown(self) -> None:
        self.initialised = False

    def cluster_resources(self) -> dict[str, float]:
        return {"CPU": 64.0}

    def remote(self, fn: Any) -> Any:
        fake = self

        class Remote:
            def options(self, **opts: Any) -> Any:
                fake.options = opts
                return self

            def remote(self, spec: Any) -> int:
                fake.in_flight += 1
                fake.max_in_flight = max(fake.max_in_flight, fake.in_flight)
                ref = len(fake.results)
                fake.results[ref] = fn(spec)
                return ref

        return Remote()

    def wait(self, refs: list[int], num_returns: int) -> tuple[list[int], list[int]]:
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref: int) -> Any:
        self.in_flight -= 1
        return self.results[ref]


def test_jobs_caps_tasks_in_flight_on_a_cluster(monkeypatch, tmp_path):
    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    try:
        address = f"127.0.0.1:{server.getsockname()[1]}"
        g = _tiny(run__horizon=0.2, run__t_transient=0.1, observers={"oracle": {}, "numdiff": {}})
        res = run_ablation(
            g, tmp_path, backend="ray", ray_address=address, jobs=2, progress=False,
            plots=False, ray_options={"max_retries": 1, "runtime_env": {"pip": ["rotor-gym"]}},
        )  # fmt: skip
    finally:
        server.close()
    assert res.computed == 8 and res.jobs == 2
    assert fake.init_kwargs["address"] == address
    assert fake.max_in_flight == 2
    assert fake.options["max_retries"] == 1
    # connected here: the runtime_env is the job's, so it may name a local working_dir
    assert fake.init_kwargs["runtime_env"] == {"pip": ["rotor-gym"]}
    assert "runtime_env" not in fake.options
    assert not fake.initialised  # connected here, so shut down here
    # without --jobs, a cluster gets every cell at once
    fake2 = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake2)
    fake2.initialised = True  # an initialised Ray is used as it is
    opts = {"address": "auto", "runtime_env": {"env_vars": {"A": "1"}}}
    res = run_ablation(
        g, tmp_path / "b", backend="ray", progress=False, plots=False, ray_options=opts
    )
    assert res.jobs is None and fake2.max_in_flight == 8 and fake2.initialised
    assert fake2.options["runtime_env"] == {"env_vars": {"A": "1"}}  # per task then


def test_unreachable_ray_address_fails_fast_with_a_clear_error(tmp_path):
    pytest.importorskip("ray")
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # nothing listens there now
    start = time.perf_counter()
    with pytest.raises(
        ConnectionError, match=rf"cannot reach the Ray cluster at '127.0.0.1:{port}'"
    ):
        run_ablation(ONE, tmp_path, backend="ray", ray_address=f"127.0.0.1:{port}",
                     progress=False, plots=False)  # fmt: skip
    assert time.perf_counter() - start < 30.0
    with pytest.raises(ValueError, match="must be 'auto', 'host:port'"):
        run_ablation(ONE, tmp_path, backend="ray", ray_address="no-port", progress=False)


@pytest.mark.slow  # waits for the 2 s connect timeout in a fresh interpreter
def test_ray_address_that_is_not_a_ray_head_times_out(tmp_path):
    pytest.importorskip("ray")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held: list[socket.socket] = []

    def accept() -> None:  # accepts and never answers, like a wrong service
        while True:
            try:
                held.append(server.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    grid = tmp_path / "g.json"
    grid.write_text(json.dumps(ONE))
    script = (
        "from agents.ablation import run_ablation\n"
        f"run_ablation({str(grid)!r}, {str(tmp_path / 'o')!r}, backend='ray', "
        f"ray_address='127.0.0.1:{server.getsockname()[1]}', progress=False, "
        "ray_options={'connect_timeout': 2.0})\n"
    )
    start = time.perf_counter()
    try:  # in a child process: the abandoned ray.init must not touch this one
        res = subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=60
        )
    finally:
        server.close()
        for s in held:
            s.close()
    assert time.perf_counter() - start < 30.0
    assert res.returncode != 0
    assert "ConnectionError" in res.stderr and "did not finish within 2 s" in res.stderr
