"""The loop from a rig to a deployed controller, closed end to end on a simulated rig.

A "real" plant is the exact simulator with hidden parameters (Table I with the friction
fields of (13) scaled by factors the user does not see). :func:`sim_to_real`

1. records the identification staircase on it (:func:`rotor_gym.identify.staircase`,
   :func:`~rotor_gym.identify.record_experiment`: 2000-count encoders);
2. identifies the friction law from that record (:func:`~rotor_gym.identify.fit_params`);
3. builds the controllers and observers on the fitted model: the LQI's design, the SPR
   observer's LMI and the encoder observer are computed from ``nominal_params``;
4. evaluates them on the real plant (:func:`agents.evaluation.evaluate` with the plant's
   ``params`` overridden by the hidden ones) over the scenarios of ``default-v1`` that
   have no mismatch of their own (the paper's set-points, random starts, noise,
   quantization);
5. runs the same loop with the model of Table I, for comparison.

Trained agents are evaluated the same way: their observer and feed-forward are built on
the model given, their network is unchanged.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.baselines import builtin_policy
from rotor_gym import RotorParams
from rotor_gym.identify import (
    FRICTION_FIELDS,
    fit_params,
    friction_curve_error,
    record_experiment,
    staircase,
)

__all__ = ["SimToReal", "hidden_plant", "sim_to_real"]

#: The scenarios of default-v1 used: all but those with a plant mismatch of their own.
SUITE = "default-v1"


def hidden_plant(seed: int, spread: float = 0.2, base: RotorParams | None = None) -> RotorParams:
    """The "real" plant: ``base`` (Table I) with each friction field of (13) scaled by a
    factor ``U(1 - spread, 1 + spread)`` drawn from ``seed``.

    Raises
    ------
    ValueError
        Unless ``0 <= spread < 1``, or if the scaled set is not a valid parameter set.
    """
    if not 0.0 <= spread < 1.0:
        raise ValueError(f"spread must be in [0, 1), got {spread!r}")
    p = base if base is not None else RotorParams()
    rng = np.random.default_rng(seed)
    return p.replace(
        **{f: getattr(p, f) * (1.0 + rng.uniform(-spread, spread)) for f in FRICTION_FIELDS}
    )


@dataclass
class SimToReal:
    """What :func:`sim_to_real` found: the hidden, the fitted and the Table I parameters,
    the identification's figures, and one row per (policy, model) evaluated on the real
    plant (``rows``: dicts with ``policy``, ``model`` and the
    :attr:`~agents.evaluation.EvaluationResult.scores`)."""

    hidden: RotorParams
    fitted: RotorParams
    nominal: RotorParams
    curve_error_fitted: float
    curve_error_nominal: float
    fit_seconds: float
    identification: dict[str, Any]
    rows: list[dict[str, Any]] = field(default_factory=list)

    def parameter_table(self) -> str:
        """Markdown: each friction field in Table I, the hidden plant and the fit."""
        lines = [
            "| field | Table I | real plant | fitted | fit error [%] |",
            "|---|---:|---:|---:|---:|",
        ]
        for f in FRICTION_FIELDS:
            h, x, n = getattr(self.hidden, f), getattr(self.fitted, f), getattr(self.nominal, f)
            lines.append(f"| {f} | {n:.5g} | {h:.5g} | {x:.5g} | {100 * (x / h - 1):+.3f} |")
        return "\n".join(lines)

    def results_table(self) -> str:
        """Markdown: each policy on the real plant with the Table I and the fitted model."""
        lines = [
            "| policy | model | stick-slip free | stuck [%] mean / max | "
            "RMS error [rad/s] mean / max |",
            "|---|---|---:|---:|---:|",
        ]
        for r in self.rows:
            lines.append(
                f"| {r['policy']} | {r['model']} | {r['n_stick_slip_free']}/"
                f"{r['n_scenarios']} | {100 * r['stuck_fraction']:.1f} / "
                f"{100 * r['max_stuck_fraction']:.1f} | {r['tracking_rms']:.4g} / "
                f"{r['max_tracking_rms']:.4g} |"
            )
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly record."""
        return {
            "hidden": self.hidden.as_dict(),
            "fitted": self.fitted.as_dict(),
            "nominal": self.nominal.as_dict(),
            "curve_error_fitted": self.curve_error_fitted,
            "curve_error_nominal": self.curve_error_nominal,
            "fit_seconds": self.fit_seconds,
            "identification": self.identification,
            "rows": self.rows,
        }


def _scenarios() -> list[str]:
    from agents.scenarios import load_suite

    return [s.name for s in load_suite(SUITE).scenarios if not s.plant_scale]


def sim_to_real(
    hidden: RotorParams,
    *,
    policies: Sequence[str] = ("lqi", "lqi-encoders"),
    agents: Sequence[str] = (),
    scenarios: Sequence[str] | None = None,
    seed: int = 0,
    noise_std: float = 0.0,
    jobs: int = 1,
    progress: bool | None = False,
) -> SimToReal:
    """Identify ``hidden`` from a staircase record, then evaluate each built-in policy
    (:data:`agents.baselines.BUILTIN_POLICIES`) and each agent (names or paths for
    :func:`agents.artifacts.load_agent`) on the plant ``hidden`` with controllers and
    observers built on the fitted model and, for comparison, on Table I.

    ``scenarios`` restricts the evaluation to these scenarios of ``default-v1`` (default:
    every one without a mismatch of its own). ``seed`` and ``noise_std`` [rad] are the
    record's (encoder noise on each angle).

    Raises
    ------
    ValueError
        For an unknown policy, or a record the identification refuses.
    """
    from agents.evaluation import evaluate

    for p in policies:
        builtin_policy(p)  # an unknown name fails before the long parts
    available = _scenarios()
    unknown = sorted(set(scenarios or ()) - set(available))
    if unknown:
        raise ValueError(f"scenarios {unknown} are not among {available}")
    nominal = RotorParams()
    rec = record_experiment(staircase().u, hidden, noise_std=noise_std, seed=seed)
    t0 = time.perf_counter()
    fit = fit_params(rec.t, rec.u, rec.theta_u, rec.theta_l)
    fit_s = time.perf_counter() - t0
    out = SimToReal(
        hidden=hidden,
        fitted=fit.params,
        nominal=nominal,
        curve_error_fitted=fit.friction_error(hidden),
        curve_error_nominal=friction_curve_error(nominal, hidden),
        fit_seconds=fit_s,
        identification=fit.as_dict(),
    )
    entries: list[tuple[Any, str, dict[str, Any]]] = [builtin_policy(p) for p in policies]
    if agents:
        from agents.artifacts import load_agent

        for a in agents:
            agent = load_agent(a)
            entries.append((agent, agent.name, {}))
    names = available if scenarios is None else list(scenarios)
    for policy, label, kwargs in entries:
        for model_name, model in (("Table I", nominal), ("fitted", fit.params)):
            env_kwargs = {**kwargs.get("env_kwargs", {}), "params": hidden}
            res = evaluate(
                policy,
                SUITE,
                scenarios=names,
                nominal_params=model,
                env_kwargs=env_kwargs,
                observer_kwargs=kwargs.get("observer_kwargs"),
                n_jobs=jobs,
                record=False,
                name=label,
                progress=progress,
            )
            out.rows.append({"policy": label, "model": model_name, **res.scores})
    return out
