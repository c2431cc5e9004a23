"""The ``rotor-gym`` command (agents.cli): help, bad input, a fast run, pipe output."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from agents.cli import COMMANDS, build_parser, main

ROOT = Path(__file__).resolve().parents[2]
SUBCOMMANDS = [name.split() for name in COMMANDS]


def _help(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


def test_top_level_help_lists_every_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    out = _help(capsys)
    for name in ("demo", "reproduce-paper", "train", "evaluate", "ablation", "bench"):
        assert f"\n    {name}" in out
    assert "examples:" in out


@pytest.mark.parametrize("argv", SUBCOMMANDS, ids=[" ".join(a) for a in SUBCOMMANDS])
def test_subcommand_help_shows_defaults_and_examples(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    out = _help(capsys, *argv)
    assert out.startswith(f"usage: rotor-gym {' '.join(argv)}")
    assert "(default: " in out
    assert "examples:" in out
    examples = out.split("examples:", 1)[1]
    assert f"rotor-gym {' '.join(argv)}" in examples
    # the description is whole sentences: its first paragraph ends with a full stop
    description = out.split("\n\n", 2)[1]
    assert description.rstrip().endswith("."), description


def test_help_texts_name_the_current_options(capsys: pytest.CaptureFixture[str]) -> None:
    """Every option in an example exists (examples do not rot when options change)."""
    parser = build_parser()
    for argv in SUBCOMMANDS:
        out = _help(capsys, *argv)
        examples = out.split("examples:", 1)[1].replace("\\\n", " ")
        for line in examples.splitlines():
            line = line.split("#", 1)[0].strip()
            if not line.startswith("rotor-gym "):
                continue
            ns = parser.parse_args(line.split()[1:])  # SystemExit(2) on an unknown option
            assert ns._run is not None


#: Prints every subcommand's --help (COLUMNS=80) as JSON, with every optional module hidden.
_HELP_ON_CORE = """
import contextlib, importlib.abc, io, json, sys
from rotor_gym.extras import EXTRAS

class NotInstalled(importlib.abc.MetaPathFinder):  # as on the core install
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in EXTRAS:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, NotInstalled())
from agents.cli import COMMANDS, main
texts = {}
for name in ["", "bench", *COMMANDS]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        try:
            main([*name.split(), "--help"])
        except SystemExit as exc:
            assert exc.code == 0, (name, exc.code)
    texts[name] = buf.getvalue()
assert not set(EXTRAS) & set(sys.modules), set(EXTRAS) & set(sys.modules)
print(json.dumps(texts))
"""


def _constant_names() -> set[str]:
    """Every module-level ALL-CAPS name of the three packages (``CASES``, ``SWEEPS``, ...)."""
    found: set[str] = set()
    for package in ("rotor_gym", "observers", "agents"):
        for path in (ROOT / package).rglob("*.py"):
            text = path.read_text(encoding="utf-8")
            found |= set(re.findall(r"^_?([A-Z][A-Z0-9_]{2,})\s*(?::[^=\n]*)?=", text, re.M))
    return found


def _metavars() -> set[str]:
    """The placeholders of every option (``DIR``, ``NAME``, ``KEY:VALUE``, ...)."""
    import argparse

    found: set[str] = set()
    parsers = [build_parser()]
    while parsers:
        parser = parsers.pop()
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                parsers.extend(action.choices.values())
            if isinstance(action.metavar, str):
                found |= set(re.findall(r"[A-Z][A-Z0-9_]+", action.metavar))
    return found


def test_every_help_runs_on_the_core_install_and_speaks_to_users() -> None:
    """Each --help works without any extra, names no internal constant, fits 80 columns."""
    proc = subprocess.run(
        [sys.executable, "-c", _HELP_ON_CORE],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
        env={**os.environ, "COLUMNS": "80"},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    texts = json.loads(proc.stdout)
    assert set(texts) == {"", "bench", *COMMANDS}
    constants = _constant_names() - _metavars()  # e.g. --policy NAME is a placeholder
    assert {"CASES", "IMPLEMENTATIONS", "SWEEPS", "POLICY_ENVS"} <= constants  # the scan works
    for name, text in texts.items():
        assert text.startswith(f"usage: rotor-gym {name}".rstrip()), name
        words = set(re.findall(r"\b[A-Z][A-Z0-9_]{2,}\b", text))
        assert not words & constants, (name, sorted(words & constants))
        assert "``" not in text and ":mod:" not in text and ":class:" not in text, name
        for line in text.splitlines():
            assert len(line) <= 80, (name, line)


def test_help_prose_is_refilled_to_the_terminal(capsys: pytest.CaptureFixture[str]) -> None:
    """Narrow terminals get whole words per line, list items with a hanging indent."""
    parser = build_parser()
    import argparse

    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    demo = sub.choices["demo"]
    os.environ["COLUMNS"] = "50"
    try:
        text = demo.format_help()
    finally:
        del os.environ["COLUMNS"]
    prose = text.split("examples:")[0]
    assert all(len(line) <= 50 for line in prose.splitlines()), prose
    assert "\n1. Open loop" in prose and "\n   disc stick-slips" in prose  # hanging indent
    assert "ppo-\n" not in prose and "set-\n" not in prose  # hyphenated words kept whole


def test_train_offers_exactly_the_configured_algorithms() -> None:
    pytest.importorskip("torch")
    from importlib import resources

    from agents.cli.train import ALGOS
    from agents.zoo import ALGOS as BUILT
    from agents.zoo import CONFIGURED_ALGOS

    assert ALGOS == CONFIGURED_ALGOS
    shipped = sorted(
        f.name.removesuffix(".yml")
        for f in (resources.files("agents") / "hyperparams").iterdir()
        if f.name.endswith(".yml")
    )
    assert sorted(CONFIGURED_ALGOS) == shipped
    assert set(CONFIGURED_ALGOS) <= set(BUILT)


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["demo", "--jobs", "0"], "--jobs: expected an integer >= 1, got 0"),
        (["bench", "env", "--steps", "ten"], "--steps: expected an integer >= 1, got 'ten'"),
        (["bench", "vector", "--window", "-1"], "--window: expected a finite number > 0"),
        (["reproduce-paper", "--dt", "nan"], "--dt: expected a finite number > 0, got nan"),
        (["train", "--algo", "dqn", "--out", "x"], "argument --algo: invalid choice: 'dqn'"),
        (["train", "--out", "x", "-p", "gamma"], "expected KEY:VALUE, got 'gamma'"),
        (["evaluate", "--policy", "pid", "--out", "x"], "argument --policy: invalid choice"),
        (["bench"], "the following arguments are required: BENCH"),
        ([], "the following arguments are required: COMMAND"),
    ],
)
def test_bad_arguments_exit_2_naming_the_argument(
    argv: list[str], fragment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert fragment in capsys.readouterr().err


def test_reproduce_paper_needs_the_summary_window(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "p"
    assert main(["reproduce-paper", "--t-final", "5", "--out", str(out)]) == 2
    assert "--t-final must be more than 10 s" in capsys.readouterr().err
    assert not out.exists()


def test_evaluate_without_policy_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["evaluate", "--out", str(tmp_path / "e")]) == 2
    assert "give at least one --policy or --load" in capsys.readouterr().err
    assert not (tmp_path / "e").exists()


def test_train_into_an_existing_run_says_resume(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text("{}")
    assert main(["train", "--out", str(run)]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and "resume=True" not in err
    assert sorted(p.name for p in run.iterdir()) == ["config.json"]


def test_bench_env_quick(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bench.json"
    assert main(["bench", "env", "--quick", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    assert "ratio RotorFriction-v0 / Pendulum-v1 = " in out
    res = json.loads(path.read_text())
    assert res["rounds"] == 2 and res["steps"] == 2000
    assert res["ratio"] > 0
    assert res["max_state_error_paper_run"] <= 1e-6  # docs/benchmarks.md: 7.0e-8


def test_evaluate_table_to_a_pipe_is_not_truncated(tmp_path: Path) -> None:
    """Printed to a pipe (not a terminal), the table keeps whole scenario names."""
    proc = subprocess.run(
        [sys.executable, "-m", "agents.cli", "evaluate", "--policy", "open-loop",
         "--scenarios", "paper-w3.5", "--no-plots", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
        env={**os.environ, "COLUMNS": "40"},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # no progress bar into a pipe
    assert "| paper-w3.5 |" in proc.stdout
    assert "…" not in proc.stdout
    assert (tmp_path / "summary.md").is_file()


def test_console_script_is_installed() -> None:
    """``pip install`` puts ``rotor-gym`` beside the interpreter (pyproject [project.scripts])."""
    exe = Path(sys.executable).parent / "rotor-gym"
    if not exe.exists():
        exe = Path(shutil.which("rotor-gym") or "rotor-gym")
    proc = subprocess.run([str(exe), "--version"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("rotor-gym ")


def test_bench_vector_quick(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "vector.json"
    argv = ["bench", "vector", "--quick", "--sizes", "1", "8", "--window", "0.005"]
    assert main([*argv, "--out", str(path)]) == 0
    out = capsys.readouterr().out
    assert "| native vector env | random | 8 |" in out
    res = json.loads(path.read_text())
    assert res["windows"] == 6
    rows = {(r["impl"], r["workload"], r["num_envs"]): r for r in res["rows"]}
    from agents.cli.bench_vector import IMPLEMENTATIONS, WORKLOADS

    assert set(rows) == {(i, w, n) for i in IMPLEMENTATIONS for w in WORKLOADS for n in (1, 8)}
    assert all(r["ratio_vs_pendulum"] > 0 for r in rows.values())


@pytest.mark.slow
def test_demo_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The README's main job: figures, summaries and the paper's open-loop figures."""
    out = tmp_path / "main"
    assert main(["demo", "--out", str(out), "--jobs", "1"]) == 0
    printed = capsys.readouterr().out
    assert "LQI baseline: 5/5 scenarios stick-slip free and settled." in printed
    ol = json.loads((out / "open_loop.json").read_text())
    # docs/benchmarks.md: 15.6 %, 4.47 s, 7.0e-8
    assert ol["stuck_fraction_after_10s"] == pytest.approx(0.156, abs=1e-3)
    assert ol["stick_slip_period_s"] == pytest.approx(4.47, abs=0.01)
    assert ol["max_state_error_vs_reference"] < 1e-6
    for name in ("open_loop.png", "summary.md", "summary.json", "baseline_overview.png"):
        assert (out / name).is_file(), name


def test_missing_extra_in_an_option_is_an_argument_error(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "yaml", None)  # as on the core install
    with pytest.raises(SystemExit) as exc:
        main(["train", "--out", "x", "-p", "gamma:0.9"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument -p/--param: rotor-gym train needs 'yaml'" in err
    assert "pip install 'rotor-gym[agents]'" in err


def test_missing_extra_of_a_subcommand_is_an_error_not_a_traceback(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert main(["demo", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rotor-gym demo: error: rotor-gym demo needs 'matplotlib'")
    assert not (tmp_path / "d").exists()  # checked before anything is written


def test_scripts_are_thin_wrappers() -> None:
    """Each script of scripts/ runs the matching subcommand (``--help`` of the same parser)."""
    wrappers = {
        "main.py": "demo",
        "reproduce_paper.py": "reproduce-paper",
        "train.py": "train",
        "evaluate.py": "evaluate",
        "ablation.py": "ablation",
        "bench_env.py": "bench env",
        "bench_vector.py": "bench vector",
    }
    for script, command in wrappers.items():
        proc = subprocess.run(
            [sys.executable, str(ROOT / "scripts" / script), "--help"],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert proc.returncode == 0, (script, proc.stderr)
        assert proc.stdout.startswith(f"usage: rotor-gym {command}"), script


_TINY_TRAIN = [
    "--algo", "ppo", "--env", "RotorFrictionState-v0", "--no-eval", "--no-tensorboard",
    "--no-progress", "-p", "n_envs:2", "-p", "n_steps:64", "-p", "batch_size:64",
    "-p", "n_epochs:1", "-p", "checkpoint_freq:128", "-p", "env_kwargs:{horizon: 1.0}",
]  # fmt: skip


def test_one_writer_per_run_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A second ``train`` (new run or ``--resume``) on a folder another process trains in
    exits 2 at once, naming the folder and the holder's pid; after ``kill -9`` of the
    holder the run resumes."""
    import signal
    import time

    pytest.importorskip("torch")
    run = tmp_path / "run"
    pythonpath = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    env = {**os.environ, "PYTHONPATH": pythonpath}
    cli = [sys.executable, "-m", "agents.cli", "train", "--out", str(run), *_TINY_TRAIN]
    first = subprocess.Popen(
        [*cli, "--seed", "0", "-n", "100000000"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 240
        while not (run / "config.json").is_file():  # it holds the lock and trains
            assert first.poll() is None, first.communicate()[1]
            assert time.monotonic() < deadline, "the first run did not start"
            time.sleep(0.1)
        # the second writer: this process (a new run with another seed, or a resume)
        for extra in (["--seed", "1", "-n", "256"], ["--seed", "0", "-n", "256", "--resume"]):
            start = time.perf_counter()
            assert main(["train", "--out", str(run), *_TINY_TRAIN, *extra]) == 2
            assert time.perf_counter() - start < 30.0  # at once, not after the first run
            lines = capsys.readouterr().err.strip().splitlines()
            assert len(lines) == 1, lines
            assert lines[0].startswith("rotor-gym train: error: ")
            assert str(run) in lines[0] and f"pid {first.pid}" in lines[0], lines[0]
        assert first.poll() is None  # the first run is undisturbed
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=60)
    assert first.returncode == -signal.SIGKILL
    # the killed run's lock is stale: it does not block the resume
    assert (run / ".lock").is_file()
    assert main(["train", "--out", str(run), *_TINY_TRAIN, "-n", "256", "--resume"]) == 0
    capsys.readouterr()
    agent = json.loads((run / "final" / "agent.json").read_text())
    config = json.loads((run / "config.json").read_text())
    assert agent["seed"] == config["config"]["seed"] == 0
    assert not (run / ".lock").exists()


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ("n_steps:-1", "PPO hyperparameter n_steps must be >= 1, got -1"),
        ("learning_rate:abc", "PPO hyperparameter learning_rate must be a finite number"),
        ("n_stepz:128", "unknown PPO hyperparameter 'n_stepz' (did you mean 'n_steps'?)"),
        ("n_envs:1000000", "n_envs must be at most 8192, got 1000000"),
        ("policy_kwargs:dict(net_arch=[0])", "policy_kwargs net_arch needs layer sizes >= 1"),
        ("policy_kwargs:{net_arch: [8], actvation_fn: Tanh}", "'actvation_fn'"),
        ("gamma:true", "gamma must be a finite number, got True"),
        ("seed:3", "seed is set by the trainer"),
        ("n_envs:abc", "n_envs must be a positive integer, got 'abc'"),
        ("shaping:-1", "shaping must be a finite number >= 0, got -1"),
        ("env_kwargs:{horizon: -1}", "horizon must be > 0, got -1"),  # found by the env
    ],
)
@pytest.mark.parametrize("folder", ["new", "existing"])
def test_bad_overrides_exit_2_in_one_line_leaving_nothing(
    override: str, fragment: str, folder: str, tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    pytest.importorskip("torch")
    run = tmp_path / "run"
    if folder == "existing":
        run.mkdir()
    argv = ["train", "--out", str(run), "-n", "64", "--no-eval", "--no-progress", "-p", override]
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rotor-gym train: error: "), lines
    assert fragment in lines[0]
    if folder == "new":
        assert not run.exists()
    else:
        assert sorted(run.iterdir()) == []


def test_train_into_a_file_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("torch")
    (tmp_path / "file").write_text("x")
    assert main(["train", "--out", str(tmp_path / "file"), "-n", "64", "--no-eval"]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err


def test_policy_kwargs_override_in_rl_zoo_form(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    run = tmp_path / "run"
    argv = ["train", "--out", str(run), *_TINY_TRAIN, "-n", "128"]
    assert main([*argv, "-p", "policy_kwargs:dict(net_arch=[8])"]) == 0
    config = json.loads((run / "config.json").read_text())["config"]
    # merged into the file's policy_kwargs, as a mapping override is
    assert config["algo_kwargs"]["policy_kwargs"]["net_arch"] == [8]
    assert config["algo_kwargs"]["policy_kwargs"]["activation_fn"] == "Tanh"


def test_train_on_the_encoder_observer(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--measurement encoders`` trains and evaluates on the encoder observer: the final
    agent loads with it in its loop; naming it twice is refused."""
    pytest.importorskip("torch")
    from agents.training import load_agent

    run = tmp_path / "run"
    argv = ["train", "--out", str(run), *_TINY_TRAIN, "-n", "128", "--no-stop",
            "--env", "RotorFrictionObservedIntegral-v0", "--measurement", "encoders"]  # fmt: skip
    assert main(argv) == 0
    capsys.readouterr()
    assert load_agent(run).observer_kwargs == {"estimator": "encoder"}
    config = json.loads((run / "config.json").read_text())["config"]
    assert config["observer_kwargs"] == {"estimator": "encoder"}
    again = [*argv[:2], str(tmp_path / "other"), *argv[3:], "-p", "observer_kwargs:{}"]
    assert main(again) == 2
    assert "leave out -p observer_kwargs" in capsys.readouterr().err
    assert not (tmp_path / "other").exists()
