"""``RotorFriction-v0``: the two-disc rotor with set-valued Stribeck friction.

A shell over the task core :mod:`rotor_gym.task` (start state, measurement, reward,
argument checks) and the exact stepper (:class:`rotor_gym.simulation.RotorStepper`): this
module owns the spaces, the seeded generator, the episode clock and rendering.
"""

from __future__ import annotations

from collections import deque
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from rotor_gym.disturbance import DisturbanceProcess
from rotor_gym.envs.accessors import TaskAccessors
from rotor_gym.envs.episode_spec import EpisodeSpec
from rotor_gym.params import RotorParams
from rotor_gym.reference import reference_step
from rotor_gym.simulation import RotorStepper, get_stepper
from rotor_gym.task import (
    THETA_MAX,
    Y_MAX,
    RotorTask,
    action_value,
    check_finite_state,
    initial_state,
    make_task,
    observation,
    reset_options,
    reward,
)

__all__ = ["THETA_MAX", "Y_MAX", "RotorFrictionEnv"]


class RotorFrictionEnv(
    EpisodeSpec, TaskAccessors, gym.Env[NDArray[np.float64], NDArray[np.float32]]
):
    """
    ## Description

    The experimental rotor of Juloski, Mihajlović, Heemels, van de Wouw and Nijmeijer,
    *Observer Design for an Experimental Rotor System with Discontinuous Friction*: a DC
    motor drives an upper disc, which is coupled through a low-stiffness string to a lower
    disc with a brake. The brake's friction (13) is set valued at zero speed and has a
    Stribeck hump, so a constant voltage produces a **stick-slip limit cycle**: the lower
    disc alternates between exact rest and slipping. The task is to suppress it and make
    the lower disc turn steadily at ``omega_ref`` while only the string twist is measured.

    The state is ``x = (x1, x2, x3)``: string twist ``theta_u - theta_l`` [rad], upper-disc
    speed [rad/s], lower-disc speed [rad/s], with the dynamics (12). The simulation is
    exact in the sense of nonsmooth mechanics: stick is exact (``x3 == 0.0`` while
    ``|k_theta x1| <= Tsl``), switching instants are located inside the control period and
    the smooth phases are integrated with RK4 (``integrator="event"``, max state error
    7e-8 against a tolerance-1e-12 reference over the paper's 20 s run, <= 1e-6 from any
    start with ``|x1| <= 50``, ``|x2|, |x3| <= 30`` rad/s under any piecewise-constant
    ``u`` in ``[-5, 5]`` V; sub-steps shortened for stiff parameters) or by the
    reference itself (``integrator="accurate"``, scipy DOP853 with event location).

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the normalised motor voltage; ``u = u_max * a`` with
    ``u_max = params.u_max = 5`` V, the hardware limit. Held constant over one control
    period ``dt`` (zero-order hold). Values outside ``[-1, 1]`` are clipped; NaN/inf or a
    wrong shape raise ``ValueError`` and leave the environment unchanged.

    ## Observation Space

    ``Box(-50, 50, (1,), float64)``: the measured output ``y = x1`` [rad] (the only signal
    the hardware's observer uses), optionally with Gaussian noise and encoder quantization,
    saturated at the sensor range. With ``observe_encoders=True`` the observation is
    ``Box((3,), float64)``: ``(y, theta_u, theta_l)``, the two encoder angles [rad] beside
    ``y`` (``theta_l = 0`` at reset; range +-1e5 rad). The true state is never part of the
    observation; it is in ``info["state"]`` for evaluation.

    ## Rewards

    ``r = exp(-0.5 ((x3 - omega_ref) / reward_width)^2) - effort_weight * a^2`` evaluated
    at the end of the step, bounded in ``[-effort_weight, 1]``: 1 when the lower disc turns
    at the set-point, about 0 while it sticks.

    ## Starting State

    With ``options={"state": [x1, x2, x3]}`` the given true state exactly
    (``options={"omega_ref": w}`` also changes the set-point, from this episode on). Otherwise the
    rotor starts at rest with a random pre-twist: ``x1 ~ U(-1, 1)`` rad,
    ``x2 ~ U(-0.5, 0.5)`` rad/s, ``x3 = 0`` (stuck, as ``|k_theta x1| < Tsl``), drawn from
    the env's seeded ``np_random``. The paper's experiment is ``state = [0, 0, 0]`` with
    ``a = 0.4`` (u = 2 V). Any other option name raises ``ValueError`` naming it
    (:attr:`reset_option_keys`).

    ## Episode End

    No termination (the rotor has no failure state). Truncation after ``horizon`` seconds
    (default 20 s, i.e. 2000 steps at the default ``dt``).

    ## Arguments

    ```python
    gym.make("RotorFriction-v0", params=RotorParams(), dt=0.01, omega_ref=3.5,
             horizon=20.0, noise_std=0.0, quantization=0.0, reward_width=1.0,
             effort_weight=0.01, integrator="event", max_step=0.01,
             observe_encoders=False, param_ranges=None, disturbance=None,
             render_mode=None)
    gym.make("RotorFriction-v0", task=RotorTask(...))  # or the task itself
    ```

    The task arguments (all but ``integrator`` and ``render_mode``) are those of
    :class:`rotor_gym.task.RotorTask`; pass either them or ``task``.

    * ``params``: :class:`rotor_gym.RotorParams` (Table I by default).
    * ``dt``: control period [s]; the physics stays accurate for any ``dt`` (sub-steps of at
      most ``max_step``).
    * ``omega_ref``: desired lower-disc speed [rad/s], default 3.5 (the equilibrium speed
      for u = 2 V, in the stick-slip range).
    * ``horizon``: episode length [s].
    * ``noise_std``: standard deviation of additive Gaussian noise on ``y`` [rad] (0: off),
      drawn from the env's seeded RNG. It models the twist measurement; with
      ``observe_encoders`` the two angles carry quantization only (so ``y`` then differs
      from ``theta_u - theta_l`` by the noise).
    * ``quantization``: encoder resolution [rad], e.g. ``2*pi/2000`` (0: off). Like real
      incremental encoders, each disc angle is floored to whole increments and
      ``y = theta_u_q - theta_l_q``.
    * ``observe_encoders``: also observe both (quantized) encoder angles.
    * ``param_ranges``: randomised physics, ``{field: (low, high)}`` with
      :class:`~rotor_gym.RotorParams` field names (all but ``u_max``): at every reset each
      named field of ``params`` is multiplied by a factor ``U(low, high)`` drawn from the
      env's ``np_random`` (after the start state), ``0 < low <= high``; every corner of the
      box must give valid parameters (checked when the env is made). ``params`` stays the
      nominal model (what observers and controllers are designed on); the episode's
      parameters are ``env.unwrapped.plant_params`` and ``info["params"]`` at reset.
      See :mod:`rotor_gym.randomization`.
    * ``disturbance``: torques on the discs, added to (12) and held over each period,
      e.g. ``{"upper": {"kind": "constant", "value": 0.1}, "lower": {"kind": "noise",
      "std": 0.05, "tau": 0.5}}`` (constant, a constant drawn per episode from
      ``"range": [low, high]``, or low-pass filtered noise); random parts from a generator
      seeded at each reset by the env's ``np_random``. See :mod:`rotor_gym.disturbance`.
    * ``reward_width``, ``effort_weight``: reward shape, see Rewards.
    * ``integrator``: ``"event"`` (fast, exact event-driven RK4) or ``"accurate"``
      (reference DOP853 with event location, slow, for validation).
    * ``render_mode``: ``"rgb_array"`` or ``"human"`` (needs a display; pygame).

    ``info`` after ``reset`` and every ``step``: ``"state"`` (true state, float64, (3,)),
    ``"stuck"`` (``x3 == 0``), ``"u"`` (applied voltage), ``"time"`` [s]; with a
    ``disturbance``, ``"disturbance"`` (the torques ``(upper, lower)`` [N m] over the last
    step, zeros at reset); with ``param_ranges``, at reset only, ``"params"`` (the
    episode's parameters as a dict of floats, ``RotorParams.as_dict``). The exact disc
    angles are ``env.unwrapped.angles``.

    ## Version History

    * v0: initial version.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}
    #: The names ``reset(options=...)`` accepts (:func:`rotor_gym.task.option_keys`).
    reset_option_keys: tuple[str, ...] = ("omega_ref", "state")

    def __init__(
        self,
        task: RotorTask | None = None,
        *,
        integrator: str = "event",
        render_mode: str | None = None,
        **task_kwargs: Any,
    ) -> None:
        self._task = make_task(task, **task_kwargs)
        if not isinstance(integrator, str) or integrator not in ("event", "accurate"):
            raise ValueError(f"integrator must be 'event' or 'accurate', got {integrator!r}")
        self.integrator = integrator
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        task = self.task
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        high = task.obs_high
        self.observation_space = spaces.Box(-high, high, shape=high.shape, dtype=np.float64)

        self._stepper = get_stepper(task.params, task.max_step)
        self._plant = task.params  # the parameters of this episode
        self._dist = (
            None if task.disturbance is None else DisturbanceProcess(task.disturbance, task.dt, 1)
        )
        self._applied = (0.0, 0.0)  # disturbance torques over the last step
        self._x1 = self._x2 = self._x3 = 0.0
        self._theta_l = 0.0
        self._u = 0.0
        self._steps = 0
        self._renderer: Any = None
        # recent (t, x2, x3, u) for the rendered speed traces; only filled when rendering
        self._trace: deque[tuple[float, float, float, float]] = deque(maxlen=400)

    # ----------------------------------------------------------------- accessors
    max_steps = property(lambda self: self.task.max_steps, doc="Episode length in steps.")

    @property
    def state(self) -> NDArray[np.float64]:
        """Copy of the true state ``(x1, x2, x3)``."""
        return np.array((self._x1, self._x2, self._x3))

    @property
    def angles(self) -> tuple[float, float]:
        """Disc angles ``(theta_u, theta_l)`` [rad], ``theta_l(0) = 0`` at reset."""
        return self._x1 + self._theta_l, self._theta_l

    @property
    def time(self) -> float:
        """Episode time [s]."""
        return self._steps * self.task.dt

    @property
    def plant_params(self) -> RotorParams:
        """The parameters simulated in this episode: ``params``, or with ``param_ranges``
        those drawn at the last reset (``params`` stays the nominal model, the one
        observers and controllers are designed on)."""
        return self._plant

    # ----------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        req = reset_options(self.task, options)  # validated as a whole: raises, changes nothing
        ranges = req.task.param_ranges
        if ranges is not None:  # restored if the draw fails: a refused reset changes nothing
            before = self._rng_state()
        super().reset(seed=seed)
        x = req.state if req.state is not None else initial_state(self.np_random)
        if ranges is not None:
            try:
                plant = ranges.draw(req.task.params, self.np_random)
            except ValueError as exc:
                self._restore_rng(before)
                raise ValueError(
                    f"param_ranges: the draw of this reset is invalid: {exc}"
                ) from None
            self._plant = plant
            self._stepper = RotorStepper(plant, req.task.max_step)
        if self._dist is not None:
            self._dist.reset([0], [self.np_random])
            self._applied = (0.0, 0.0)
        self._task = req.task
        self._x1, self._x2, self._x3 = float(x[0]), float(x[1]), float(x[2])
        self._theta_l = 0.0
        self._u = 0.0
        self._steps = 0
        self._trace.clear()
        if self.render_mode is not None:
            self._trace.append((0.0, self._x2, self._x3, 0.0))
        if self.render_mode == "human":
            self.render()
        info = self._info()
        if ranges is not None:
            info["params"] = self._plant.as_dict()
        return self._observe(), info

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float64], SupportsFloat, bool, bool, dict[str, Any]]:
        a = action_value(action)  # NaN/inf or a wrong shape raise here, before any change
        task = self._task
        u = task.params.u_max * a
        dist = self._dist
        if dist is None:
            if self.integrator == "event":
                x1, x2, x3, dth = self._stepper.step(self._x1, self._x2, self._x3, u, task.dt)
            else:
                x, dth = reference_step(self.state, u, task.dt, self._plant)
                x1, x2, x3 = float(x[0]), float(x[1]), float(x[2])
        else:
            tu, tl = float(dist.torques[0, 0]), float(dist.torques[1, 0])
            if self.integrator == "event":
                x1, x2, x3, dth = self._stepper.step_torques(
                    self._x1, self._x2, self._x3, u, tu, tl, task.dt
                )
            else:
                x, dth = reference_step(self.state, u, task.dt, self._plant, torques=(tu, tl))
                x1, x2, x3 = float(x[0]), float(x[1]), float(x[2])
        sx = x1 + x2 + x3  # inf/NaN if a component is; then the exact check raises
        if sx - sx != 0.0:
            check_finite_state(x1, x2, x3)  # before anything changes
        if dist is not None:
            dist.advance()
            self._applied = (tu, tl)
        self._theta_l += dth
        self._x1, self._x2, self._x3 = x1, x2, x3
        self._u = u
        self._steps += 1
        if self.render_mode is not None:
            self._trace.append((self.time, x2, x3, u))
            if self.render_mode == "human":
                self.render()
        r = reward(task, x3, a)
        return self._observe(), r, False, self._steps >= task.max_steps, self._info()

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'Set render_mode="rgb_array" or "human" at construction.'
            )
            return None
        if self._renderer is None:
            from rotor_gym.render import RotorRenderer

            self._renderer = RotorRenderer(self.render_mode, fps=self.metadata["render_fps"])
        theta_u, theta_l = self.angles
        return self._renderer.draw(
            theta_u=theta_u,
            theta_l=theta_l,
            state=(self._x1, self._x2, self._x3),
            u=self._u,
            u_max=self.u_max,
            omega_ref=self.omega_ref,
            t=self.time,
            history=self._trace,
        )

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ----------------------------------------------------------------- helpers
    def _observe(self) -> NDArray[np.float64]:
        """The task's measurement of the current state (one normal drawn if noisy)."""
        task = self.task
        normal = float(self.np_random.standard_normal()) if task.noise_std > 0.0 else 0.0
        return observation(task, self._x1, self._theta_l, normal)

    def _info(self) -> dict[str, Any]:
        info = {
            "state": np.array([self._x1, self._x2, self._x3]),  # list: faster than a tuple
            "stuck": self._x3 == 0.0,
            "u": self._u,
            "time": self._steps * self.task.dt,
        }
        if self._dist is not None:
            info["disturbance"] = np.array(self._applied)
        return info

    def _rng_state(self) -> tuple[Any, Any, Any]:
        """The generator, its seed and its state (to restore after a refused reset)."""
        rng = self._np_random
        return rng, self._np_random_seed, None if rng is None else rng.bit_generator.state

    def _restore_rng(self, saved: tuple[Any, Any, Any]) -> None:
        rng, seed, state = saved
        self._np_random, self._np_random_seed = rng, seed
        if rng is not None:
            rng.bit_generator.state = state

    def __getstate__(self) -> dict[str, Any]:
        d = self.__dict__.copy()
        d["_renderer"] = None  # pygame surfaces do not pickle
        return d
