"""Optional dependencies: which pip extra brings which module.

The core install (``pip install -e .`` in a clone) is the env, the model and the observers:
gymnasium, numpy, scipy, cvxpy, clarabel, numba. The rest comes with extras (``pyproject.toml``):
``[agents]`` (torch, stable-baselines3, tensorboard, tqdm, rich, pyyaml), ``[render]``
(pygame), ``[plots]`` (matplotlib), ``[ray]``, ``[control]`` (python-control),
``[all]`` and ``[dev]``.

Every import of an optional module sits in a :func:`requires_extra` block (or a module
checks up front with :func:`require`), so a missing one raises :class:`MissingExtraError`
naming the extra to install::

    with requires_extra("rendering"):
        import pygame
"""

from __future__ import annotations

import importlib.util
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["EXTRAS", "MissingExtraError", "require", "requires_extra"]

#: Top-level module name -> the extra of ``pyproject.toml`` that installs it.
EXTRAS: dict[str, str] = {
    "torch": "agents",
    "stable_baselines3": "agents",
    "tensorboard": "agents",
    "tqdm": "agents",
    "rich": "agents",
    "yaml": "agents",
    "pygame": "render",
    "matplotlib": "plots",
    "ray": "ray",
    "control": "control",
}


class MissingExtraError(ModuleNotFoundError):
    """An optional module is not installed; the message says which extra brings it.

    A :class:`ModuleNotFoundError` (so ``except ImportError`` still catches it) with
    ``name`` (the missing module) and ``extra`` (the extra to install).
    """

    def __init__(self, module: str, extra: str, purpose: str) -> None:
        super().__init__(
            f"{purpose} needs {module!r}, which is in the optional extra [{extra}]: "
            f"pip install 'rotor-gym[{extra}]'  (or 'rotor-gym[all]')",
            name=module,
        )
        self.extra = extra


@contextmanager
def requires_extra(purpose: str) -> Iterator[None]:
    """Turn a missing optional module inside the block into :class:`MissingExtraError`.

    Parameters
    ----------
    purpose : str
        What needs the module, for the message (e.g. ``"training an agent"``).

    Raises
    ------
    MissingExtraError
        If the block raises :class:`ModuleNotFoundError` for a module listed in
        :data:`EXTRAS`. Any other import error passes through unchanged.
    """
    try:
        yield
    except MissingExtraError:
        raise
    except ModuleNotFoundError as exc:
        module = (exc.name or "").split(".")[0]
        if module not in EXTRAS:
            raise
        raise MissingExtraError(module, EXTRAS[module], purpose) from exc


def require(purpose: str, *modules: str) -> None:
    """Check that optional modules are installed, without importing them.

    For modules that import heavy dependencies (torch) only inside functions but cannot
    work without them: they fail at import time with the extra to install.

    Parameters
    ----------
    purpose : str
        What needs the modules, for the message.
    *modules : str
        Top-level module names, each a key of :data:`EXTRAS`.

    Raises
    ------
    ValueError
        If a name is not a key of :data:`EXTRAS` (nothing is checked).
    MissingExtraError
        For the first module that is not installed.
    """
    unknown = [m for m in modules if m not in EXTRAS]
    if unknown:
        raise ValueError(f"modules {unknown} are not optional dependencies ({sorted(EXTRAS)})")
    for module in modules:
        if importlib.util.find_spec(module) is None:
            raise MissingExtraError(module, EXTRAS[module], purpose)
