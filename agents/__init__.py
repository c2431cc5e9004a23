"""Controllers, RL agents and the evaluation harness for stick-slip suppression.

* :func:`evaluate` runs any policy on a fixed, versioned scenario suite
  (:mod:`agents.scenarios`) and returns metrics, tables, JSON and plots.
* :mod:`agents.baselines`: the open loop (:class:`OpenLoopController`) and the LQI output
  feedback on the SPR observer estimate (:class:`LQIController`, :func:`design_lqi`).
* :mod:`agents.training`: Stable-Baselines3 training from ``agents/hyperparams/*.yml``
  (:func:`train`, :func:`load_agent`), crash-safe and resumable.
* :func:`agents.story.run_story`: the whole story for the README's main command.

Dependency direction: ``agents -> observers -> rotor_gym``.
"""

from __future__ import annotations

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

__all__ = [
    "Agent",
    "Controller",
    "EvaluationResult",
    "LQIController",
    "LQIDesign",
    "OpenLoopController",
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
    "list_suites",
    "load_agent",
    "load_suite",
    "make_suite",
    "slip_equilibrium",
    "train",
]
