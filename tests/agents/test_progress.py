"""Progress bars: on a terminal (stderr), silent in a pipe, stdout unchanged either way."""

from __future__ import annotations

import io
import json
import re
import sys
from pathlib import Path
from typing import Any

import pytest

import agents.evaluation as evaluation
from agents.baselines import OpenLoopController
from agents.cli import main
from agents.progress import ProgressBar, is_terminal, progress
from agents.scenarios import make_suite
from rotor_gym.extras import MissingExtraError

ROOT = Path(__file__).resolve().parents[2]

SHORT = make_suite(
    "short",
    [
        {"name": f"rest-w{w}", "omega_ref": w, "horizon": 1.0, "t_transient": 0.5}
        for w in (2.5, 3.5, 5.0)
    ],
)


class FakeTTY(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def tty_stderr(monkeypatch: pytest.MonkeyPatch) -> FakeTTY:
    """``sys.stderr`` replaced by a fake terminal (stdout stays captured, not a TTY).

    Called in the test body: pytest sets its own capture streams when the test's call
    phase starts, after the fixtures.
    """
    fake = FakeTTY()
    monkeypatch.setattr(sys, "stderr", fake)
    return fake


# ------------------------------------------------------------------ the helper
def test_is_terminal() -> None:
    assert is_terminal(FakeTTY())
    assert not is_terminal(io.StringIO())
    assert not is_terminal(object())  # no isatty at all
    closed = io.StringIO()
    closed.close()
    assert not is_terminal(closed)


def test_a_pipe_gets_nothing_a_terminal_gets_the_bar() -> None:
    pipe, tty = io.StringIO(), FakeTTY()
    for stream in (pipe, tty):
        with progress(4, "stage", unit="run", file=stream) as bar:
            assert bar.active is (stream is tty)
            for _ in range(4):
                bar.update()
            bar.describe("later stage")
    assert pipe.getvalue() == ""
    assert "stage" in tty.getvalue() and "run" in tty.getvalue()


def test_enabled_overrides_the_terminal_check() -> None:
    tty, pipe = FakeTTY(), io.StringIO()
    with progress(1, "off", enabled=False, file=tty) as bar:
        assert not bar.active
        bar.update()
    assert tty.getvalue() == ""
    with progress(1, "forced", enabled=True, file=pipe) as bar:
        assert bar.active
    assert "forced" in pipe.getvalue()


def test_echo_writes_stdout_unchanged(capsys: pytest.CaptureFixture[str]) -> None:
    tty = FakeTTY()
    for stream in (io.StringIO(), tty):
        with progress(2, "rows", file=stream) as bar:
            bar.echo("| a | 1.25 |")
            bar.update()
    out = capsys.readouterr().out
    assert out == "| a | 1.25 |\n| a | 1.25 |\n"
    assert "rows" in tty.getvalue()


def test_bad_arguments_raise_naming_them() -> None:
    with pytest.raises(ValueError, match="total must be an integer >= 0 or None, got -1"):
        progress(-1, "x")
    with pytest.raises(ValueError, match="total must be an integer"):
        progress(2.5, "x")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="enabled must be True, False or None, got 'yes'"):
        progress(1, "x", enabled="yes")  # type: ignore[arg-type]


def test_without_tqdm(monkeypatch: pytest.MonkeyPatch) -> None:
    """The core install has no tqdm: no bar on a terminal; asked for one, an error."""
    monkeypatch.setitem(sys.modules, "tqdm", None)
    tty = FakeTTY()
    with progress(1, "x", file=tty) as bar:
        assert not bar.active
        bar.update()
    assert tty.getvalue() == ""
    with pytest.raises(MissingExtraError, match=r"pip install 'rotor-gym\[agents\]'"):
        progress(1, "x", enabled=True, file=tty)


# ------------------------------------------------------------------ the harness
class _Recorder(ProgressBar):
    made: list[_Recorder] = []

    def __init__(self, total: int | None, desc: str, **kw: Any) -> None:
        super().__init__(None)
        self.total, self.desc, self.kw, self.count = total, desc, kw, 0
        _Recorder.made.append(self)

    def update(self, n: int = 1) -> None:
        self.count += n


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_evaluate_counts_every_scenario_in_this_process(
    n_jobs: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    _Recorder.made = []
    monkeypatch.setattr(evaluation, "progress_bar", _Recorder)
    res = evaluate_short(n_jobs, progress=None)
    (bar,) = _Recorder.made
    assert bar.total == bar.count == len(SHORT.scenarios) == len(res.results)
    assert bar.kw["enabled"] is None
    assert bar.desc == "OpenLoopController on short (rest-w2.5, rest-w3.5, rest-w5.0)"
    assert [r.scenario.name for r in res.results] == SHORT.names  # suite order kept


def evaluate_short(n_jobs: int, **kw: Any) -> evaluation.EvaluationResult:
    return evaluation.evaluate(OpenLoopController(), SHORT, record=False, n_jobs=n_jobs, **kw)


def test_evaluate_progress_on_a_terminal_only(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = tty_stderr(monkeypatch)
    quiet = evaluate_short(2)  # default: no bar
    assert fake.getvalue() == ""
    shown = evaluate_short(2, progress=None)
    assert "OpenLoopController on short" in fake.getvalue()
    assert shown.to_dict()["aggregate"] == quiet.to_dict()["aggregate"]
    with pytest.raises(TypeError, match="progress must be True, False or None"):
        evaluate_short(1, progress=1)


# ------------------------------------------------------------------ the commands
def _suite_file(tmp_path: Path) -> Path:
    path = tmp_path / "short.json"
    scenarios = [{"name": s.name, "omega_ref": s.omega_ref} for s in SHORT.scenarios]
    defaults = {"horizon": 1.0, "t_transient": 0.5}
    path.write_text(json.dumps({"name": "short", "defaults": defaults, "scenarios": scenarios}))
    return path


def test_evaluate_command_stdout_is_the_same_on_a_terminal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    argv = ["evaluate", "--policy", "open-loop", "--suite", str(_suite_file(tmp_path)),
            "--no-plots", "--jobs", "2", "--out", str(tmp_path / "e")]  # fmt: skip
    assert main(argv) == 0
    piped = capsys.readouterr()
    assert piped.err == ""  # a pipe (here: a captured stream) gets no bar
    fake = FakeTTY()
    monkeypatch.setattr(sys, "stderr", fake)
    assert main(argv) == 0
    on_tty = capsys.readouterr()

    def numbers(out: str) -> str:  # the wall times vary from run to run
        return re.sub(r"in \d+(\.\d+)? (s|min)", "in <t>", out)

    assert numbers(on_tty.out) == numbers(piped.out)  # the numbers are unchanged
    assert numbers(piped.out) != piped.out  # (the timing was there and was masked)
    assert "| nothing (constant u*) |" in on_tty.out
    bars = fake.getvalue()
    assert "open-loop on short (rest-w2.5, rest-w3.5, rest-w5.0)" in bars
    assert "scenario" in bars


def test_n_jobs_is_a_deprecated_alias_of_jobs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from agents.cli import build_parser

    ns = build_parser().parse_args(["evaluate", "--policy", "lqi", "--out", "x", "--n-jobs", "3"])
    assert ns.jobs == 3
    assert "warning: --n-jobs is deprecated; use --jobs" in capsys.readouterr().err
    ns = build_parser().parse_args(["evaluate", "--policy", "lqi", "--out", "x"])
    assert ns.jobs == 1 and not hasattr(ns, "n_jobs")
    with pytest.raises(SystemExit):
        build_parser().parse_args(["evaluate", "--out", "x", "--n-jobs", "0"])
    assert "expected an integer >= 1, got 0" in capsys.readouterr().err


def test_bench_env_bar_on_stderr_only(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    fake = tty_stderr(monkeypatch)
    assert main(["bench", "env", "--steps", "200", "--rounds", "1"]) == 0
    out = capsys.readouterr().out
    assert "ratio RotorFriction-v0 / Pendulum-v1 = " in out
    assert "\r" not in out
    assert "bench env" in fake.getvalue()


def test_bench_vector_bar_on_stderr_rows_on_stdout(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    fake = tty_stderr(monkeypatch)
    argv = ["bench", "vector", "--sizes", "1", "--windows", "1", "--window", "0.002"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "\r" not in out
    from agents.cli.bench_vector import IMPLEMENTATIONS, WORKLOADS

    # one line per implementation and workload
    assert out.count("N=    1:") == len(IMPLEMENTATIONS) * len(WORKLOADS)
    assert "| native vector env | random | 1 |" in out
    assert "bench vector" in fake.getvalue()


@pytest.mark.slow  # the LMI design and three figures: several seconds
def test_reproduce_paper_bar(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fake = tty_stderr(monkeypatch)
    argv = ["reproduce-paper", "--t-final", "10.2", "--dt", "0.05", "--substeps", "2"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    assert "bound held at every sample" in capsys.readouterr().out
    assert "reproduce-paper" in fake.getvalue()
    assert (tmp_path / "fig6_error.png").is_file()


def test_ablation_bar_on_a_terminal_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    grid = {
        "name": "bar-v1",
        "version": 1,
        "run": {"dt": 0.01, "horizon": 0.3, "t_transient": 0.1, "tolerance": 0.5,
                "seeds": [0], "x0_hat": [3.0, 3.0, 3.0],
                "open_loop": {"u": 2.0, "x0": [0.0, 0.0, 0.0]},
                "closed_loop": {"omega_ref": 3.5, "x0": [0.0, 0.0, 0.0]}},
        "observers": {"oracle": {}},
        "conditions": {"nominal": {}, "noise": {"encoder_noise_std": 0.001}},
    }  # fmt: skip
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(grid))
    argv = ["ablation", "--grid", str(path), "--jobs", "1", "--no-plots", "--force"]
    assert main([*argv, "--out", str(tmp_path / "a")]) == 0
    assert capsys.readouterr().err == ""
    fake = FakeTTY()
    monkeypatch.setattr(sys, "stderr", fake)
    assert main([*argv, "--out", str(tmp_path / "b")]) == 0
    assert "ablation bar-v1" in fake.getvalue() and "cell" in fake.getvalue()
    fake.seek(0)
    fake.truncate()
    assert main([*argv, "--out", str(tmp_path / "c"), "--no-progress"]) == 0
    assert fake.getvalue() == ""


@pytest.mark.parametrize(
    ("stdout_tty", "stderr_tty", "flag", "expected"),
    [
        (True, True, [], True),
        (True, True, ["--no-progress"], False),
        (False, True, [], False),  # SB3's bar draws on stdout: not into a pipe
        (True, False, [], False),
    ],
)
def test_train_shows_sb3_bar_only_on_a_terminal(
    stdout_tty: bool, stderr_tty: bool, flag: list[str], expected: bool,
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    pytest.importorskip("torch")
    import agents.training

    seen: dict[str, Any] = {}

    class _Done:
        num_timesteps, wall_time, resumed_from, final_model, parity = 0, 0.0, None, "x", None

    def fake_train(*args: Any, **kwargs: Any) -> _Done:
        seen.update(kwargs)
        return _Done()

    monkeypatch.setattr(agents.training, "train", fake_train)
    monkeypatch.setattr(sys, "stdout", FakeTTY() if stdout_tty else io.StringIO())
    monkeypatch.setattr(sys, "stderr", FakeTTY() if stderr_tty else io.StringIO())
    assert main(["train", "--out", str(tmp_path / "run"), *flag]) == 0
    assert seen["progress_bar"] is expected


@pytest.mark.slow
def test_demo_bars_on_a_terminal(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fake = tty_stderr(monkeypatch)
    assert main(["demo", "--out", str(tmp_path), "--jobs", "2"]) == 0
    out = capsys.readouterr().out
    assert "\r" not in out
    bars = fake.getvalue()
    assert "open loop: exact run" in bars
    assert "LQI on x_hat on default-v1 (5 paper-* scenarios)" in bars


@pytest.mark.slow  # a (short) training run
def test_bench_training_bar(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("torch")
    fake = tty_stderr(monkeypatch)
    argv = ["bench", "training", "--seeds", "0", "--max-steps", "64", "--no-cartpole"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "median time to parity" in out and "\r" not in out
    assert "bench training" in fake.getvalue()
