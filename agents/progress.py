"""Progress bars of the long-running commands: drawn on a terminal, silent in a pipe.

One mechanism for every ``rotor-gym`` subcommand and the library calls behind them: a
tqdm bar on standard error, shown only when standard error is a terminal (a pipe, a
file or a captured stream gets nothing, so logs and redirected output stay clean).
Without tqdm (the core install) there is no bar unless one is asked for explicitly
(``enabled=True``: an error naming the extra).

>>> with progress(3, "scenarios", unit="scenario") as bar:  # doctest: +SKIP
...     for _ in range(3):
...         bar.update()

What a command prints on standard output goes through :meth:`ProgressBar.echo` while a
bar is shown, so the bar is redrawn below the text and never mixes with it.
"""

from __future__ import annotations

import functools
import importlib.util
import sys
from types import TracebackType
from typing import Any, TextIO

from rotor_gym.extras import requires_extra

__all__ = ["ProgressBar", "is_terminal", "progress"]


def is_terminal(stream: Any = None) -> bool:
    """Whether ``stream`` (default: the current ``sys.stderr``) is an interactive terminal.

    Any object with an ``isatty()`` method that returns ``True`` counts; a closed or
    detached stream, or one without ``isatty``, does not.
    """
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    if isatty is None:
        return False
    try:
        return bool(isatty())
    except (ValueError, OSError):  # closed or detached
        return False


class ProgressBar:
    """A progress bar, or nothing (in a pipe, with ``enabled=False``, without tqdm).

    Made by :func:`progress`; a context manager that closes the bar on exit.
    """

    def __init__(self, bar: Any | None) -> None:
        self._bar = bar

    @property
    def active(self) -> bool:
        """Whether a bar is drawn."""
        return self._bar is not None

    def update(self, n: int = 1) -> None:
        """Count ``n`` more finished units."""
        if self._bar is not None:
            self._bar.update(n)

    def describe(self, text: str) -> None:
        """Replace the bar's label (e.g. the stage a command is in)."""
        if self._bar is not None:
            self._bar.set_description_str(text)

    def echo(self, text: str) -> None:
        """Print ``text`` on standard output (the bar, if any, redrawn after it)."""
        if self._bar is None:
            print(text, flush=True)
            return
        self._bar.clear()
        print(text, flush=True)
        self._bar.refresh()

    def close(self) -> None:
        """Remove the bar from the terminal (idempotent)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


@functools.cache
def _without_monitor(tqdm: type) -> type:
    """``tqdm`` without its monitor thread (the harness forks workers while a bar shows)."""

    class Bar(tqdm):
        monitor_interval = 0

    return Bar


def progress(
    total: int | None,
    desc: str,
    *,
    unit: str = "it",
    enabled: bool | None = None,
    file: TextIO | None = None,
) -> ProgressBar:
    """A progress bar over ``total`` units, labelled ``desc``.

    Parameters
    ----------
    total : int or None
        Number of units (``None``: a counter without a percentage).
    desc : str
        Label shown before the bar.
    unit : str
        Name of one unit (``"scenario"``, ``"cell"``, ...).
    enabled : bool, optional
        ``None`` (default): a bar only if ``file`` is a terminal (:func:`is_terminal`);
        ``True``: a bar on ``file`` whatever it is; ``False``: no bar.
    file : text stream, optional
        Where the bar is drawn (default: the current ``sys.stderr``).

    Returns
    -------
    ProgressBar
        Inactive (every method a no-op but :meth:`~ProgressBar.echo`) when disabled, and
        with ``enabled=None`` when tqdm is not installed.

    Raises
    ------
    ValueError
        If ``total`` is negative or not an integer.
    TypeError
        If ``enabled`` is not a bool or ``None``.
    rotor_gym.extras.MissingExtraError
        With ``enabled=True`` when tqdm is not installed (it names the extra).
    """
    if total is not None and (isinstance(total, bool) or not isinstance(total, int) or total < 0):
        raise ValueError(f"total must be an integer >= 0 or None, got {total!r}")
    if enabled is not None and not isinstance(enabled, bool):
        raise TypeError(f"enabled must be True, False or None, got {enabled!r}")
    stream = sys.stderr if file is None else file
    if enabled is None:  # on a terminal, if tqdm is there (the core install has none)
        if not is_terminal(stream) or importlib.util.find_spec("tqdm") is None:
            return ProgressBar(None)
    elif not enabled:
        return ProgressBar(None)
    with requires_extra(f"the progress bar of {desc!r} (or pass progress=False)"):
        from tqdm import tqdm
    bar = _without_monitor(tqdm)(
        total=total,
        desc=desc,
        unit=unit,
        file=stream,
        leave=False,  # the command's own output follows; the bar is removed when done
        dynamic_ncols=True,
    )
    return ProgressBar(bar)
