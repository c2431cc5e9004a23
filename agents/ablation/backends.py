"""Where cells run: in-process, in a local process pool, or as Ray tasks.

Every backend calls :func:`agents.ablation.cell.run_cell` on the pending cells' specs
and hands each record to ``sink`` as it finishes; cells are pure functions of their
spec, so all backends give identical records.

Ray (:func:`execute_ray`, options in :class:`RayOptions`): without an address it starts
a local Ray with ``jobs`` CPUs (or uses an initialised one); with an address it first
checks that the head is reachable (TCP connect, then ``ray.init`` under the same
deadline), so a wrong address fails within ``connect_timeout`` seconds instead of
hanging. Per-task resources and retries go to ``.options(...)`` of every task; the
``runtime_env`` is the job's (``ray.init``) when Ray is started or connected here, so
it may name a local ``working_dir``, else that of every task (then Ray accepts only
remote URIs and packages); ``jobs`` caps the tasks in flight.
"""

from __future__ import annotations

import multiprocessing as mp
import socket
import threading
import warnings
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlsplit

from agents.ablation.cell import run_cell
from agents.ablation.grid import Cell
from rotor_gym.extras import requires_extra
from rotor_gym.validation import real_number

__all__ = ["RayOptions", "execute_local", "execute_ray", "ray_module"]

Sink = Callable[[Cell, dict[str, Any]], None]


@dataclass(frozen=True)
class RayOptions:
    """How cells run on Ray.

    Attributes
    ----------
    address : str, optional
        Cluster address (``"auto"``, ``"host:6379"``, ``"ray://host:10001"``); ``None``
        starts a local Ray (or uses an initialised one).
    num_cpus : float
        CPUs reserved per task (a cell is single-threaded: 1).
    num_gpus : float
        GPUs per task (cells do not use one: 0).
    memory : int, optional
        Memory reserved per task [bytes].
    resources : dict
        Custom resources per task, e.g. ``{"rotor": 1}`` to pin cells to tagged nodes.
    max_retries : int
        Retries of a task whose worker died (node lost, out of memory); an exception
        raised by the cell itself is deterministic and not retried.
    runtime_env : dict, optional
        Ray runtime environment of the job (or of every task, if Ray was initialised
        before), e.g. ``{"pip": ["rotor-gym"]}`` or ``{"working_dir": "."}`` for nodes
        that lack the package.
    connect_timeout : float
        Seconds to reach a cluster at ``address`` before giving up.
    """

    address: str | None = None
    num_cpus: float = 1.0
    num_gpus: float = 0.0
    memory: int | None = None
    resources: dict[str, float] = field(default_factory=dict)
    max_retries: int = 3
    runtime_env: dict[str, Any] | None = None
    connect_timeout: float = 20.0

    def __post_init__(self) -> None:
        if self.address is not None and (not isinstance(self.address, str) or not self.address):
            raise ValueError(f"ray address must be a non-empty string, got {self.address!r}")
        real_number("ray num_cpus", self.num_cpus, nonneg=True)
        real_number("ray num_gpus", self.num_gpus, nonneg=True)
        if self.memory is not None and (
            isinstance(self.memory, bool) or not isinstance(self.memory, int) or self.memory <= 0
        ):
            raise ValueError(f"ray memory must be a positive integer [bytes], got {self.memory!r}")
        if not isinstance(self.resources, Mapping):
            raise ValueError(f"ray resources must be a mapping, got {self.resources!r}")
        for k, v in self.resources.items():
            if not isinstance(k, str) or not k:
                raise ValueError(f"ray resources: names must be non-empty strings, got {k!r}")
            real_number(f"ray resources[{k!r}]", v, positive=True)
        if (
            isinstance(self.max_retries, bool)
            or not isinstance(self.max_retries, int)
            or self.max_retries < 0
        ):
            raise ValueError(f"ray max_retries must be an integer >= 0, got {self.max_retries!r}")
        if self.runtime_env is not None and not isinstance(self.runtime_env, Mapping):
            raise ValueError(f"ray runtime_env must be a mapping, got {self.runtime_env!r}")
        real_number("ray connect_timeout", self.connect_timeout, positive=True)

    def task_options(self, with_runtime_env: bool = True) -> dict[str, Any]:
        """Keyword arguments of ``remote_function.options(...)`` (``with_runtime_env``:
        include the runtime environment, for a Ray initialised elsewhere)."""
        opts: dict[str, Any] = {
            "num_cpus": self.num_cpus,
            "num_gpus": self.num_gpus,
            "max_retries": self.max_retries,
            "retry_exceptions": False,
        }
        if self.memory is not None:
            opts["memory"] = self.memory
        if self.resources:
            opts["resources"] = dict(self.resources)
        if with_runtime_env and self.runtime_env is not None:
            opts["runtime_env"] = dict(self.runtime_env)
        return opts


def ray_module() -> Any:
    """``import ray``, or a :class:`~rotor_gym.extras.MissingExtraError` (an
    ``ImportError``) that names the extra to install."""
    with requires_extra("the ablation's Ray backend"):
        import ray
    return ray


def execute_local(pending: list[Cell], jobs: int, sink: Sink, bar: Any) -> None:
    """Run the cells in-process (``jobs == 1``) or in a pool of ``jobs`` processes."""
    if jobs == 1 or len(pending) <= 1:
        for cell in pending:
            sink(cell, run_cell(cell.spec))
            bar.update(1)
        return
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    with ProcessPoolExecutor(min(jobs, len(pending)), mp_context=mp.get_context(method)) as pool:
        futures = {pool.submit(run_cell, c.spec): c for c in pending}
        todo = set(futures)
        while todo:
            done, todo = wait(todo, return_when=FIRST_COMPLETED)
            for f in done:
                sink(futures[f], f.result())
                bar.update(1)


def _head_endpoint(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of an explicit address; ``None`` for ``"auto"``/``"local"``."""
    if address in ("auto", "local"):
        return None
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        port = parts.port
    except ValueError:
        port = None
    if not parts.hostname or port is None:
        raise ValueError(
            f"ray address {address!r} must be 'auto', 'host:port' or 'ray://host:port'"
        )
    return parts.hostname, port


def _connect(ray: Any, options: RayOptions) -> None:
    """``ray.init(address=...)`` that fails within ``connect_timeout`` seconds."""
    address = options.address
    assert address is not None
    timeout = float(options.connect_timeout)
    endpoint = _head_endpoint(address)
    if endpoint is not None:
        try:
            socket.create_connection(endpoint, timeout=timeout).close()
        except OSError as exc:
            raise ConnectionError(
                f"cannot reach the Ray cluster at {address!r} ({exc}); is the head node "
                "running (`ray start --head`) and the port open?"
            ) from None
    errors: list[BaseException] = []

    def init() -> None:
        try:
            ray.init(address=address, log_to_driver=False, runtime_env=options.runtime_env)
        except BaseException as exc:  # handed to the caller below
            errors.append(exc)

    thread = threading.Thread(target=init, name="ray-connect", daemon=True)
    thread.start()
    thread.join(timeout)
    if thread.is_alive():
        raise ConnectionError(
            f"connecting to the Ray cluster at {address!r} did not finish within "
            f"{timeout:g} s (is it a Ray head node?)"
        )
    if errors:
        raise ConnectionError(
            f"cannot connect to the Ray cluster at {address!r}: {errors[0]}"
        ) from errors[0]


def _check_feasible(ray: Any, options: RayOptions) -> None:
    total = ray.cluster_resources()
    wanted = {"CPU": options.num_cpus, "GPU": options.num_gpus, **options.resources}
    short = {k: v for k, v in wanted.items() if v > 0 and total.get(k, 0.0) < v}
    if short:
        warnings.warn(
            f"no Ray node offers the per-task resources {short} (cluster: {total}); the "
            "tasks wait until such a node joins",
            RuntimeWarning,
            stacklevel=3,
        )


def execute_ray(
    pending: list[Cell], jobs: int | None, options: RayOptions, sink: Sink, bar: Any
) -> None:
    """Run the cells as Ray tasks, at most ``jobs`` in flight (``None``: all at once)."""
    ray = ray_module()
    started = False
    if not ray.is_initialized():
        if options.address is None:
            ray.init(
                num_cpus=jobs,
                include_dashboard=False,
                log_to_driver=False,
                runtime_env=options.runtime_env,
            )
        else:
            _connect(ray, options)
        started = True
    try:
        _check_feasible(ray, options)
        remote = ray.remote(run_cell).options(**options.task_options(not started))
        queue = list(pending)
        limit = len(queue) if jobs is None else max(1, int(jobs))
        refs: dict[Any, Cell] = {}
        while queue or refs:
            while queue and len(refs) < limit:
                cell = queue.pop(0)
                refs[remote.remote(cell.spec)] = cell
            done, _ = ray.wait(list(refs), num_returns=1)
            for r in done:
                sink(refs.pop(r), ray.get(r))
                bar.update(1)
    finally:
        if started:
            ray.shutdown()
