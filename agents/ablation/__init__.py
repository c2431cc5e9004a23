"""Observer ablation: every estimator under every measurement/model condition, in one grid.

>>> from agents.ablation import load_grid, run_ablation
>>> result = run_ablation(load_grid("default"), "runs/ablation", jobs=2)   # doctest: +SKIP
>>> print(result.markdown())                                             # doctest: +SKIP

The command line is ``scripts/ablation.py`` (``--grid``, ``--out``, ``--jobs``,
``--backend local|ray``, ``--ray-address`` and the ``--ray-*`` task options,
``--force``).

Modules, one concern each: :mod:`~agents.ablation.grid` (schema, cells, keys),
:mod:`~agents.ablation.estimators` (the grid's name of the estimator table of
:mod:`observers.rotor.factory`), :mod:`~agents.ablation.versions`
(code and physics versions in every key), :mod:`~agents.ablation.measurement`
(encoder noise and delay), :mod:`~agents.ablation.metrics`,
:mod:`~agents.ablation.open_loop` and :mod:`~agents.ablation.closed_loop` (the two runs
of a cell), :mod:`~agents.ablation.cell` (one cell), :mod:`~agents.ablation.records`
(the validated cell cache), :mod:`~agents.ablation.backends` (local and Ray),
:mod:`~agents.ablation.results` (rows, CSV, markdown), :mod:`~agents.ablation.plots`,
:mod:`~agents.ablation.runner` (:func:`run_ablation`).

Grid
----
A grid is a versioned JSON file in ``agents/data/ablation/<name>.json`` (``default-v1``,
``full-v1``; ``"default"``/``"full"`` name the newest) or any JSON path, validated by
:func:`load_grid` (unknown keys, observers or condition fields and bad values raise
``ValueError`` naming the place)::

    {"name": "default-v1", "version": 1, "description": "...",
     "run": {"dt": 0.01, "horizon": 20.0, "t_transient": 10.0, "tolerance": 0.05,
             "seeds": [0, 1, 2], "x0_hat": [3, 3, 3],
             "open_loop": {"u": 2.0, "x0": [0, 0, 0]},
             "closed_loop": {"omega_ref": 3.5, "x0": [0, 0, 0], "settle_tol": 0.1}},
     "observers": {"spr": {}, "luenberger": {}, "numdiff": {"cutoff_hz": 10.0}, ...},
     "conditions": {"nominal": {}, "noise-1e-3": {"encoder_noise_std": 0.001}, ...}}

Observers (:data:`OBSERVERS` = :data:`observers.rotor.factory.ESTIMATORS`, options =
keyword arguments of the class): ``spr`` (:class:`observers.rotor.SPREstimator`),
``luenberger`` (:class:`observers.rotor.LuenbergerObserver`), ``numdiff``
(:class:`observers.rotor.NumDiffEstimator`), ``ekf``
(:class:`observers.rotor.SmoothedFrictionEKF`), ``oracle``
(:class:`observers.rotor.OracleEstimator`), ``encoder``
(:class:`observers.rotor.EncoderObserver`). All are built on the *nominal* model
(Table I); only the plant changes. An entry whose name is not an observer type is a
*variant* and names its type: ``"ekf-r14": {"type": "ekf", "meas_std": 0.014}``.

Condition fields (:data:`CONDITION_FIELDS`):

``encoder_noise_std``
    std [rad] of independent Gaussian noise on *each* encoder angle ``theta_u``,
    ``theta_l`` (so ``y = theta_u - theta_l`` has std ``sqrt(2) encoder_noise_std``);
    drawn by the runner from a per-seed stream shared by all observers (common random
    numbers). Not the env's ``noise_std`` (noise on ``y``); the old condition name
    ``noise_std`` is read with a ``DeprecationWarning``.
``quantization``
    encoder resolution [rad] (the env floors both angles to whole increments).
``delay``
    measurement delay in samples: the estimator at ``t_k`` gets the measurement of
    ``t_{k - delay}`` (the first one repeated at the start), the input is not delayed.
``plant_scale``
    ``{field: factor}``: the plant's :class:`RotorParams` (friction ``Tsl, T1, T2, w1, w2,
    bl``, inertias ``Ju, Jl``, ...) = nominal times factor; observers and controller keep
    the nominal model.
``x0_hat``
    initial estimate (default ``run.x0_hat``).

The oracle is fed the true state under every condition (it is the upper bound, not a
sensor model): measurement conditions do not apply to it.

Cells, seeds, metrics
---------------------
A *cell* is one observer under one condition; it runs every seed of ``run.seeds``
(seeds drive the measurement noise and, with ``x0: null``, the env's random initial
state; a cell with neither is deterministic and runs its first seed only). Per seed:

* **open loop** (the paper's experiment, constant ``u``), all seeds at once in the
  native vector env of ``RotorFriction-v0`` with a batched estimator: estimation metrics
  (:func:`estimation_metrics`);
* **closed loop**: the LQI baseline (:class:`agents.baselines.LQIController`) fed by the
  estimator's ``x_hat``, run through the evaluation harness
  (:func:`agents.evaluation.run_scenario`): the harness metrics (stuck fraction, tracking
  RMS, ...) and the estimation metrics along the closed-loop run.

Metrics and their seed aggregates: :mod:`agents.ablation.metrics`.

Results
-------
Every finished cell is written atomically to ``<out>/cells/<key>.json``; ``key`` is a
stable hash of the cell's full specification: observer and options, resolved condition,
run settings and the versions of :mod:`agents.ablation.versions` (record schema, a
fingerprint of the code a cell runs, the nominal physics). Reruns skip finished cells
(``force=True`` recomputes), a changed grid recomputes only the changed cells, changed
code or physics every cell, and a cell file that fails the schema
check or its checksum (:mod:`agents.ablation.records`) gives a warning naming the file
and is recomputed. Then ``ablation.csv`` (one row per cell and loop),
``ablation_seeds.csv`` (per seed), ``ablation.json`` (rows, grid, run metadata),
``ablation.md`` and the plots ``residual.png``, ``closed_loop.png``, ``traces.png`` are
written. Each cell is a pure function of its specification (seeded), so the local and
the Ray backend give identical files (except the run metadata in ``ablation.json``).
"""

from __future__ import annotations

from agents.ablation.backends import RayOptions
from agents.ablation.cell import VersionMismatchError, record_checksum, run_cell
from agents.ablation.closed_loop import EstimatorFeedback
from agents.ablation.estimators import OBSERVERS
from agents.ablation.grid import (
    CONDITION_FIELDS,
    AblationGrid,
    Cell,
    cell_key,
    list_grids,
    load_grid,
)
from agents.ablation.measurement import MeasurementChannel
from agents.ablation.metrics import CLOSED_LOOP_METRICS, ESTIMATION_METRICS, estimation_metrics
from agents.ablation.records import validate_record
from agents.ablation.results import AblationResult, markdown_report
from agents.ablation.runner import run_ablation
from agents.ablation.versions import SCHEMA_VERSION, cell_versions

__all__ = [
    "CLOSED_LOOP_METRICS",
    "CONDITION_FIELDS",
    "ESTIMATION_METRICS",
    "OBSERVERS",
    "SCHEMA_VERSION",
    "AblationGrid",
    "AblationResult",
    "Cell",
    "EstimatorFeedback",
    "MeasurementChannel",
    "RayOptions",
    "VersionMismatchError",
    "cell_key",
    "cell_versions",
    "estimation_metrics",
    "list_grids",
    "load_grid",
    "markdown_report",
    "record_checksum",
    "run_ablation",
    "run_cell",
    "validate_record",
]
