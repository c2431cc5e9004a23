"""Packaging: extras and their error messages, the lazy ``agents`` namespace, LICENSE and
``py.typed`` (the fresh-venv check of the core install is tests/project/test_core_install.py)."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import tomllib

import agents
from rotor_gym.extras import EXTRAS, MissingExtraError, require, requires_extra

ROOT = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _name(requirement: str) -> str:
    """The distribution name of a requirement string (``"torch>=2.1,<2.15"`` -> torch)."""
    return re.split(r"[<>=!~;\[ ]", requirement, maxsplit=1)[0]


def _run(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=120,
    )


# ------------------------------------------------------------------ pyproject extras
def test_core_dependencies_are_env_model_observers_only() -> None:
    core = {_name(r) for r in PYPROJECT["project"]["dependencies"]}
    assert {"gymnasium", "numpy", "scipy", "cvxpy", "clarabel"} <= core
    heavy = {"torch", "stable-baselines3", "tensorboard", "matplotlib", "pygame", "ray"}
    assert not core & (heavy | {"tqdm", "rich", "pyyaml"})


def test_every_optional_module_is_in_its_extra() -> None:
    """EXTRAS (the error messages) agrees with pyproject's optional-dependencies."""
    extras = PYPROJECT["project"]["optional-dependencies"]
    dist_of = {"stable_baselines3": "stable-baselines3", "yaml": "pyyaml"}
    for module, extra in EXTRAS.items():
        names = [_name(r) for r in extras[extra]]
        assert dist_of.get(module, module) in names, (module, extra)
    assert extras["all"] == ["rotor-gym[agents,render,plots,ray,control]"]
    assert "rotor-gym[all]" in extras["dev"]
    torch = [r for r in extras["agents"] if r.startswith("torch")]
    assert torch == ["torch>=2.1,<2.15"]  # admits the pinned 2.13.0 of the README


def test_license_and_py_typed() -> None:
    assert PYPROJECT["project"]["license"] == {"text": "MIT"}
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    data = PYPROJECT["tool"]["setuptools"]["package-data"]
    for pkg in ("rotor_gym", "observers", "agents"):
        assert (ROOT / pkg / "py.typed").is_file()
        assert "py.typed" in data[pkg]


def test_console_script_entry_point() -> None:
    assert PYPROJECT["project"]["scripts"] == {"rotor-gym": "agents.cli:main"}


# ------------------------------------------------------------------ rotor_gym.extras
def test_requires_extra_names_the_extra() -> None:
    with pytest.raises(MissingExtraError) as exc, requires_extra("testing"):
        raise ModuleNotFoundError("No module named 'pygame'", name="pygame")
    assert exc.value.name == "pygame"
    assert exc.value.extra == "render"
    assert "testing needs 'pygame'" in str(exc.value)
    assert "pip install 'rotor-gym[render]'" in str(exc.value)
    assert isinstance(exc.value, ImportError)


def test_requires_extra_maps_submodules_to_their_package() -> None:
    with pytest.raises(MissingExtraError, match=r"rotor-gym\[agents\]"), requires_extra("x"):
        raise ModuleNotFoundError("No module named 'torch.nn'", name="torch.nn")


def test_requires_extra_passes_other_errors_through() -> None:
    with pytest.raises(ModuleNotFoundError) as exc, requires_extra("x"):
        raise ModuleNotFoundError("No module named 'nonexistent'", name="nonexistent")
    assert not isinstance(exc.value, MissingExtraError)
    with pytest.raises(ImportError, match="cannot import name") as exc2, requires_extra("x"):
        raise ImportError("cannot import name 'Foo' from 'torch'")
    assert not isinstance(exc2.value, MissingExtraError)
    with requires_extra("x"):  # nothing raised: nothing happens
        pass


def test_require_checks_without_importing() -> None:
    require("testing", "yaml")  # installed in the dev environment
    with pytest.raises(ValueError, match=r"modules \['numpy'\] are not optional"):
        require("testing", "numpy")


def test_require_reports_a_missing_module(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # find_spec -> None: "not installed"
    with pytest.raises(MissingExtraError, match=r"pip install 'rotor-gym\[ray\]'"):
        require("the Ray backend", "ray")


@pytest.mark.parametrize(
    ("hidden", "code", "extra"),
    [
        ("torch", "import agents.training", "agents"),
        ("stable_baselines3", "from agents import load_agent", "agents"),
        ("yaml", "import agents.training", "agents"),
        ("matplotlib", "import agents.plotting", "plots"),
        ("matplotlib", "from agents.demo import run_demo", "plots"),
        ("matplotlib", "from agents.ablation.plots import write_plots\nwrite_plots(None, None)",
         "plots"),
        ("tqdm", "from agents.ablation.runner import _progress\n_progress(1, True, 'cells')",
         "agents"),
        ("stable_baselines3", "from agents import SB3VecEnv", "agents"),
        (
            "pygame",
            "import gymnasium as gym, rotor_gym\n"
            "env = gym.make('RotorFriction-v0', render_mode='rgb_array')\n"
            "env.reset(seed=0); env.render()",
            "render",
        ),
        ("control", "from observers import LinearMap, LureSystem\n"
         "from observers.statespace import observer_statespace\n"
         "s = LureSystem([[0.0]], [[1.0]], [[1.0]], [[1.0]], [[1.0]], LinearMap())\n"
         "observer_statespace(s, [[1.0]], [[0.0]])", "control"),
        ("rich", "from agents import evaluate, OpenLoopController\n"
         "evaluate(OpenLoopController(), 'default-v1', scenarios=['paper-w3.5'],"
         " record=False).rich_table()", "agents"),
    ],
)  # fmt: skip
def test_missing_extra_message_in_a_process_without_it(hidden: str, code: str, extra: str) -> None:
    """With the module made unimportable, the feature fails naming the extra."""
    proc = _run(
        f"import sys\nsys.modules[{hidden!r}] = None\n"
        f"try:\n" + textwrap.indent(code, "    ") + "\n"
        "except ImportError as exc:\n    print('ERR', exc)\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("ERR "), proc.stdout
    assert f"pip install 'rotor-gym[{extra}]'" in proc.stdout


# ------------------------------------------------------------------ lazy agents
def test_agents_all_matches_the_lazy_table() -> None:
    assert sorted(agents.__all__) == sorted(agents._EXPORTS)
    for name in agents.__all__:
        assert getattr(agents, name) is not None
    assert set(agents.__all__) <= set(dir(agents))


def test_agents_unknown_attribute() -> None:
    with pytest.raises(AttributeError, match="module 'agents' has no attribute 'nope'"):
        _ = agents.nope  # type: ignore[attr-defined]


def test_import_agents_is_light() -> None:
    """``import agents`` and the non-RL parts load neither torch, SB3, matplotlib nor yaml."""
    proc = _run(
        """
        import sys
        import agents
        from agents import LQIController, OpenLoopController, evaluate, load_suite
        heavy = ["torch", "stable_baselines3", "matplotlib", "yaml", "pygame", "ray", "rich"]
        print(sorted(m for m in heavy if m in sys.modules))
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_which_package_was_imported() -> None:
    """docs/install.md's one-line check: the generic names resolve to this project's packages."""
    proc = _run(
        "import agents, observers, rotor_gym; "
        "print(agents.__file__, observers.__file__, rotor_gym.__file__)"
    )
    assert proc.returncode == 0, proc.stderr
    files = [Path(f) for f in proc.stdout.split()]
    assert [f.parent.name for f in files] == ["agents", "observers", "rotor_gym"]
    assert all(f.parent.parent == ROOT for f in files)
