"""``RotorFriction-v0`` as a native Gymnasium vector environment (N rotors stepped together).

``gym.make_vec("RotorFriction-v0", num_envs=N, vectorization_mode="vector_entry_point")``
creates :class:`RotorFrictionVectorEnv`: N independent copies of
:class:`rotor_gym.envs.rotor_friction.RotorFrictionEnv` simulated together by
:class:`rotor_gym.batched.BatchedRotorStepper`, the single env's stepper for N rotors in
one compiled call. Sub-env ``i`` behaves like a single env (the same numbers, the same
random streams), see ``docs/vector.md``.

A shell over the task core :mod:`rotor_gym.task` (start state, measurement, reward,
argument checks, shared with the single env) and the steppers: this module owns
the batched spaces, the per-sub-env random streams, autoreset and rendering.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from rotor_gym.batched import BatchedRotorStepper
from rotor_gym.disturbance import DisturbanceProcess
from rotor_gym.envs.accessors import TaskAccessors
from rotor_gym.envs.episode_spec import EpisodeSpec
from rotor_gym.params import RotorParams
from rotor_gym.task import (
    RotorTask,
    action_values,
    check_option_keys,
    initial_state,
    make_task,
    observation,
    reset_options,
    reward,
)

__all__ = ["RotorFrictionVectorEnv"]

F64 = NDArray[np.float64]
_EXECUTORS = {"auto": None, "compiled": True, "python": False}  # stepper= -> jit
_NOISE_BUDGET = 1 << 22  # doubles in the pre-drawn noise blocks of all sub-envs (32 MiB)
_PARAM_FIELDS = tuple(RotorParams().as_dict())


def _check_plant_params(
    plant_params: Any, n: int, task: RotorTask
) -> tuple[RotorParams, ...] | None:
    """``plant_params`` as a tuple of ``n`` parameter sets, each valid with the task's
    other arguments (``None`` stays ``None``).

    Raises
    ------
    ValueError
        Naming ``plant_params`` or ``plant_params[i]``.
    """
    if plant_params is None:
        return None
    if isinstance(plant_params, (str, bytes, RotorParams)) or not isinstance(
        plant_params, Sequence
    ):
        raise ValueError(
            f"plant_params must be a sequence of num_envs={n} RotorParams (one per sub-env), "
            f"got {type(plant_params).__name__}"
        )
    if len(plant_params) != n:
        raise ValueError(
            f"plant_params must hold one RotorParams per sub-env ({n}), got {len(plant_params)}"
        )
    checked: set[RotorParams] = set()
    for i, p in enumerate(plant_params):
        if not isinstance(p, RotorParams):
            raise ValueError(f"plant_params[{i}] must be a RotorParams, got {type(p).__name__}")
        if p not in checked:
            try:
                task.replace(params=p)  # its sub-steps, param_ranges box, disturbance bound
            except ValueError as exc:
                raise ValueError(f"plant_params[{i}]: {exc}") from None
            checked.add(p)
    return tuple(plant_params)


class RotorFrictionVectorEnv(
    EpisodeSpec, TaskAccessors, VectorEnv[F64, NDArray[np.float32], NDArray[Any]]
):
    """N rotors with set-valued Stribeck friction, stepped together (Gymnasium ``VectorEnv``).

    Each sub-environment is the task of ``RotorFriction-v0`` (see
    :class:`~rotor_gym.envs.rotor_friction.RotorFrictionEnv`): exact nonsmooth physics
    (stick is exact, ``x3 == 0.0`` while ``|k_theta x1| <= Tsl``), observation
    ``y = x1`` (optionally noisy, encoder-quantized, with the encoder angles), reward
    ``exp(-0.5 ((x3 - omega_ref)/reward_width)^2) - effort_weight a^2``, no termination,
    truncation after ``horizon`` seconds.

    Parameters
    ----------
    num_envs : int, optional
        Number of sub-environments N (>= 1).
    task : RotorTask or None, optional
        The task of every sub-env; or its arguments as keywords (``params``, ``dt``,
        ``omega_ref``, ``horizon``, ``noise_std``, ``quantization``, ``reward_width``,
        ``effort_weight``, ``max_step``, ``observe_encoders``), as for
        ``RotorFrictionEnv``.
    integrator : str, optional
        Only ``"event"`` (the exact event-driven RK4 stepper) is supported.
    render_mode : str or None, optional
        ``None`` or ``"rgb_array"``: :meth:`render` returns a tuple of ``num_envs``
        frames, one per sub-env (Gymnasium's ``VectorEnv.render`` convention).
    autoreset_mode : AutoresetMode or str, optional
        ``NEXT_STEP`` (default, as Gymnasium's vector envs), ``SAME_STEP`` or ``DISABLED``.
    max_episode_steps : int or None, optional
        Optional extra step limit (``make_vec`` passes one when the spec has it); the
        episode is truncated at ``min(round(horizon/dt), max_episode_steps)`` steps.
    stepper : str, optional
        Executor of the stepper (:mod:`rotor_gym.plant_kernel`): ``"auto"`` (default) the
        compiled one when numba is available (and ``ROTOR_GYM_JIT`` is not 0), else plain
        Python; ``"compiled"`` or ``"python"`` to choose (the same numbers; ``"compiled"``
        raises ``RuntimeError`` without numba).
    plant_params : sequence of RotorParams, optional
        One parameter set per sub-env: sub-env ``i`` simulates ``plant_params[i]`` (with
        ``param_ranges``: draws its factors around it), i.e. it is ``RotorFrictionEnv``
        made with ``params=plant_params[i]``. ``params`` (the task's) stays the nominal
        model that :attr:`params` returns and observed envs design their observers on.
        Each set is checked with the task's other arguments (``ValueError`` naming
        ``plant_params[i]``).

    Notes
    -----
    * Spaces: ``single_action_space = Box(-1, 1, (1,), float32)``,
      ``action_space = Box(-1, 1, (N, 1), float32)``; the observation spaces are the
      single env's ``Box((1,))`` (or ``(3,)`` with ``observe_encoders``) and its
      ``(N, ...)`` batch.
    * Actions of shape ``(N, 1)`` or ``(N,)``; values outside ``[-1, 1]`` are clipped;
      NaN/inf (in any slot) or a wrong shape raise ``ValueError`` before anything changes.
    * Seeding: ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i``, ``reset(seed=[...])``
      with the given list (``None`` entries: not reseeded). Each sub-env owns a
      ``np.random.Generator`` used exactly as the single env uses its ``np_random`` (reset
      draws, then one normal per observation when ``noise_std > 0``), so sub-env ``i``
      seeded with ``s`` reproduces ``RotorFrictionEnv`` reset with seed ``s``: initial
      states and noise. Noise is pre-drawn in per-env blocks (the stream is rewound on a
      reset that leaves part of a block unused), so the stream stays identical.
    * ``reset(options=...)``: ``"state"`` an array ``(N, 3)`` or ``(3,)`` (all sub-envs);
      ``"reset_mask"`` a bool array ``(N,)`` resetting only those sub-envs (the others keep
      their state and last observation); any other name raises ``ValueError``.
    * ``info`` (``reset`` and ``step``): dict of arrays ``"state"`` ``(N, 3)``, ``"stuck"``
      ``(N,)`` bool, ``"u"`` ``(N,)`` applied voltage [V], ``"time"`` ``(N,)`` [s], each with a
      Gymnasium ``"_key"`` mask (all True after ``step``; the reset sub-envs after a
      masked ``reset``). ``SAME_STEP`` adds ``"final_obs"`` / ``"final_info"``. With a
      ``disturbance``: ``"disturbance"`` ``(N, 2)``, the torques ``(upper, lower)`` [N m]
      over the last step (zeros at a reset). With ``param_ranges`` (as the single env):
      ``"params"``, a dict of ``(N,)`` arrays per :class:`~rotor_gym.RotorParams` field
      (each with its ``"_field"`` mask, as Gymnasium nests a dict), the episode's
      parameters, at ``reset`` and at a ``step`` that (auto)reset sub-envs, its mask
      ``"_params"`` the sub-envs (re)started; :attr:`plant_params` at any time.
    * Randomised physics (``param_ranges``) and disturbances: sub-env ``i`` draws its
      factors and disturbance seed from its own generator as the single env does, so it
      equals ``RotorFrictionEnv`` seeded ``s + i`` also then; the rotors then run the
      one-rotor stepper's algorithm on their own coefficients
      (:func:`rotor_gym.stepper.advance` over coefficient columns, the same numbers).
    * For batched observers: ``obs[:, 0]`` is ``y`` and ``info["u"]`` (or
      :attr:`applied_voltage`) the input that produced it; :attr:`states` and
      :attr:`angles` give the true state for evaluation.
    """

    #: The names ``reset(options=...)`` accepts (:func:`rotor_gym.task.option_keys`).
    reset_option_keys: tuple[str, ...] = ("state", "reset_mask")
    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array"],
        "render_fps": 50,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        task: RotorTask | None = None,
        *,
        integrator: str = "event",
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        stepper: str = "auto",
        plant_params: Sequence[RotorParams] | None = None,
        **task_kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        n = int(num_envs)
        self.num_envs = n
        self._task = task = make_task(task, **task_kwargs)
        if integrator != "event":
            raise ValueError(
                f"integrator must be 'event' for the vector env (the 'accurate' reference "
                f"integrator is single-env only), got {integrator!r}"
            )
        self.integrator = integrator
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        self.render_mode = render_mode
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, "
                f"got {autoreset_mode!r}"
            ) from None
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.max_steps = task.max_steps
        if max_episode_steps is not None:
            if isinstance(max_episode_steps, bool) or not isinstance(
                max_episode_steps, (int, np.integer)
            ):
                raise ValueError(f"max_episode_steps must be an int, got {max_episode_steps!r}")
            if max_episode_steps < 1:
                raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps!r}")
            self.max_steps = min(self.max_steps, int(max_episode_steps))
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        high = task.obs_high
        self.single_observation_space = spaces.Box(-high, high, shape=high.shape, dtype=np.float64)
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)

        if stepper not in _EXECUTORS:
            raise ValueError(f"stepper must be one of {list(_EXECUTORS)}, got {stepper!r}")
        self._stepper = BatchedRotorStepper(task.params, task.max_step, _EXECUTORS[stepper])
        self._base = _check_plant_params(plant_params, n, task)  # per sub-env (or None)
        #: the parameters of each sub-env's episode
        self._plant: list[RotorParams] = (
            [task.params] * n if self._base is None else list(self._base)
        )
        # per-rotor coefficients and torques only where needed: else the fast pass
        self._each = (
            self._base is not None or task.param_ranges is not None or task.disturbance is not None
        )
        self._randomised = task.param_ranges is not None  # info["params"] at resets
        self._C = self._stepper.coefficient_columns(self._plant) if self._each else None
        self._P = None if self._C is None else self._stepper.period_columns(self._C, task.dt)
        self._dist = (
            None if task.disturbance is None else DisturbanceProcess(task.disturbance, task.dt, n)
        )
        self._applied = np.zeros((2, n))  # the disturbance torques over the last step
        # (4, N): x1, x2, x3 and the period's lower-disc angle increment
        self._X = np.zeros((4, n))
        self._theta_l = np.zeros(n)
        self._u = np.zeros(n)
        self._steps = np.zeros(n, dtype=np.int64)
        self._obs = np.zeros((n, task.obs_dim))
        self._done = np.zeros(n, dtype=np.bool_)  # finished last step (autoreset pending)
        self._unset = np.ones(n, dtype=np.bool_)  # never reset
        self._ready = False  # all sub-envs reset at least once
        self._any_done = False
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._seeds: list[int | None] = [None] * n
        self._arange = np.arange(n)
        if self.noise_std > 0.0:
            # per sub-env: pre-drawn standard normals, aligned to the episode's draws
            self._nblock = max(16, min(self.max_steps + 1, _NOISE_BUDGET // n))
            self._nbuf = np.zeros((n, self._nblock))
            self._nlen = np.zeros(n, dtype=np.int64)  # valid entries of the block
            self._npos = np.zeros(n, dtype=np.int64)  # entries used
            self._nleft = np.zeros(n, dtype=np.int64)  # draws of the episode not yet in a block
            self._nstate: list[dict[str, Any] | None] = [None] * n  # RNG state before block
        self._renderer: Any = None
        # per sub-env: recent (t, x2, x3, u) for the frames' traces (kept while rendering)
        self._traces: list[deque[tuple[float, float, float, float]]] = [
            deque(maxlen=400) for _ in range(n if render_mode is not None else 0)
        ]

    # ----------------------------------------------------------------- accessors

    @property
    def states(self) -> F64:
        """Copy of the true states, shape ``(N, 3)``: ``(x1, x2, x3)`` per sub-env."""
        return self._state_rows()

    def _state_rows(self) -> F64:
        """``(N, 3)`` copy of the states (three column writes: 4x faster than a transposed
        copy for large N)."""
        X = self._X
        out = np.empty((self.num_envs, 3))
        out[:, 0] = X[0]
        out[:, 1] = X[1]
        out[:, 2] = X[2]
        return out

    @property
    def angles(self) -> tuple[F64, F64]:
        """Disc angles ``(theta_u, theta_l)`` [rad], each ``(N,)``; ``theta_l = 0`` at reset."""
        return self._X[0] + self._theta_l, self._theta_l.copy()

    @property
    def applied_voltage(self) -> F64:
        """Voltage ``u`` [V] applied over the last step, ``(N,)`` (0 after a reset)."""
        return self._u.copy()

    @property
    def time(self) -> F64:
        """Episode time of each sub-env [s], ``(N,)``."""
        return np.asarray(self._steps * self.dt, dtype=np.float64)

    @property
    def plant_params(self) -> tuple[RotorParams, ...]:
        """The parameters of each sub-env's episode (``params``, ``plant_params[i]``, or
        with ``param_ranges`` those drawn at its last reset)."""
        return tuple(self._plant)

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:  # type: ignore[override]
        """Seeds of the sub-envs' generators (as ``SyncVectorEnv``); ``None`` if not reset."""
        return tuple(self._seeds)

    # ----------------------------------------------------------------- gym API
    def reset(
        self,
        *,
        seed: int | list[int | None] | tuple[int | None, ...] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[F64, dict[str, Any]]:
        """Reset all sub-envs (or those of ``options["reset_mask"]``).

        Parameters
        ----------
        seed : int, list of (int or None), or None
            ``s`` seeds sub-env ``i`` with ``s + i``; a list gives one seed per sub-env.
        options : dict, optional
            ``"state"``: initial states ``(N, 3)`` or ``(3,)``; ``"reset_mask"``: bool
            ``(N,)`` array of the sub-envs to reset.

        Returns
        -------
        obs : ndarray, shape (N, obs_dim)
        info : dict of arrays
        """
        n = self.num_envs
        seeds = self._parse_seed(seed)
        opts = check_option_keys(options, self.reset_option_keys, "RotorFriction-v0 (vector)")
        mask = opts.pop("reset_mask", None)
        if mask is not None:
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (n,):
                raise ValueError(
                    f"options['reset_mask'] must be a bool numpy array of shape ({n},), "
                    f"got {mask!r}"
                )
            if not mask.any():
                raise ValueError("options['reset_mask'] must contain at least one True")
            idx = np.flatnonzero(mask)
        else:
            idx = np.arange(n)
        req = reset_options(self.task, opts, n, allowed=("state",))
        states = None if req.state is None else req.state[idx]
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=int(seed))  # the vector env's own np_random
        self._reset_envs(idx, [seeds[i] for i in idx], states)
        self._observe(None if mask is None else idx)
        if mask is None:
            info = self._info()
        else:
            info = self._info(mask.copy())
        if self._randomised:
            self._add_params(info, idx)
        return self._obs.copy(), info

    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[F64, F64, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Step all sub-envs with ``actions`` ``(N, 1)`` (or ``(N,)``); see the class notes
        for the autoreset semantics."""
        a = action_values(actions, self.num_envs)
        if not self._ready:
            if self._unset.any():
                raise ResetNeeded("Cannot call step() before reset() of every sub-environment")
            self._ready = True
        mode = self.autoreset_mode
        resetting = None
        if self._any_done:
            if mode is AutoresetMode.DISABLED:
                raise RuntimeError(
                    "autoreset_mode=DISABLED: sub-envs "
                    f"{np.flatnonzero(self._done).tolist()} are done; reset them with "
                    "reset(options={'reset_mask': ...}) before stepping"
                )
            if mode is AutoresetMode.NEXT_STEP:
                resetting = np.flatnonzero(self._done)
        X = self._X
        u = self._u
        task = self.task
        np.multiply(a, task.params.u_max, out=u)
        dist = self._dist
        if self._each:
            D = None if dist is None else dist.torques
            self._stepper.advance(X, u, task.dt, self._C, D, self._P)
        else:
            self._stepper.advance(X, u, task.dt)
        if not math.isfinite(float(np.add.reduce(X[:3].ravel()))) and not np.isfinite(X).all():
            bad = np.flatnonzero(~np.isfinite(X[:3]).all(axis=0)).tolist()
            raise FloatingPointError(
                f"the simulated states of sub-envs {bad} became non-finite; reset the env"
            )
        if dist is not None:  # (before the autoresets below restart theirs)
            np.copyto(self._applied, dist.torques)
            dist.advance()
        self._theta_l += X[3]
        self._steps += 1
        r = reward(task, X[2], a)
        truncated = self._steps >= self.max_steps
        terminated = np.zeros(self.num_envs, dtype=np.bool_)
        extra: dict[str, Any] = {}
        if resetting is not None:
            self._reset_envs(resetting, [None] * resetting.size, None)
            r[resetting] = 0.0
            truncated[resetting] = False
        self._observe()
        if mode is AutoresetMode.SAME_STEP and truncated.any():
            done = np.flatnonzero(truncated)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in done:
                final_obs[i] = self._obs[i].copy()
            dmask = truncated.copy()
            extra = {
                "final_obs": final_obs,
                "_final_obs": dmask,
                "final_info": self._info(dmask.copy()),
                "_final_info": dmask.copy(),
            }
            self._reset_envs(done, [None] * done.size, None)
            self._observe(done)
            self._done[:] = False
            self._any_done = False
        else:
            self._done = truncated.copy()  # | terminated: never (no failure state)
            self._any_done = bool(self._done.any())
        if self.render_mode is not None:  # (a reset adds its own point)
            dt = self.dt
            for k in np.flatnonzero(self._steps > 0).tolist():
                self._traces[k].append((self._steps[k] * dt, X[1, k], X[2, k], u[k]))
        info = self._info()
        info.update(extra)
        if self._randomised:  # the parameters of the sub-envs (auto)reset in this step
            started = [] if resetting is None else [resetting]
            if extra:
                started.append(np.flatnonzero(extra["_final_obs"]))
            if started and sum(len(i) for i in started):
                self._add_params(info, np.concatenate(started))
        return self._obs.copy(), r, terminated, truncated, info

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """One frame per sub-env, ``(num_envs,)`` RGB arrays (``render_mode="rgb_array"``),
        as Gymnasium's vector envs return them; ``None`` without a render mode."""
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'Set render_mode="rgb_array" at construction.'
            )
            return None
        if self._renderer is None:
            from rotor_gym.render import RotorRenderer

            self._renderer = RotorRenderer(self.render_mode, fps=self.metadata["render_fps"])
        frames = []
        for i in range(self.num_envs):
            theta_l = float(self._theta_l[i])
            x1, x2, x3 = (float(v) for v in self._X[:3, i])
            frames.append(
                self._renderer.draw(
                    theta_u=x1 + theta_l,
                    theta_l=theta_l,
                    state=(x1, x2, x3),
                    u=float(self._u[i]),
                    u_max=self.u_max,
                    omega_ref=self.omega_ref,
                    t=float(self._steps[i] * self.dt),
                    history=self._traces[i],
                )
            )
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ----------------------------------------------------------------- helpers
    def _parse_seed(self, seed: Any) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(n)]
        if isinstance(seed, (list, tuple)):
            if len(seed) != n:
                raise ValueError(f"a list of seeds must have length num_envs={n}, got {len(seed)}")
            out: list[int | None] = []
            for s in seed:
                if s is None:
                    out.append(None)
                elif isinstance(s, (int, np.integer)) and not isinstance(s, bool):
                    out.append(int(s))
                else:
                    raise ValueError(f"seeds must be int or None, got {s!r}")
            return out
        raise ValueError(f"seed must be None, an int or a list of num_envs seeds, got {seed!r}")

    def _rng(self, i: int) -> np.random.Generator:
        rng = self._rngs[i]
        if rng is None:  # first reset without seed: fresh entropy, as the single env
            rng, self._seeds[i] = seeding.np_random()
            self._rngs[i] = rng
        return rng

    def _reset_envs(
        self, idx: NDArray[np.intp], seeds: list[int | None], states: F64 | None
    ) -> None:
        """Reset sub-envs ``idx`` (seeds per entry; ``states (len(idx), 3)`` or draw)."""
        noise = self.noise_std > 0.0
        task, base = self.task, self._base
        ranges = task.param_ranges
        drawn: list[RotorParams] = []
        x = np.empty((idx.size, 2)) if states is None else None
        for j, i in enumerate(idx.tolist()):
            s = seeds[j]
            if s is not None:
                rng, self._seeds[i] = seeding.np_random(s)
                self._rngs[i] = rng
            else:
                rng = self._rngs[i]
                if rng is None:
                    rng = self._rng(i)
                elif noise and self._npos[i] < self._nlen[i]:
                    # part of the pre-drawn block is unused: rewind the stream to the
                    # position the single env would have (after the used draws)
                    state = self._nstate[i]
                    assert state is not None  # a block was drawn (npos < nlen)
                    rng.bit_generator.state = state
                    rng.standard_normal(int(self._npos[i]))
            if x is not None:
                x[j] = initial_state(rng)[:2]
            # then, as the single env: the parameter factors, the disturbance's seed
            if ranges is not None:
                drawn.append(ranges.draw(task.params if base is None else base[i], rng))
            if self._dist is not None:
                self._dist.reset([i], [rng])
            if noise:
                self._nleft[i] = self.max_steps + 1  # one normal at reset, one per step
                self._refill(i)
        if drawn:
            C = self._C
            assert C is not None
            cols = self._stepper.coefficient_columns(drawn)
            C.setflags(write=True)
            C[:, idx] = cols
            C.setflags(write=False)
            assert self._P is not None
            self._P[:, idx] = self._stepper.period_columns(cols, task.dt)
            for i, p in zip(idx.tolist(), drawn, strict=True):
                self._plant[i] = p
        if self._dist is not None:
            self._applied[:, idx] = 0.0
        X = self._X
        if states is None:
            assert x is not None
            X[0, idx] = x[:, 0]
            X[1, idx] = x[:, 1]
            X[2, idx] = 0.0
        else:
            X[:3, idx] = states.T
        X[3, idx] = 0.0
        self._theta_l[idx] = 0.0
        self._u[idx] = 0.0
        self._steps[idx] = 0
        self._done[idx] = False
        self._any_done = bool(self._done.any())
        self._unset[idx] = False
        if self.render_mode is not None:
            for i in idx.tolist():
                self._traces[i].clear()
                self._traces[i].append((0.0, X[1, i], X[2, i], 0.0))

    def _refill(self, i: int) -> None:
        """Draw the next block of standard normals of sub-env ``i``."""
        rng = self._rng(i)
        k = int(self._nleft[i])
        k = self._nblock if k <= 0 else min(k, self._nblock)
        self._nleft[i] -= k
        self._nstate[i] = dict(rng.bit_generator.state)
        self._nbuf[i, :k] = rng.standard_normal(k)
        self._nlen[i] = k
        self._npos[i] = 0

    def _normals(self, idx: NDArray[np.intp] | None) -> F64:
        """Next standard normal of each sub-env in ``idx`` (``None``: all)."""
        pos, ln = self._npos, self._nlen
        if idx is None:
            empty = np.flatnonzero(pos >= ln)
            for i in empty.tolist():
                self._refill(i)
            vals = self._nbuf[self._arange, pos]
            pos += 1
        else:
            for i in idx[pos[idx] >= ln[idx]].tolist():
                self._refill(i)
            vals = self._nbuf[idx, pos[idx]]
            pos[idx] += 1
        return vals

    def _observe(self, idx: NDArray[np.intp] | None = None) -> None:
        """Write the observations of sub-envs ``idx`` (``None``: all) into ``self._obs``."""
        task = self.task
        if idx is None:
            x1, th_l = self._X[0], self._theta_l
        else:
            x1, th_l = self._X[0, idx], self._theta_l[idx]
        normal = self._normals(idx) if task.noise_std > 0.0 else 0.0
        if idx is None:
            observation(task, x1, th_l, normal, out=self._obs)
        else:
            self._obs[idx] = observation(task, x1, th_l, normal)

    def _info(self, mask: NDArray[np.bool_] | None = None) -> dict[str, Any]:
        X = self._X
        m = np.ones(self.num_envs, dtype=np.bool_) if mask is None else mask
        # one (read-only by convention) mask array for all keys, as Gymnasium's "_key"
        info = {
            "state": self._state_rows(),
            "_state": m,
            "stuck": X[2] == 0.0,
            "_stuck": m,
            "u": self._u.copy(),
            "_u": m,
            "time": self._steps * self.dt,
            "_time": m,
        }
        if self._dist is not None:
            info["disturbance"] = np.ascontiguousarray(self._applied.T)
            info["_disturbance"] = m
        return info

    def _add_params(self, info: dict[str, Any], idx: NDArray[np.intp]) -> None:
        """``info["params"]``: the episode parameters of every sub-env as ``(N,)`` arrays
        per field, masked (``"_params"``) to the sub-envs ``idx`` (re)started now."""
        plant = self._plant
        m = np.zeros(self.num_envs, dtype=np.bool_)
        m[idx] = True
        params: dict[str, Any] = {}
        for f in _PARAM_FIELDS:  # nested as Gymnasium's vector envs nest a dict: "_key" masks
            params[f] = np.array([getattr(p, f) for p in plant])
            params[f"_{f}"] = m
        info["params"] = params
        info["_params"] = m

    def __getstate__(self) -> dict[str, Any]:
        d = self.__dict__.copy()
        d["_renderer"] = None  # pygame surfaces do not pickle
        return d
