"""Every repository path named in the source, the README and the docs exists (so references cannot rot)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "pathcl"

#: a path-like token: top-level folders of the repo, or a module path inside the package
_PATH = re.compile(
    r"(?<![\w./<{:-])((?:docs|tests|benchmarks|examples|results|src|\.ci|agents|curricula|envs|evaluate|experiments|"
    r"integrations|train)/[\w./*-]*[\w*-](?:\.(?:py|md|json|toml|png|txt|tex))?)"
)
#: documents that must be named by their path in the repo (bare names used to point at files outside it)
_BARE_DOCS = re.compile(r"(?<![\w/.-])(DESIGN\.md|design\.md|leaper\.md|leaper-rules\.md)")


def _texts() -> list[Path]:
    files = sorted(PACKAGE.rglob("*.py")) + [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
    files += sorted((ROOT / "benchmarks").glob("*.py")) + sorted((ROOT / "examples").rglob("*.py"))
    return [f for f in files if f.is_file()]


#: a path written ``owner/repo:path`` is another repository's and is not checked.
#: folders whose every named path is ours; other prefixes (``src/``, ``envs/``, ...) also name files of other
#: repositories (dcd's ``envs/runners/adversarial_runner.py``, Procgen's ``src/games/leaper.cpp``), so a path there
#: is checked when its folder is one of ours
_OURS = ("docs/", "tests/", "benchmarks/", "examples/", "results/", ".ci/")


def _exists(token: str) -> bool:
    token = token.rstrip(".")
    if any(c in token for c in "*<>{}"):  # templates and globs name no one file
        return True
    for base in (ROOT, PACKAGE):
        if (base / token).exists():
            return True
    if token.startswith(_OURS):
        return False
    parent = token.rpartition("/")[0]
    return not any((base / parent).is_dir() for base in (ROOT, PACKAGE))


@pytest.mark.parametrize("path", _texts(), ids=lambda p: str(p.relative_to(ROOT)))
def test_named_repo_paths_exist(path):
    text = path.read_text()
    missing = sorted({m.group(1) for m in _PATH.finditer(text) if not _exists(m.group(1))})
    assert not missing, f"{path.relative_to(ROOT)} names paths that do not exist: {missing}"


@pytest.mark.parametrize("path", _texts(), ids=lambda p: str(p.relative_to(ROOT)))
def test_documents_are_named_by_their_repo_path(path):
    if path.parent == ROOT / "docs":
        return  # documents in docs/ name each other by their names: they lie side by side
    text = path.read_text()
    bare = sorted({(text.count("\n", 0, m.start()) + 1, m.group(1)) for m in _BARE_DOCS.finditer(text)})
    assert not bare, f"{path.relative_to(ROOT)}: name these as docs/<file> (line, name): {bare}"


def test_the_design_document_is_in_the_repo():
    text = (ROOT / "docs" / "design.md").read_text()
    for heading in ("## Layers", "## The training loop", "## The run directory", "Adding an environment",
                    "Adding a curriculum:"):
        assert heading in text, heading


def test_published_run_files_are_not_ignored_by_git():
    """The per-run files beside a published report (``results/**/runs/<run>/``) are part of the repository: a
    ``runs/`` pattern in ``.gitignore`` once kept them out of every commit while they existed on disk."""
    import shutil
    import subprocess

    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    published = sorted(ROOT.glob("results/**/runs/*/config.json"))
    probes = [str(p.relative_to(ROOT)) for p in published] or ["results/x/runs/x-s0/config.json"]
    probes.append("results/x/runs/x-s0/metrics.jsonl")  # a future report's files too
    out = subprocess.run(["git", "check-ignore", "--no-index", *probes], cwd=ROOT, capture_output=True, text=True)
    assert out.stdout.split() == [], f"ignored by .gitignore: {out.stdout.split()}"
    tracked = subprocess.run(["git", "ls-files", "results"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    untracked = [p for p in probes[:len(published)] if p not in tracked]
    assert not untracked, f"published run files not committed: {untracked[:5]}"
