"""What a policy is to the harness: a callable, an SB3 model, or a :class:`Controller`.

Every policy maps one observation to one normalised action ``a`` in ``[-1, 1]`` (the env
applies ``u = u_max * a``). :func:`as_policy` adapts the three accepted kinds to one
interface, :class:`PolicyAdapter`, with ``reset(context)`` before each episode and
``act(obs)`` at each step.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from rotor_gym import RotorParams

__all__ = [
    "OBSERVATIONS",
    "Controller",
    "PolicyAdapter",
    "ScenarioContext",
    "as_policy",
]

#: Observations a model-based controller can ask for: the observer estimate ``x_hat``
#: (3,), the raw measurement ``y`` (1,), or the true ``state`` (3,, upper bound only).
OBSERVATIONS = ("x_hat", "y", "state")


@dataclass(frozen=True)
class ScenarioContext:
    """What a controller may know about the episode it is about to run.

    Attributes
    ----------
    name : str
        Scenario name.
    omega_ref : float
        Set-point of the lower-disc speed [rad/s].
    dt : float
        Control period [s].
    params : RotorParams
        *Nominal* parameters (the model the controller is designed on; the plant may
        differ in a mismatch scenario).
    """

    name: str
    omega_ref: float
    dt: float
    params: RotorParams


@runtime_checkable
class Controller(Protocol):
    """A model-based controller: stateful, re-initialised for each episode.

    ``observation`` names the signal it is given (one of :data:`OBSERVATIONS`). A
    controller that ignores it may say what it uses in an ``observes`` string attribute
    (e.g. ``"nothing"``), which the harness's tables show instead.
    """

    observation: str

    def reset(self, context: ScenarioContext) -> None:
        """Prepare for a new episode (design for ``context.omega_ref``, clear states)."""

    def __call__(self, obs: NDArray[np.float64]) -> NDArray[np.float32]:
        """Normalised action for the current observation."""


class PolicyAdapter:
    """Uniform view of a policy: ``reset(context)`` then ``act(obs)`` every step.

    Parameters
    ----------
    fn : callable
        ``obs -> action``.
    reset : callable or None
        Called with the :class:`ScenarioContext` before each episode.
    kind : str
        ``"callable"``, ``"sb3"`` or ``"controller"`` (for reports).
    name : str
        Display name.
    """

    def __init__(
        self,
        fn: Callable[[NDArray[np.float64]], Any],
        reset: Callable[[ScenarioContext], None] | None,
        kind: str,
        name: str,
    ) -> None:
        self._fn = fn
        self._reset = reset
        self.kind = kind
        self.name = name

    def reset(self, context: ScenarioContext) -> None:
        """Forward the episode context to the policy (no-op for plain callables)."""
        if self._reset is not None:
            self._reset(context)

    def act(self, obs: NDArray[np.float64]) -> Any:
        """Raw action of the policy (validated by the harness)."""
        return self._fn(obs)


def _is_sb3(policy: Any) -> bool:
    # an SB3 model exists only if SB3 was imported: do not import it (torch, seconds) to ask
    if "stable_baselines3" not in sys.modules:
        return False
    from stable_baselines3.common.base_class import BaseAlgorithm

    return isinstance(policy, BaseAlgorithm)


def as_policy(policy: Any, name: str | None = None) -> PolicyAdapter:
    """Adapt a policy to :class:`PolicyAdapter`.

    Parameters
    ----------
    policy : PolicyAdapter, Controller, stable_baselines3 model or callable
        A Stable-Baselines3 model (or an :class:`agents.Agent`) is queried through its
        numpy actor (:func:`agents.actors.numpy_actor`, checked against
        ``predict(obs, deterministic=True)`` when built) or, for other architectures,
        through ``predict`` itself; a :class:`Controller` gets ``reset(context)``; any
        other callable is ``obs -> a``.
    name : str, optional
        Display name (default: the class or function name).

    Raises
    ------
    ValueError
        If ``policy`` is none of the accepted kinds.
    """
    if isinstance(policy, PolicyAdapter):
        return policy
    if _is_sb3(policy):
        from agents.actors import numpy_actor

        fast = numpy_actor(policy)
        if fast is not None:
            return PolicyAdapter(fast, None, "sb3", name or type(policy).__name__)

        def predict(obs: NDArray[np.float64]) -> Any:
            action, _ = policy.predict(obs, deterministic=True)
            return action

        return PolicyAdapter(predict, None, "sb3", name or type(policy).__name__)
    actor = getattr(policy, "actor", None)
    if callable(policy) and callable(actor) and hasattr(policy, "model"):  # agents.Agent
        label = str(name or getattr(policy, "__name__", type(policy).__name__))
        return PolicyAdapter(actor(), None, "sb3", label)
    if isinstance(policy, Controller):
        return PolicyAdapter(policy, policy.reset, "controller", name or type(policy).__name__)
    if callable(policy):
        label = str(name or getattr(policy, "__name__", type(policy).__name__))
        return PolicyAdapter(policy, None, "callable", label)
    raise ValueError(
        "policy must be a callable obs -> action, a stable-baselines3 model or a Controller "
        f"(with reset(context) and __call__(obs)), got {type(policy).__name__}"
    )
