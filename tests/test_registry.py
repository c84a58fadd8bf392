"""The environment registry (pathcl.registry): every entry is complete, unknown names are one clear error, a new
entry reaches the commands without touching them, and nothing above the registry names an environment."""

from __future__ import annotations

import ast
import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pathcl import registry
from pathcl.cli import main
from pathcl.environments import INIT_FROM_MODES, Environment
from pathcl.registry import BenchSpec, ReportSpec, SweepKnobs, env_names, get_env

SRC = Path(__file__).resolve().parents[1] / "src" / "pathcl"


def _resolve_or_skip(path: str):
    try:
        return registry.resolve(path)
    except ModuleNotFoundError as err:  # an optional dependency of that env (e.g. Box2D for the walker)
        if err.name and not err.name.startswith("pathcl"):
            pytest.skip(f"{path}: {err.name} is not installed")
        raise


# --- (a) every registered env provides every field --------------------------------------------------------------
def test_registered_envs():
    assert env_names()[:3] == ("maze", "bipedal", "leaper")
    assert registry.DEFAULT_ENV in env_names()


@pytest.mark.parametrize("name", env_names())
def test_every_field_is_given_and_well_formed(name):
    spec = get_env(name)
    assert isinstance(spec, Environment) and spec.name == name and spec.title and get_env(name) is spec
    for attr in ("title", "trainer", "suites", "curriculum_column", "eval_sizes", "eval_size_names", "policies",
                 "bench", "sweep", "report"):  # curriculum_table and paper_budget: the paper's columns need neither
        assert getattr(spec, attr) not in (None, "", (), {}), attr
    assert spec.init_from in (None, *INIT_FROM_MODES)
    assert all(isinstance(s, float) and s > 0 for s in spec.seconds_per_update.values())
    from pathcl.curricula.budget import PAPER_BUDGETS
    from pathcl.curricula.columns import COLUMNS

    assert spec.curriculum_column in COLUMNS and spec.curriculum_column in PAPER_BUDGETS
    assert all(isinstance(n, int) and n >= 1 for n in spec.eval_sizes) and len(spec.eval_size_names) == 2
    assert isinstance(spec.bench, BenchSpec) and spec.bench.updates >= 1 and ":" in spec.bench.function
    knobs = spec.sweep
    assert isinstance(knobs, SweepKnobs) and knobs.cpu_updates >= 1 and knobs.cpu_evals >= 1
    assert set(knobs.cpu_eval_sizes) <= {"eval_episodes", "eval_layouts"}
    assert len({label for label, *_ in knobs.early_stop}) == len(knobs.early_stop)
    for label, eps_es, eps_p, display in knobs.early_stop:
        assert re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.+=-]*", label) and display
        assert eps_es is None or eps_es > 0
        assert eps_p >= 1
    rep = spec.report
    assert isinstance(rep, ReportSpec) and rep.task_key and rep.task_name and rep.task_noun and rep.score_name
    from pathcl.experiments.paper_numbers import PAPER

    assert rep.robustness_label and rep.generalization_label
    assert set(rep.paper_tables) <= set(PAPER), set(rep.paper_tables) - set(PAPER)
    # the robustness label is the paper's table where the paper has per-task results (maze, walker), else ours
    assert rep.generalization_label in rep.paper_tables
    assert (rep.robustness_label in rep.paper_tables) == (rep.robustness_label in PAPER)
    assert rep.task_suite in ("robustness", "generalization") and rep.task_title
    assert rep.generalization_sets and rep.generalization_metrics


@pytest.mark.parametrize("name", env_names())
def test_every_dotted_path_resolves_to_what_the_commands_call(name):
    spec = get_env(name)
    trainer = _resolve_or_skip(spec.trainer)
    assert registry.check_trainer(trainer, spec) == []
    # the public entry points of each built-in trainer are the generic ones with the environment filled in
    for attr in ("train", "load_policy", "benchmark"):
        assert callable(getattr(trainer, attr, None)), f"{spec.trainer} lacks {attr}"
    # the name is declared once, here in the registry: the trainer's config leaves env None and the commands fill it
    assert not hasattr(trainer.TrainConfig, "ENV")
    assert {f.name: f.default for f in dataclasses.fields(trainer.TrainConfig)}["env"] is None
    from pathcl.commands import run_config

    assert run_config(name, "dr", 1, 0).env == name
    assert trainer.TrainConfig.CURRICULUM_COLUMN == spec.curriculum_column  # the environment's, referred to
    assert spec.presets == tuple(trainer.PRESETS) and spec.presets[0] == "paper"
    suites = _resolve_or_skip(spec.suites)
    for attr in ("policy_of_run", "run_suites", "markdown_table"):
        assert callable(getattr(suites, attr, None)), f"{spec.suites} lacks {attr}"
    try:
        family = trainer.make_family(trainer.PRESETS["cpu"])
    except ModuleNotFoundError as err:
        pytest.skip(f"{name}: {err.name} is not installed")
    from pathcl.dag import check_family

    assert check_family(family, raise_error=False) == [], spec.trainer  # the protocol's behaviour, cpu preset
    assert all(callable(_resolve_or_skip(p)) for p in spec.policies.values())
    assert callable(_resolve_or_skip(spec.bench.function))
    from pathcl.curricula import paper_hparams

    assert paper_hparams(spec.curriculum_column, "path")  # the column exists


# --- (b) an unknown env is one clear error --------------------------------------------------------------------
def test_unknown_env_names_the_allowed_ones():
    with pytest.raises(ValueError, match=r"unknown environment 'nosuchenv'; choose one of maze, bipedal"):
        get_env("nosuchenv")
    from pathcl.experiments import paper_sweeps, sweep

    with pytest.raises(ValueError, match="unknown environment 'nosuchenv'"):
        paper_sweeps.paper_sweep("main", "cpu", "nosuchenv")
    with pytest.raises(ValueError, match=r"unknown env 'nosuchenv'; allowed: maze, bipedal"):
        sweep.parse_config({"sweep": {"env": "nosuchenv", "curricula": ["dr"], "seeds": 1, "updates": 2}})


def test_unknown_env_on_the_command_line_exits_2_with_one_line(tmp_path):
    res = subprocess.run([sys.executable, "-m", "pathcl.cli", "train", "nosuchenv", "--curriculum", "dr",
                          "--updates", "2", "--out", str(tmp_path / "r")], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == ["pathcl: error: unknown environment 'nosuchenv'; choose one of maze, "
                                               "bipedal, leaper"]
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("argv", [["eval", "--env", "nosuchenv"], ["bench", "nosuchenv"],
                                  ["sweep", "--preset", "main", "--env", "nosuchenv", "--out", "x", "--dry-run"]])
def test_unknown_env_in_every_command_exits_2(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as exc:  # bench: argparse's invalid choice, also one line and code 2
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "nosuchenv" in err, err


# --- (c) a new entry reaches the commands without touching them ------------------------------------------------
# A fake environment whose trainer, suites, policy and benchmark live in this module.
class Toy(Environment):
    title = "a toy environment"
    trainer = suites = "test_registry"
    curriculum_column = "minigrid"
    eval_sizes = (3, 5)
    eval_size_names = ("episodes per task", "generalization levels")
    policies = {"const": "test_registry:const_policy"}
    bench = BenchSpec("test_registry:toy_benchmark", "toy throughput", 1, "timed updates",
                      options=(registry.BenchOption("--speed", "speed", ("slow", "fast"), "how fast"),))
    sweep = SweepKnobs(cpu_updates=40, cpu_evals=4, early_stop=(("es1-p3", 1.0, 3, "PATH^3_1"),),
                       cpu_eval_sizes={"eval_episodes": 2})
    report = ReportSpec(task_key="score", task_name="score", task_noun="task", digits=3, normalized_scores=False,
                        score_name="score", robustness_label="tab:toy_rob", generalization_label="tab:toy_gen")


class TrainConfig:
    """A stand-in for a trainer's TrainConfig: validates the preset and the curriculum's hyperparameters only."""

    CURRICULUM_COLUMN = "minigrid"

    def __init__(self, **fields):
        self.fields = fields

    @classmethod
    def from_preset(cls, preset="paper", **fields):
        if preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}; allowed: {', '.join(PRESETS)}")
        if (fields.get("curriculum_hparams") or {}).get("eps_p", 1) < 0:
            raise ValueError("eps_p must be >= 0")
        return cls(preset=preset, **fields)

    def resolved(self):
        return self


PRESETS = {"paper": None, "cpu": None}


def make_network(config):
    return None


def policy_of_run(config, network, params):
    return "trained"


def const_policy():
    return "const"


def run_suites(policy, suite="all", *, episodes=3, layouts=5, max_steps=None, png=None, workers=None):
    out = {}
    if suite in ("robustness", "all"):
        out["robustness"] = {"policy": policy, "score": {"A": 1.0, "B": 0.5}, "episodes": episodes}
    if suite in ("generalization", "all"):
        out["generalization"] = {"policy": policy, "solved_rate": 0.25, "levels": layouts}
    return out


def markdown_table(results):
    return f"toy results: {sorted(results)}"


def toy_benchmark(preset="paper", updates=1, **options):
    return {"preset": preset, "updates": updates, **options}


@pytest.fixture
def toy():
    yield registry.register_env("toy", Toy)
    registry.unregister("toy")


def test_fake_env_sweep_dry_run(toy, tmp_path, capsys):
    assert main(["sweep", "--preset", "main", "--env", "toy", "--scale", "cpu", "--seeds", "2", "--out",
                 str(tmp_path / "root"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    for name in ("toy-dr-s0", "toy-robust-plr-s1", "toy-accel-s0", "toy-path-s1"):
        assert re.search(rf"^{re.escape(name)}\s+40 updates", out, re.M), out
    assert "8 runs" in out and not (tmp_path / "root").exists()
    from pathcl.experiments import paper_sweeps, sweep

    cfg = paper_sweeps.paper_sweep("early-stop", "cpu", "toy")
    assert cfg["sweep"]["eval_interval"] == 10 and cfg["sweep"]["eval_episodes"] == 2
    specs = sweep.expand(sweep.parse_config(cfg))
    assert {s.name for s in specs} == {f"toy-path-es1-p3-s{i}" for i in range(5)}
    assert all(s.overrides["eps_p"] == 3 and s.overrides["switch_check_interval"] == 16 for s in specs)
    bad = {**cfg, "variant": [{**cfg["variant"][0], "overrides": {"eps_p": -1}}]}  # the fake trainer refuses it
    with pytest.raises(ValueError, match="eps_p"):
        sweep.run_sweep(sweep.parse_config(bad), tmp_path / "never", dry_run=True, stream=None)


def test_fake_env_report_groups_and_labels(toy, tmp_path):
    from pathcl.experiments import report

    for seed in (0, 1):
        d = tmp_path / "runs" / f"toy-dr-s{seed}"
        (d / "eval").mkdir(parents=True)
        (d / "config.json").write_text(json.dumps({"config": {"env": "toy", "curriculum": "dr", "seed": seed,
                                                              "updates": 10}}))
        (d / "eval" / "update_10.json").write_text(json.dumps(
            {"update": 10, "robustness": {"score": {"A": 1.0, "B": 0.5 + 0.1 * seed}},
             "generalization": {"solved_rate": 0.25}}))
    groups = report.group_runs(report.read_runs([tmp_path / "runs"]))
    assert [(g.env, g.curriculum, len(g.runs)) for g in groups] == [("toy", "dr", 2)]
    rob = report.robustness_table(groups)
    assert rob.label == "tab:toy_rob" and rob.digits == 3 and "score per task" in rob.caption
    assert rob.rows[:2] == ["A", "B"] and rob.cells[1][0][0] == pytest.approx(0.55)
    assert report.generalization_table(groups).label == "tab:toy_gen"
    assert report.score_values("toy", {"robustness": {"score": {"A": 0.5}}}) == {"A": 0.5}  # not normalized
    md = report.write_report([tmp_path / "runs"], tmp_path / "rep", plots=False, reps=100, paper=True)
    summary = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert {"tab:toy_rob", "tab:toy_gen"} <= set(summary["tables"]) and "## toy" in md.read_text()


def test_fake_env_bench_and_eval(toy, capsys):
    assert main(["bench", "toy", "--json", "--speed", "fast"]) == 0
    assert json.loads(capsys.readouterr().out) == {"preset": "paper", "updates": 1, "speed": "fast"}
    assert main(["eval", "--env", "toy", "--json"]) == 0  # the first policy is the default, sizes from the spec
    res = json.loads(capsys.readouterr().out)
    assert res["env"] == "toy" and res["policy"] == "const" and res["robustness"]["episodes"] == 3
    assert res["generalization"]["levels"] == 5
    assert main(["eval", "--env", "toy", "--policy", "oracle"]) == 2
    assert "choose trained, const" in capsys.readouterr().err


def test_capabilities_are_attributes_not_signatures(tmp_path):
    """``init_from`` is what the environment object says (Environment.init_from), refused before anything runs."""
    from pathcl.commands import train_run

    assert get_env("leaper").init_from is None and get_env("maze").init_from == "branch"
    with pytest.raises(ValueError, match=r"init_from is not supported for the Procgen Leaper \(leaper\)"):
        train_run("leaper", "dr", 2, 0, tmp_path / "run", init_from=str(tmp_path / "parent"))
    assert not (tmp_path / "run").exists()
    assert not any("signature(" in p.read_text() for p in (SRC / "commands.py", *(SRC / "train").rglob("*.py")))


def test_names_renamed_before_the_first_release_are_gone():
    """0.1.0 was never released: renamed names have no shims (docs/design.md)."""
    import pathcl.curricula
    import pathcl.registry

    assert not hasattr(pathcl.curricula, "preset") and not hasattr(pathcl.registry, "EnvSpec")


def _definitions() -> dict[str, set[str]]:
    """name -> the pathcl modules that define it at module level (def, class, assignment), and ``Class.NAME`` for
    what a class body assigns."""
    out: dict[str, set[str]] = {}
    for p in SRC.rglob("*.py"):
        rel = p.relative_to(SRC.parent).with_suffix("")
        module = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)

        def names(body, prefix=""):
            for node in body:
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                    yield prefix + node.name
                    if isinstance(node, ast.ClassDef):
                        yield from (f"{node.name}.{n}" for n in names(node.body) if "." not in n)
                for target in (node.targets if isinstance(node, ast.Assign) else
                               [node.target] if isinstance(node, ast.AnnAssign) else []):
                    if isinstance(target, ast.Name):
                        yield prefix + target.id

        for name in names(ast.parse(p.read_text()).body):
            out.setdefault(name, set()).add(module)
    return out


def test_one_meaning_per_name():
    """Issue 16, "the plumbing once": each of these names means one thing (docs/design.md, "Vocabulary")."""
    defs = _definitions()
    trainers = {"pathcl.train.maze", "pathcl.train.bipedal", "pathcl.train.leaper"}
    # loading a trained policy (the trainers) vs reading a run directory for a report
    assert "load_run" not in defs and "load_runs" not in defs
    assert defs["load_policy"] == trainers | {"pathcl.train.generic"}  # the trainers': generic's, env filled in
    assert defs["read_run"] == defs["read_runs"] == {"pathcl.experiments.report"}
    # "preset" is a trainer preset; the curriculum columns and the paper sweeps have their own names
    assert defs["PRESETS"] == trainers
    assert "preset" not in defs  # the name of paper_hparams before 0.1.0, gone
    assert defs["COLUMNS"] == defs["paper_hparams"] == {"pathcl.curricula.columns"}
    assert defs["PAPER_SWEEPS"] == defs["paper_sweep"] == {"pathcl.experiments.paper_sweeps"}
    assert not [p for p in SRC.rglob("presets.py")]
    assert not [n for n in defs if n.endswith((".CURRICULUM_PRESET", ".ENV"))]  # CURRICULUM_COLUMN; env: the registry
    # one PPO config per student, named like its trainer's other sub-configs and declared beside them: the agents
    # read settings and name no environment
    assert sorted(n for n in defs if n.endswith("PPOConfig")) == ["LeaperPPOConfig", "MazePPOConfig",
                                                                  "WalkerPPOConfig"]
    assert (defs["MazePPOConfig"], defs["WalkerPPOConfig"], defs["LeaperPPOConfig"]) == (
        {"pathcl.train.maze"}, {"pathcl.train.bipedal"}, {"pathcl.train.leaper"})
    env_names = ("Maze", "Walker", "Bipedal", "Leaper")
    assert not [n for n, mods in defs.items() if n.startswith(env_names)
                and any(m.startswith("pathcl.agents") for m in mods)]  # e.g. the grid view's GridLSTMActorCritic


# --- (d) nothing above the registry names an environment -----------------------------------------------------
def _above_registry() -> list[Path]:
    return [SRC / "commands.py", SRC / "cli.py", *sorted((SRC / "experiments").rglob("*.py"))]


def _docstrings(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                ids.add(id(first.value))
    return ids


@pytest.mark.parametrize("path", _above_registry(), ids=lambda p: p.name)
def test_no_env_names_above_the_registry(path):
    tree = ast.parse(path.read_text())
    docs = _docstrings(tree)
    names = "|".join(map(re.escape, env_names()))
    found = [(node.lineno, node.value) for node in ast.walk(tree)
             if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs
             and re.search(rf"\b({names})\b", node.value)]
    assert not found, f"{path.name}: string literals naming an environment: {found}"


def _imports() -> dict[str, set[str]]:
    """pathcl module -> the pathcl modules it imports (top-level and inside functions)."""
    mods = {}
    for p in SRC.rglob("*.py"):
        rel = p.relative_to(SRC.parent).with_suffix("")
        mods[".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)] = p

    def owner(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for name, p in mods.items():
        pkg = name if p.name == "__init__.py" else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(p.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    base = ".".join(parts + ([node.module] if node.module else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            deps |= {owner(t) for t in targets if t.startswith("pathcl")}
        graph[name] = deps - {None, name}
    return graph


def test_imports_point_one_way():
    graph = _imports()
    for a, b in (("pathcl.commands", "pathcl.experiments.demo"), ("pathcl.experiments.plots",
                                                                  "pathcl.experiments.report"),
                 ("pathcl.experiments.paper_sweeps", "pathcl.experiments.sweep")):
        assert not (b in graph[a] and a in graph[b]), f"{a} <-> {b}"

    def reaches(start: str, goal: str) -> bool:
        seen, todo = set(), [start]
        while todo:
            m = todo.pop()
            if m == goal:
                return True
            if m not in seen:
                seen.add(m)
                todo += graph.get(m, ())
        return False

    # no circles at all, but inside one environment's package (a package re-exporting its submodules)
    for m in graph:
        for d in graph[m]:
            if reaches(d, m):
                assert m.startswith("pathcl.envs.") and d.startswith(".".join(m.split(".")[:3])), f"{m} <-> {d}"
    # layers: cli -> experiments -> commands / train / evaluate -> envs -> curricula / dag
    for m, deps in graph.items():
        if not m.startswith(("pathcl.cli", "pathcl.__main__")):  # python -m pathcl runs the CLI
            assert "pathcl.cli" not in deps, m
        if not m.startswith(("pathcl.cli", "pathcl.experiments")):
            assert not any(d.startswith("pathcl.experiments") for d in deps), (m, deps)
        if m.startswith(("pathcl.envs", "pathcl.curricula", "pathcl.dag")):
            assert not any(d.startswith(("pathcl.commands", "pathcl.train", "pathcl.evaluate")) for d in deps), m
    # only dotted paths, imported when used; register_env reaches the curriculum core to add a column
    assert graph["pathcl.registry"] <= {"pathcl.entrypoints", "pathcl.environments", "pathcl.curricula",
                                        "pathcl.curricula.budget", "pathcl.curricula.columns"}
    assert graph["pathcl.entrypoints"] == set()
    # the environment objects are plain data: they name their trainer and suites by dotted paths, import neither
    for m, deps in graph.items():
        if m.startswith("pathcl.environments"):
            assert deps <= {"pathcl.entrypoints", "pathcl.environments"}, (m, deps)
    # the registry is the composition root: only the commands above it look environments up
    below = ("pathcl.train", "pathcl.evaluate", "pathcl.agents", "pathcl.envs", "pathcl.curricula", "pathcl.dag",
             "pathcl.scores", "pathcl.sim", "pathcl.integrations", "pathcl.entrypoints", "pathcl.environments")
    for m, deps in graph.items():
        if m.startswith(below):
            assert "pathcl.registry" not in deps, f"{m} imports the registry, which sits above it"
