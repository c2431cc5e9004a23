"""Identification of the rotor's parameters from a recorded experiment.

* :func:`fit_params`: output-error fit of :class:`~rotor_gym.params.RotorParams` (by
  default the friction law (13)) to input voltage and encoder angles;
* :func:`staircase`: the experiment input that identifies the law; :func:`record_experiment`
  runs an input on a simulated plant with 2000-count encoders;
* :func:`read_csv` / :func:`write_csv`: records as ``t,u,theta_u,theta_l`` CSV files;
* :func:`stick_slip_period`: the held-out check of a fit (the paper's 2 V limit cycle);
* :func:`save_friction_plot`: the fitted friction curve as PNG (``[plots]`` extra).

The method and the protocol are in ``docs/identification.md``.
"""

from __future__ import annotations

from rotor_gym.identify.data import (
    COLUMNS,
    MIN_LOWER_TRAVEL,
    MIN_SAMPLES,
    Experiment,
    check_experiment,
    read_csv,
    write_csv,
)
from rotor_gym.identify.experiments import (
    DEFAULT_SPEEDS,
    ENCODER_COUNTS,
    Recording,
    Staircase,
    StickSlip,
    record_experiment,
    record_stick_slip_period,
    staircase,
    steady_voltage,
    stick_slip_period,
)
from rotor_gym.identify.fit import (
    FITTABLE_FIELDS,
    IdentificationResult,
    fit_params,
    friction_curve_error,
)
from rotor_gym.identify.plot import friction_figure, save_friction_plot
from rotor_gym.identify.steady import (
    FRICTION_FIELDS,
    SteadyPoints,
    fit_friction_curve,
    steady_points,
)

__all__ = [
    "COLUMNS",
    "DEFAULT_SPEEDS",
    "ENCODER_COUNTS",
    "FITTABLE_FIELDS",
    "FRICTION_FIELDS",
    "MIN_LOWER_TRAVEL",
    "MIN_SAMPLES",
    "Experiment",
    "IdentificationResult",
    "Recording",
    "Staircase",
    "SteadyPoints",
    "StickSlip",
    "check_experiment",
    "fit_friction_curve",
    "fit_params",
    "friction_curve_error",
    "friction_figure",
    "read_csv",
    "record_experiment",
    "record_stick_slip_period",
    "save_friction_plot",
    "staircase",
    "steady_points",
    "steady_voltage",
    "stick_slip_period",
    "write_csv",
]
