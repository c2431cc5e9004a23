"""The deterministic action of an SB3 model as a small numpy function.

Evaluation and parity checks query a policy one observation at a time, where
``model.predict`` spends ~0.3-0.5 ms in torch dispatch for a 64 x 64 MLP.
:func:`numpy_actor` reads the weights of the deterministic action path out of the model
once and evaluates it with float32 numpy matmuls (a few microseconds per call):

* PPO / A2C (``ActorCriticPolicy``, MLP extractor): ``a = clip(W_a phi(x) + b_a)`` to
  the action bounds, the Gaussian's mean as ``predict(..., deterministic=True)`` gives
  (with gSDE and ``squash_output``: ``unscale(tanh(W_a phi(x) + b_a))``);
* SAC (``SACPolicy``): ``a = unscale(tanh(mu(phi(x))))``;
* TD3 (``TD3Policy``): ``a = unscale(mu(x))``, ``mu`` ending in ``tanh``.

Every actor is checked against ``model.predict`` on sampled observations when it is
built; any other architecture, or a check that fails, gives ``None`` (callers then use
``predict``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["TOLERANCE", "numpy_actor"]

#: Largest difference from ``model.predict`` accepted when an actor is built, relative to
#: the half-width of the action bounds (float32 sums in another order differ by ~1e-7 for
#: trained weights; a wide net with large pre-activations reaches ~1e-5).
TOLERANCE = 1e-4

_Layer = tuple[NDArray[np.float32], NDArray[np.float32]]


def _activation(module: Any) -> Callable[[NDArray[np.float32]], NDArray[np.float32]] | None:
    name = type(module).__name__
    if name == "Tanh":
        return np.tanh
    if name == "ReLU":
        return lambda v: np.maximum(v, np.float32(0.0))
    return None


def _sequential(seq: Any) -> list[_Layer | Callable[..., Any]] | None:
    """The layers of a ``torch.nn.Sequential`` of ``Linear`` and supported activations."""
    out: list[_Layer | Callable[..., Any]] = []
    for module in seq:
        if type(module).__name__ == "Linear":
            out.append(_linear(module))
        else:
            act = _activation(module)
            if act is None:
                return None
            out.append(act)
    return out


def _linear(module: Any) -> _Layer:
    w = module.weight.detach().cpu().numpy().astype(np.float32).T.copy()
    b = module.bias.detach().cpu().numpy().astype(np.float32).copy()
    return w, b


def _run(layers: list[_Layer | Callable[..., Any]], v: NDArray[np.float32]) -> Any:
    for layer in layers:
        if isinstance(layer, tuple):
            v = v @ layer[0] + layer[1]
        else:
            v = layer(v)
    return v


def _flat_extractor(extractor: Any) -> bool:
    return type(extractor).__name__ == "FlattenExtractor"


def _build(model: Any) -> Callable[[NDArray[Any]], NDArray[np.float32]] | None:
    from gymnasium import spaces

    policy = model.policy
    space = model.action_space
    obs_space = model.observation_space
    if not isinstance(space, spaces.Box) or not isinstance(obs_space, spaces.Box):
        return None
    low = space.low.astype(np.float32)
    high = space.high.astype(np.float32)
    cls = type(policy).__name__
    if cls in ("ActorCriticPolicy", "MlpPolicy"):
        if not _flat_extractor(policy.pi_features_extractor):
            return None
        body = _sequential(policy.mlp_extractor.policy_net)
        if body is None:
            return None
        layers = [*body, _linear(policy.action_net)]
        if getattr(policy, "squash_output", False):  # gSDE's tanh bijector, then unscale
            layers.append(np.tanh)
            return _unscaled(layers, obs_space.shape[0], low, high)

        def ppo(obs: NDArray[Any]) -> NDArray[np.float32]:
            v = np.asarray(obs, dtype=np.float32).reshape(-1, obs_space.shape[0])
            return np.clip(_run(layers, v), low, high)

        return ppo
    if cls in ("SACPolicy", "TD3Policy"):
        actor = policy.actor
        if not _flat_extractor(actor.features_extractor) or getattr(actor, "use_sde", False):
            return None
        if cls == "SACPolicy":
            body = _sequential(actor.latent_pi)
            if body is None:
                return None
            layers = [*body, _linear(actor.mu), np.tanh]
        else:
            found = _sequential(actor.mu)
            if found is None:
                return None
            layers = found
        return _unscaled(layers, obs_space.shape[0], low, high)
    return None


def _unscaled(
    layers: list[_Layer | Callable[..., Any]],
    n_obs: int,
    low: NDArray[np.float32],
    high: NDArray[np.float32],
) -> Callable[[NDArray[Any]], NDArray[np.float32]]:
    """``obs -> unscale(a)``: a squashed output in ``[-1, 1]`` mapped to the bounds."""

    def squashed(obs: NDArray[Any]) -> NDArray[np.float32]:
        v = np.asarray(obs, dtype=np.float32).reshape(-1, n_obs)
        a = _run(layers, v)
        return low + np.float32(0.5) * (a + np.float32(1.0)) * (high - low)

    return squashed


def numpy_actor(model: Any) -> Callable[[NDArray[Any]], NDArray[np.float32]] | None:
    """``obs -> action`` of ``model.predict(obs, deterministic=True)`` in numpy, or ``None``.

    The function takes one observation (shape ``observation_space.shape``) or a batch
    (``(n, *shape)``) and returns the action(s) with the same leading shape as
    ``predict``. ``None`` when the architecture is not one of the module docstring's or
    the built actor differs from ``predict`` by more than :data:`TOLERANCE` (relative to
    the half-width of the action bounds) on 64
    observations sampled around the origin (scale 3).
    """
    try:
        fn = _build(model)
    except (AttributeError, TypeError, ValueError):
        return None
    if fn is None:
        return None
    shape = model.observation_space.shape
    probe = np.random.default_rng(0).normal(0.0, 3.0, size=(64, *shape)).astype(np.float32)
    expected, _ = model.predict(probe, deterministic=True)
    got = fn(probe)
    space = model.action_space
    atol = TOLERANCE * max(1.0, float(np.max(space.high - space.low)) / 2.0)
    if got.shape != np.shape(expected) or not np.allclose(got, expected, rtol=0, atol=atol):
        return None

    def actor(obs: NDArray[Any]) -> NDArray[np.float32]:
        arr = np.asarray(obs, dtype=np.float32)
        out = fn(arr)
        return out if arr.ndim > len(shape) else out[0]

    return actor
