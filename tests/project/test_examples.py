"""Every script of examples/ runs, as a user runs it, with a small budget.

Each ``examples/*.py`` is found automatically and run as a subprocess from a scratch
folder. :data:`CHECKS` gives an example its arguments (a small budget) and what its
output must show; an example without an entry runs with its defaults and must exit 0
and print something.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


def _numbers(pattern: str, text: str) -> list[float]:
    match = re.search(pattern, text)
    assert match, (pattern, text[-2000:])
    return [float(g) for g in match.groups()]


def _observer(out: str, folder: Path) -> None:
    assert "SPR certificate verified" in out
    initial, final = _numbers(r"initial error (\S+), final error (\S+)", out)
    assert final < 1e-2 * initial  # the estimate converged from the wrong start
    (late,) = _numbers(r"max error over the second half (\S+)", out)
    assert late < 1e-2 * initial


def _plots(out: str, folder: Path) -> None:
    for name in ("overview.png", "scenario.png"):
        path = folder / "out" / name
        assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert "| LQI on x_hat | x_hat |" in out  # the comparison table
    assert (folder / "out" / "run" / "final" / "model.zip").is_file()


def _ppo(out: str, folder: Path) -> None:
    returns = [float(r) for r in re.findall(r"mean episode return (\S+)", out)]
    assert len(returns) == 2 and all(math.isfinite(r) for r in returns), out
    (stuck,) = _numbers(r"rest policy (\S+)$", out.strip())
    assert math.isfinite(stuck)


def _identify(stdout: str, folder: Path) -> None:
    """The fitted curve within 3 % of Tsl and the period within 2 % (the stated accuracy)."""
    curve = re.search(r"on \[0.01, 10\] rad/s: ([0-9.]+) % of Tsl", stdout)
    period = re.search(r"fitted ([0-9.]+) s, true ([0-9.]+) s", stdout)
    assert curve is not None and float(curve.group(1)) < 3.0, stdout
    assert period is not None, stdout
    fit, true = float(period.group(1)), float(period.group(2))
    assert abs(fit - true) <= 0.02 * true
    assert (folder / "out" / "staircase.csv").is_file()


def _short_suite(folder: Path) -> None:
    """A suite of two 2 s scenarios (the default smoke-v1 runs 20 s episodes)."""
    suite = {"name": "short", "defaults": {"horizon": 2.0, "t_transient": 1.0},
             "scenarios": [{"name": "rest-w2.5", "omega_ref": 2.5},
                           {"name": "rest-w5.0", "omega_ref": 5.0}]}  # fmt: skip
    (folder / "short.json").write_text(json.dumps(suite))


#: example -> (arguments: a small budget, check(stdout, scratch folder), preparation of
#: the scratch folder or None).
CHECKS: dict[str, tuple[list[str], Callable[[str, Path], None], Callable[[Path], None] | None]] = {
    "custom_observer.py": ([], _observer, None),
    # one PPO rollout (2048 steps), scored on two short scenarios
    "train_evaluate_plot.py": (
        ["--steps", "2048", "--out", "out", "--suite", "short.json"],
        _plots,
        _short_suite,
    ),
    "identify_from_csv.py": (["out"], _identify, None),
    # 2 iterations of 2 sub-envs, 1 s episodes (the default budget runs 10 s episodes)
    "cleanrl_ppo.py": (["--steps", "400", "--num-envs", "2", "--horizon", "1"], _ppo, None),
}

_NEEDS = {"cleanrl_ppo.py": ["torch"], "train_evaluate_plot.py": ["torch", "matplotlib"]}


def _run(path: Path, args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    pythonpath = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    return subprocess.run(
        [sys.executable, str(path), *args],
        capture_output=True, text=True, timeout=300, cwd=cwd,
        env={**os.environ, "PYTHONPATH": pythonpath, "MPLBACKEND": "Agg"},
    )  # fmt: skip


def test_there_are_examples_and_a_readme_line_for_each() -> None:
    assert {p.name for p in EXAMPLES} >= set(CHECKS)
    readme = (ROOT / "examples" / "README.md").read_text(encoding="utf-8")
    for path in EXAMPLES:
        assert f"`{path.name}`" in readme, path.name


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(path: Path, tmp_path: Path) -> None:
    for module in _NEEDS.get(path.name, []):
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"needs {module}")
    args, check, prepare = CHECKS.get(path.name, ([], None, None))  # type: ignore[assignment]
    if prepare is not None:
        prepare(tmp_path)
    proc = _run(path, args, tmp_path)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert proc.stdout.strip(), "an example prints what it did"
    if check is not None:
        check(proc.stdout, tmp_path)


def test_cleanrl_train_is_importable_and_returns_the_rest_policy_baseline() -> None:
    """``train`` is a plain function: per-iteration returns and the stuck policy's return."""
    pytest.importorskip("torch")
    spec = importlib.util.spec_from_file_location(
        "cleanrl_ppo", ROOT / "examples" / "cleanrl_ppo.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.train(total_steps=1, seed=3, num_envs=2, env_kwargs={"horizon": 0.5},
                       verbose=False)  # fmt: skip
    assert out["episode_steps"] == 50
    assert out["steps"] == 2 * (50 + 1)  # one iteration: an episode and the reset step
    assert len(out["iteration_returns"]) == 1 and math.isfinite(out["iteration_returns"][0])
    assert math.isfinite(out["stuck_return"])


@pytest.mark.slow
def test_cleanrl_ppo_on_the_registered_defaults_rises_clearly_above_the_stuck_policy() -> None:
    """A plain-torch PPO loop over ``gym.make_vec`` with the registered defaults: its
    returns rise well above the stuck policy's (``u = 0``) within a small budget."""
    pytest.importorskip("torch")
    spec = importlib.util.spec_from_file_location(
        "cleanrl_ppo", ROOT / "examples" / "cleanrl_ppo.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.train(total_steps=40_000, seed=0, num_envs=8, verbose=False)
    returns = out["iteration_returns"]
    assert len(returns) == 5 and all(math.isfinite(r) for r in returns)
    stuck = out["stuck_return"]
    assert stuck < -300.0  # the disc at rest, far from every set-point
    # measured 2026-12-21: -329, -322, -315, -300, -236 against the stuck -488
    assert returns[-1] > returns[0] + 25.0
    assert returns[-1] > stuck + 150.0
