"""The core install (``pip install <source tree>``, no extras) in a fresh virtual environment.

Builds the package from a copy of the source tree into a new venv with pip (packages come
from the registry pip is configured for), without torch, SB3, matplotlib, pygame or ray,
and checks from outside the repository that the env, the observer design and the non-RL
parts of ``agents`` work, that the extras' features fail with an ImportError naming the
extra, and that the wheel carries ``py.typed``, the LICENSE, the package data and the
``rotor-gym`` command.

Marked ``install`` (about a minute, needs the registry); ``.ci/run`` runs it after the
default suite: ``pytest -m install``.
"""

from __future__ import annotations

import shutil
import subprocess
import textwrap
import venv
from pathlib import Path

import pytest

pytestmark = pytest.mark.install

ROOT = Path(__file__).resolve().parents[2]
OPTIONAL = ("torch", "stable_baselines3", "tensorboard", "matplotlib", "pygame", "ray", "yaml")

CHECK = textwrap.dedent(
    """
    import importlib.util, json, sys
    from importlib import metadata, resources
    from pathlib import Path

    import numpy as np
    import gymnasium as gym

    missing = [m for m in sys.argv[1].split(",") if importlib.util.find_spec(m) is None]
    out = {"missing_optional": missing}

    import rotor_gym
    out["rotor_gym_file"] = rotor_gym.__file__
    env = gym.make("RotorFriction-v0")
    obs, info = env.reset(seed=0, options={"state": [0.0, 0.0, 0.0]})
    for _ in range(200):
        obs, reward, terminated, truncated, info = env.step(np.array([0.4], np.float32))
    out["x3_after_2s"] = float(info["state"][2])
    obs_env = gym.make("RotorFrictionObserved-v0")
    obs_env.reset(seed=0)
    out["observed_obs_shape"] = list(obs_env.step(np.array([0.4], np.float32))[0].shape)

    from observers import design_spr_observer, rotor_lure_system
    design = design_spr_observer(rotor_lure_system())
    out["decay_rate"] = float(design.decay_rate)

    import agents
    from agents import LQIController, evaluate
    res = evaluate(LQIController(), "default-v1", scenarios=["paper-w3.5"], record=False)
    out["lqi_stuck"] = float(res.results[0].metrics["stuck_fraction"])
    out["lqi_rms"] = float(res.results[0].metrics["tracking_rms"])

    errors = {}
    def expect_extra(name, fn):
        try:
            fn()
        except ImportError as exc:
            errors[name] = str(exc)
        else:
            errors[name] = None
    expect_extra("load_agent", lambda: agents.load_agent("ppo-observer-integral"))
    def render():
        env = gym.make("RotorFriction-v0", render_mode="rgb_array")
        env.reset(seed=0)
        env.render()
    expect_extra("render", render)
    expect_extra("plots", lambda: __import__("agents.plotting"))
    out["errors"] = errors

    dist = metadata.distribution("rotor-gym")
    files = {str(f) for f in dist.files or []}
    out["py_typed"] = sorted(f for f in files if f.endswith("py.typed"))
    out["license"] = any(f.endswith("LICENSE") for f in files)
    out["console_script"] = [e.value for e in dist.entry_points if e.name == "rotor-gym"]
    out["hyperparams"] = sorted(
        p.name for p in resources.files("agents").joinpath("hyperparams").iterdir()
        if p.name.endswith(".yml"))
    out["requires"] = dist.requires
    print(json.dumps(out))
    """
)


@pytest.fixture(scope="module")
def core_venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with ``pip install <copy of this tree>`` (no extras)."""
    base = tmp_path_factory.mktemp("core")
    src = base / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "build", "*.pyc")
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, src / name)
    for pkg in ("rotor_gym", "observers", "agents"):
        shutil.copytree(ROOT / pkg, src / pkg, ignore=ignore)
    env_dir = base / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    proc = subprocess.run(
        [str(py), "-m", "pip", "install", "-q", str(src)],
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return env_dir


def test_core_install_works_without_the_extras(core_venv: Path, tmp_path: Path) -> None:
    import json

    py = core_venv / "bin" / "python"
    proc = subprocess.run(
        [str(py), "-c", CHECK, ",".join(OPTIONAL)],
        cwd=tmp_path,  # outside the repository: the installed package is imported
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert sorted(out["missing_optional"]) == sorted(OPTIONAL)
    assert str(core_venv) in out["rotor_gym_file"]
    assert out["x3_after_2s"] >= 0.0
    assert out["observed_obs_shape"] == [3]
    assert out["decay_rate"] > 1.0  # docs/paper.md: certified rate 4.20 1/s
    assert out["lqi_stuck"] == 0.0 and out["lqi_rms"] < 1e-2
    errors = out["errors"]
    assert "rotor-gym[agents]" in errors["load_agent"]
    assert "rotor-gym[render]" in errors["render"]
    assert "rotor-gym[plots]" in errors["plots"]
    packages = sorted(Path(p).parts[0] for p in out["py_typed"])
    assert packages == ["agents", "observers", "rotor_gym"]
    assert out["license"]
    assert out["console_script"] == ["agents.cli:main"]
    assert "ppo.yml" in out["hyperparams"]
    core = [r for r in out["requires"] if "extra ==" not in r]
    assert not any(r.split(">")[0].split("<")[0].strip() in ("torch", "pygame") for r in core)


def test_core_install_command(core_venv: Path, tmp_path: Path) -> None:
    """``rotor-gym`` runs on the core install; a subcommand needing an extra names it."""
    exe = core_venv / "bin" / "rotor-gym"
    from agents.cli import COMMANDS

    for words in ([], ["bench"], *(name.split() for name in COMMANDS)):  # every --help
        proc = subprocess.run(
            [str(exe), *words, "--help"], cwd=tmp_path, capture_output=True, text=True,
            timeout=120,
        )  # fmt: skip
        assert proc.returncode == 0, (words, proc.stderr[-2000:])
    proc = subprocess.run(
        [str(exe), "bench", "env", "--quick"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "ratio RotorFriction-v0 / Pendulum-v1" in proc.stdout
    proc = subprocess.run(
        [str(exe), "demo", "--out", str(tmp_path / "demo")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2
    assert "pip install 'rotor-gym[" in proc.stderr
    assert "Traceback" not in proc.stderr
