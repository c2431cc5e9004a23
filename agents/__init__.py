"""Controllers, RL agents and the evaluation harness for stick-slip suppression.

* :func:`evaluate` runs any policy on a fixed, versioned scenario suite
  (:mod:`agents.scenarios`) and returns metrics, tables, JSON and plots.
* :mod:`agents.baselines`: the open loop (:class:`OpenLoopController`) and the LQI output
  feedback on the SPR observer estimate (:class:`LQIController`, :func:`design_lqi`).
* :mod:`agents.training`: Stable-Baselines3 training from ``agents/hyperparams/*.yml``
  (:func:`train`, :func:`load_agent`), crash-safe and resumable.
* :func:`agents.demo.run_demo`: the demo of the README's main command (``rotor-gym demo``).
* :mod:`agents.cli`: the ``rotor-gym`` command.

Names are imported on first use (PEP 562), so ``import agents`` and the non-RL parts (LQI,
:func:`evaluate`) work on the core install; the RL parts need the ``[agents]`` extra
(torch, stable-baselines3), and a missing one raises an ImportError naming the extra.

Dependency direction: ``agents -> observers -> rotor_gym``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from agents.artifacts import list_pretrained
    from agents.baselines import (
        LQIController,
        LQIDesign,
        OpenLoopController,
        SlipEquilibrium,
        design_lqi,
        linearize_slip,
        slip_equilibrium,
    )
    from agents.evaluation import EvaluationResult, ScenarioResult, compare_table, evaluate
    from agents.policies import Controller, ScenarioContext, as_policy
    from agents.scenarios import Scenario, Suite, list_suites, load_suite, make_suite
    from agents.training import Agent, load_agent, train
    from agents.vec_env import SB3VecEnv

#: Public name -> the submodule that defines it (imported on first attribute access).
_EXPORTS: dict[str, str] = {
    "LQIController": "agents.baselines",
    "LQIDesign": "agents.baselines",
    "OpenLoopController": "agents.baselines",
    "SlipEquilibrium": "agents.baselines",
    "design_lqi": "agents.baselines",
    "linearize_slip": "agents.baselines",
    "slip_equilibrium": "agents.baselines",
    "EvaluationResult": "agents.evaluation",
    "ScenarioResult": "agents.evaluation",
    "compare_table": "agents.evaluation",
    "evaluate": "agents.evaluation",
    "Controller": "agents.policies",
    "ScenarioContext": "agents.policies",
    "as_policy": "agents.policies",
    "Scenario": "agents.scenarios",
    "Suite": "agents.scenarios",
    "list_suites": "agents.scenarios",
    "load_suite": "agents.scenarios",
    "make_suite": "agents.scenarios",
    "Agent": "agents.training",
    "load_agent": "agents.training",
    "list_pretrained": "agents.artifacts",
    "train": "agents.training",
    "SB3VecEnv": "agents.vec_env",
}

# Every name of _EXPORTS (tests/project/test_packaging.py checks they agree).
__all__ = [
    "Agent",
    "Controller",
    "EvaluationResult",
    "LQIController",
    "LQIDesign",
    "OpenLoopController",
    "SB3VecEnv",
    "Scenario",
    "ScenarioContext",
    "ScenarioResult",
    "SlipEquilibrium",
    "Suite",
    "as_policy",
    "compare_table",
    "design_lqi",
    "evaluate",
    "linearize_slip",
    "list_pretrained",
    "list_suites",
    "load_agent",
    "load_suite",
    "make_suite",
    "slip_equilibrium",
    "train",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'agents' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
