"""Figures and promises of the docs that the code determines: they must say what the code does.

Each test reads README.md or docs/*.md and compares a stated figure with the code (grid
sizes, observation shapes, sub-step counts, the shipped agents' records), or checks a
property of the docs themselves (the README's length and figure, the install it
describes, links, no development history). A stale figure fails here.
"""

from __future__ import annotations

import inspect
import json
import re
import subprocess
from pathlib import Path

import gymnasium as gym
import pytest

import rotor_gym  # noqa: F401  (registers the ids)
from agents.ablation.grid import load_grid
from agents.zoo import load_hyperparams
from observers.rotor.wrapper import ObserverWrapper
from rotor_gym import DEFAULT_PARAMS
from rotor_gym.registration import ENV_SPECS
from rotor_gym.stepper import DEFAULT_MAX_STEP, check_substeps, h_max

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
PRETRAINED = ROOT / "agents" / "pretrained"

#: The README's length limit (lines): a short page for users, the rest in docs/*.md.
README_MAX_LINES = 160
#: The largest figure the README may embed [bytes].
FIGURE_MAX_BYTES = 150_000

#: Phrases that narrate the project's own past, or point at its tracker, not at the user.
HISTORY = re.compile(
    r"\bissue\s*#?\d|#\d{1,4}\b|\blast (stop|session|change)\b|\bbefore this\b|"
    r"\bpreviously\b|\bprevious (session|stop|version|agent|commit|change|release)\b|"
    r"\bno longer\b|"
    r"\bthe code before\b|\bshipped (before|until|since)\b|\bwas (retrained|replaced)\b|"
    r"\bthe agent before\b|\bthe old agent\b|\bis still shipped\b|\bnow \*?worse\b|"
    r"\bpre-kernel\b|\bload average",
    re.IGNORECASE,
)


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def _all_docs() -> list[Path]:
    return [README, *DOCS]


def _rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


# ----------------------------------------------------------------------- the README
def test_readme_is_short() -> None:
    n = len(_text(README).splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines (at most {README_MAX_LINES})"


def _tracked(path: Path) -> bool:
    proc = subprocess.run(
        ["git", "ls-files", "--error-unmatch", _rel(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    return proc.returncode == 0


def test_readme_embeds_a_tracked_small_png() -> None:
    images = re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", _text(README))
    assert images, "README.md embeds no figure"
    for src in images:
        path = ROOT / src
        assert path.is_file(), f"README.md embeds {src}, which does not exist"
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{src} is not a PNG"
        size = path.stat().st_size
        assert size <= FIGURE_MAX_BYTES, f"{src} has {size} bytes (at most {FIGURE_MAX_BYTES})"
        if (ROOT / ".git").exists():
            assert _tracked(path), f"{src} is not tracked by git"


def test_readme_figure_has_its_generator() -> None:
    """The embedded figure is the one scripts/make_figures.py writes, and the README says so."""
    text = _text(README)
    script = _text(ROOT / "scripts" / "make_figures.py")
    name = re.search(r'^FIGURE = "([^"]+)"', script, re.M)
    assert name is not None
    assert f"docs/figures/{name.group(1)}" in text
    assert "scripts/make_figures.py" in text


def test_no_install_from_a_registry() -> None:
    """rotor-gym installs from a clone: no page tells the user to pip install it by name."""
    by_name = re.compile(r"pip install\s+(?:-\S+\s+)*['\"]?rotor-gym\b")
    for path in _all_docs():
        for i, line in enumerate(_text(path).splitlines(), 1):
            assert not by_name.search(line), f"{_rel(path)}:{i}: {line.strip()}"


def _readme_test_command() -> str:
    blocks = re.findall(r"^```bash\n(.*?)^```", _text(README), re.M | re.S)
    commands = [ln for b in blocks for ln in b.splitlines() if ln.rstrip().endswith("pytest")]
    assert len(commands) == 1, commands
    return commands[0].strip()


def test_ci_runs_the_readme_test_command() -> None:
    """.ci/run runs the README's test command verbatim (CI is what the README promises)."""
    ci = _text(ROOT / ".ci" / "run").splitlines()
    assert _readme_test_command() in [ln.strip() for ln in ci]


def test_readme_main_job_is_the_demo() -> None:
    blocks = re.findall(r"^```bash\n(.*?)^```", _text(README), re.M | re.S)
    first = blocks[0].strip().splitlines()
    assert len(first) == 1 and first[0].endswith(".venv/bin/rotor-gym demo")
    assert first[0].startswith("python3 -m venv .venv && .venv/bin/pip install -q torch==")
    assert _readme_test_command().startswith(first[0].split(' -e ".')[0])


# ------------------------------------------------------------- links and history
def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    s = heading.strip().lower()
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", _text(path), flags=re.M | re.S)
    seen: dict[str, int] = {}
    out = set()
    for h in re.findall(r"^#{1,6} (.+)$", text, re.M):
        base = _slug(h)
        k = seen.get(base, 0)
        seen[base] = k + 1
        out.add(base if k == 0 else f"{base}-{k}")
    return out


def test_slug_follows_github() -> None:
    assert _slug("Result on `default-v1` (11 scenarios)") == "result-on-default-v1-11-scenarios"
    assert _slug("The 6th estimator: `encoder`") == "the-6th-estimator-encoder"


@pytest.mark.parametrize("path", _all_docs(), ids=_rel)
def test_relative_links_resolve(path: Path) -> None:
    """Every relative link points to a file that exists, and every #anchor to a heading."""
    text = re.sub(r"^```.*?^```", "", _text(path), flags=re.M | re.S)
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):
            continue  # http(s), mailto
        file, _, anchor = target.partition("#")
        dest = (path.parent / file).resolve() if file else path
        assert dest.exists(), f"{_rel(path)}: link to {target}: no such file"
        if anchor and dest.suffix == ".md":
            assert anchor in _anchors(dest), f"{_rel(path)}: link to {target}: no such heading"


@pytest.mark.parametrize("path", _all_docs(), ids=_rel)
def test_docs_speak_in_the_present(path: Path) -> None:
    """No issue numbers, no narration of the project's past, no load averages."""
    for i, line in enumerate(_text(path).splitlines(), 1):
        m = HISTORY.search(line)
        assert m is None, f"{_rel(path)}:{i}: {m.group(0)!r} in {line.strip()!r}"


def _code_files() -> list[Path]:
    files = [ROOT / ".ci" / "run"]
    for folder in ("rotor_gym", "observers", "agents", "scripts", "tests"):
        files += sorted((ROOT / folder).rglob("*.py"))
        files += sorted((ROOT / folder).rglob("*.yml"))
    return [f for f in files if f.is_file() and f != Path(__file__).resolve()]


def test_code_speaks_in_the_present() -> None:
    """Docstrings and comments of the code and scripts: no issue numbers, no history."""
    for path in _code_files():
        for i, line in enumerate(_text(path).splitlines(), 1):
            m = HISTORY.search(line)
            assert m is None, f"{_rel(path)}:{i}: {m.group(0)!r} in {line.strip()!r}"


def test_history_pattern_catches_what_it_should() -> None:
    for bad in ("see issue 12", "as in issue 10.4", "fixed in #12", "the last stop",
                "before this change", "previously it was", "the previous agent",
                "no longer needed",
                "shipped before", "load average 2"):  # fmt: skip
        assert HISTORY.search(bad), bad
    for fine in ("the previous complete checkpoint", "the previous action", "step 12", "x #"):
        assert not HISTORY.search(fine), fine


def test_dated_figures_live_in_benchmarks() -> None:
    """A date (a dated measurement) appears only in docs/benchmarks.md and the pages whose
    subject tables carry their own date (ablation, agents, vector)."""
    allowed = {"benchmarks.md", "ablation.md", "agents.md", "vector.md"}
    date = re.compile(r"\b20\d\d-\d\d-\d\d\b")
    for path in _all_docs():
        if path.name in allowed:
            continue
        assert not date.search(_text(path)), f"{_rel(path)} has a dated figure"


# --------------------------------------------------------------- figures vs code
def test_default_ablation_grid_size_in_the_docs() -> None:
    grid = load_grid("default-v1")
    n_obs, n_cond = len(grid.observers), len(grid.conditions)
    ablation = _text(ROOT / "docs" / "ablation.md")
    m = re.search(r"(\d+) observers x (\d+) conditions =\s+(\d+) cells", ablation)
    assert m is not None, "docs/ablation.md does not state the default grid's size"
    assert tuple(map(int, m.groups())) == (n_obs, n_cond, len(grid.cells()))
    sizes = re.findall(r"(\d+) estimators x (\d+) conditions", _text(README))
    assert sizes and all((int(a), int(b)) == (n_obs, n_cond) for a, b in sizes)
    cells = re.findall(r"default grid, (\d+) cells", _text(ROOT / "docs" / "benchmarks.md"))
    assert cells and all(int(c) == len(grid.cells()) for c in cells)


def _section(text: str, heading: str) -> str:
    start = text.index(heading)
    nxt = re.search(r"^## ", text[start + len(heading) :], re.M)
    return text[start : start + len(heading) + nxt.start()] if nxt else text[start:]


def test_default_grid_tables_have_every_observer() -> None:
    """Every table of the default grid's results has one column per observer of the grid."""
    grid = load_grid("default-v1")
    names = list(grid.observers)
    sec = _section(_text(ROOT / "docs" / "ablation.md"), "## Results: default grid")
    sec = sec[: sec.index("### What the table says")]  # the tables the runner writes
    headers = [ln for ln in sec.splitlines() if ln.startswith("| condition | ")]
    assert len(headers) >= 6
    for h in headers:
        cols = [c.strip() for c in h.strip("|").split("|")][1:]
        if cols[0] in ("encoder_noise_std",):  # the table of conditions
            continue
        assert cols == names, h
    observers = sec[sec.index("**Observers**") :].splitlines()[2:]
    table = [ln for ln in observers[: next(i for i, ln in enumerate(observers) if not ln)]]
    assert [ln.strip("|").split("|")[0].strip() for ln in table[2:]] == names


def test_registered_ids_in_the_environment_page() -> None:
    page = _text(ROOT / "docs" / "environment.md")
    for env_id in ENV_SPECS:
        assert f"`{env_id}`" in page, env_id


@pytest.mark.parametrize(
    "env_id",
    [
        "RotorFrictionObservedTracking-v0",
        "RotorFrictionObservedIntegral-v0",
        "RotorFrictionFrameStack-v0",
        "RotorFrictionState-v0",
    ],
)
def test_policy_observation_sizes_in_the_docs(env_id: str) -> None:
    """docs/agents.md's table of what a policy sees states each id's observation size."""
    table = _text(ROOT / "docs" / "agents.md")
    row = next(line for line in table.splitlines() if line.startswith(f"| `{env_id}`"))
    size = int(re.search(r"\((\d+)[;)]", row.split("|")[2]).group(1))  # type: ignore[union-attr]
    assert gym.make(env_id).observation_space.shape == (size,)


def test_frame_stack_sizes_in_the_docs() -> None:
    """The frame-stack row: the default n_frames, the shipped hyperparameters' and the size."""
    row = next(
        ln for ln in _text(ROOT / "docs" / "agents.md").splitlines()
        if ln.startswith("| `RotorFrictionFrameStack-v0`")
    )  # fmt: skip
    stated = r"`n_frames` = (\d+) by default, (\d+) in the shipped hyperparameters: (\d+)"
    m = re.search(stated, row)
    assert m is not None, row
    default, shipped, size = map(int, m.groups())
    env = gym.make("RotorFrictionFrameStack-v0")
    assert env.observation_space.shape == (2 * default + 1,)
    assert load_hyperparams("ppo", "framestack")["env_kwargs"]["n_frames"] == shipped
    stacked = gym.make("RotorFrictionFrameStack-v0", n_frames=shipped)
    assert stacked.observation_space.shape == (size,)


def _observer_default_substeps() -> int:
    return int(inspect.signature(ObserverWrapper.__init__).parameters["substeps"].default)


def test_observer_substeps_in_the_docs() -> None:
    """Every "N (implicit) sub-steps per (control) period" of the docs is the observer's."""
    n = _observer_default_substeps()
    pattern = re.compile(r"(\d+) (?:implicit )?sub-?steps per (?:control )?period")
    found = 0
    for path in _all_docs():
        for m in pattern.finditer(_text(path).replace("\n", " ")):
            found += 1
            assert int(m.group(1)) == n, f"{_rel(path)}: {m.group(0)!r}, the observer runs {n}"
    assert found >= 2


def test_plant_substeps_in_the_docs() -> None:
    """docs/environment.md: one plant sub-step per period at the default dt."""
    page = _text(ROOT / "docs" / "environment.md").replace("\n", " ")
    m = re.search(r"\((\w+) sub-steps? at the default\s+`dt = ([\d.]+)` s\)", page)
    assert m is not None
    words = {"one": 1, "two": 2}
    stated = words.get(m.group(1), None) or int(m.group(1))
    assert check_substeps(float(m.group(2)), h_max(DEFAULT_PARAMS, DEFAULT_MAX_STEP)) == stated


def _shipped_table() -> list[list[str]]:
    text = _text(ROOT / "docs" / "agents.md")
    head = (
        "| shipped agent | env id | estimator | training steps | observer sub-steps in training |"
    )
    start = text.index(head)
    rows = []
    for ln in text[start:].splitlines()[2:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip().strip("`") for c in ln.strip("|").split("|")])
    return rows


def test_shipped_agents_table_matches_their_records() -> None:
    """docs/agents.md's table of the shipped agents: env id, estimator, steps, the SPR
    observer's sub-steps and training time are those their agent.json records."""
    rows = _shipped_table()
    shipped = sorted(p.name for p in PRETRAINED.iterdir() if (p / "agent.json").is_file())
    assert sorted(r[0] for r in rows) == shipped
    for name, env_id, estimator, steps, substeps, wall in rows:
        meta = json.loads((PRETRAINED / name / "agent.json").read_text())
        assert meta["env_id"] == env_id
        assert meta["num_timesteps"] == int(steps)
        obs_kwargs = meta["config"].get("observer_kwargs") or {}
        assert obs_kwargs.get("estimator", "SPR") == estimator, name
        if estimator == "SPR":
            default = _observer_default_substeps()
            assert obs_kwargs.get("substeps", default) == int(substeps), name
        else:
            assert substeps == "—", name  # another estimator: no SPR sub-steps
        assert f"{meta['train_wall_time_s'] / 60:.1f} min" == wall, name


def test_readme_results_agree_with_agents_page() -> None:
    """Every figure of the README's results table appears in docs/agents.md."""
    readme = _text(README)
    sec = _section(readme, "## Results")
    rows = [ln for ln in sec.splitlines() if ln.startswith("| ") and "---" not in ln][1:]
    assert len(rows) >= 6
    agents = _text(ROOT / "docs" / "agents.md")
    for row in rows:
        for number in re.findall(r"\d+\.\d+", row):
            assert number in agents, f"README results: {number} is not in docs/agents.md: {row}"
