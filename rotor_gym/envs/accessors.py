"""What both env shells expose of their task: :class:`TaskAccessors`."""

from __future__ import annotations

from rotor_gym.task import RotorTask

__all__ = ["TaskAccessors"]


class TaskAccessors:
    """Read-only attributes of an env's task ``self.task``, shared by both env shells.

    A new set-point goes through ``reset(options={"omega_ref": w})``, never by assignment.
    """

    _task: RotorTask

    @property
    def task(self) -> RotorTask:
        """The task (validated arguments); a new set-point: ``reset(options={"omega_ref": w})``."""
        return self._task

    params = property(lambda self: self.task.params, doc="Rotor parameters.")
    dt = property(lambda self: self.task.dt, doc="Control period [s].")
    omega_ref = property(lambda self: self.task.omega_ref, doc="Set-point [rad/s].")
    horizon = property(lambda self: self.task.horizon, doc="Episode length [s].")
    noise_std = property(lambda self: self.task.noise_std, doc="Noise on y [rad].")
    quantization = property(lambda self: self.task.quantization, doc="Encoder step [rad].")
    reward_width = property(lambda self: self.task.reward_width, doc="Reward width [rad/s].")
    effort_weight = property(lambda self: self.task.effort_weight, doc="Effort cost weight.")
    max_step = property(lambda self: self.task.max_step, doc="Largest sub-step [s].")
    observe_encoders = property(lambda self: self.task.observe_encoders, doc="Encoders seen.")
    u_max = property(lambda self: self.task.params.u_max, doc="Amplifier limit [V].")
