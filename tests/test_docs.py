"""The README and the docs stay true: every repository path they (and the source) name exists, every relative link
resolves, and every python code block runs as written.

Which code blocks run (``test_python_blocks_run_as_written``):

- every fenced block labelled ``python`` in ``README.md`` and ``docs/*.md``; other labels (``bash``, ``toml``,
  none for diagrams, ...) are not run, and a label outside :data:`_LANGUAGES` (``py``, ``python3``) is an error,
  so that no python block escapes by its spelling;
- the blocks of one page run in order in one namespace, in a scratch folder as working directory, like a doctest
  session: a block may use what the blocks above it on its page defined;
- a block that needs a package the ``test`` extra does not install is marked by an HTML comment on the line
  directly above its fence, ``<!-- requires: stable_baselines3 -->`` (several: ``<!-- requires: a, b -->``, import
  names). It runs where every named module imports and is *skipped* otherwise, with the missing names as the
  reason (pytest reports it); it is compiled either way, so a syntax error shows without the package. A later
  block of the page runs without the skipped ones, so it must not need what they define unless it carries the
  same marker. A ``requires`` comment anywhere else (not directly above a python block) is an error.
"""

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


# --- code blocks and links of the README and the docs -----------------------------------------------------------

#: fence labels a page may use; only ``python`` blocks run
_LANGUAGES = {"python", "bash", "sh", "console", "toml", "json", "text", ""}
_FENCE = re.compile(r"^```\s*([\w+-]*)\s*$")
_REQUIRES = re.compile(r"^<!--\s*requires:\s*([\w.]+(?:\s*,\s*[\w.]+)*)\s*-->$")


def _pages() -> list[Path]:
    return [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))


def _fenced(path: Path) -> list[tuple[int, str, str, str]]:
    """``(line of the opening fence, label, code, the line above the fence)`` for each fenced block of ``path``."""
    lines = path.read_text().splitlines()
    out, i = [], 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if m is None:
            i += 1
            continue
        end = next((j for j in range(i + 1, len(lines)) if lines[j].strip() == "```"), None)
        assert end is not None, f"{path.relative_to(ROOT)}:{i + 1}: a code block is never closed"
        out.append((i + 1, m.group(1), "\n".join(lines[i + 1:end]) + "\n", lines[i - 1].strip() if i else ""))
        i = end + 1
    return out


def _python_blocks() -> list[tuple[Path, int, str, tuple[str, ...]]]:
    """``(page, line, code, required modules)`` for every python block of the README and the docs."""
    blocks = []
    for page in _pages():
        for line, label, code, above in _fenced(page):
            if label == "python":
                m = _REQUIRES.match(above)
                needs = tuple(s.strip() for s in m.group(1).split(",")) if m else ()
                blocks.append((page, line, code, needs))
    return blocks


_BLOCKS = _python_blocks()
#: per page: the namespace and the number of its blocks run so far (blocks run in page order)
_SESSIONS: dict[Path, tuple[dict, int, Path]] = {}


def _missing(modules: tuple[str, ...]) -> list[str]:
    import importlib.util

    missing = []
    for name in modules:
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            missing.append(name)
    return missing


def test_code_blocks_are_labelled_and_markers_sit_on_python_blocks():
    for page in _pages():
        name = page.relative_to(ROOT)
        starts = {line - 1 for line, *_ in _fenced(page)}  # the line above each fence (1-based)
        python_starts = {line - 1 for line, label, *_ in _fenced(page) if label == "python"}
        for line, label, _, _ in _fenced(page):
            assert label in _LANGUAGES, f"{name}:{line}: code block label {label!r} (run ones are 'python')"
        for no, text in enumerate(page.read_text().splitlines(), start=1):
            if "requires:" in text and text.lstrip().startswith("<!--"):
                assert _REQUIRES.match(text.strip()), f"{name}:{no}: malformed marker {text.strip()!r}"
                assert no in python_starts, (f"{name}:{no}: a requires marker must sit directly above a python block"
                                             f"{' (this one is above a non-python block)' if no in starts else ''}")


def test_the_pages_have_python_blocks():
    pages = {page.relative_to(ROOT).as_posix() for page, *_ in _BLOCKS}
    assert {"README.md", "docs/integrations.md"} <= pages
    assert any("stable_baselines3" in needs for *_, needs in _BLOCKS)  # the marker convention is in use


@pytest.mark.parametrize("block", _BLOCKS, ids=[f"{p.relative_to(ROOT)}:{line}" for p, line, *_ in _BLOCKS])
def test_python_blocks_run_as_written(block, tmp_path_factory, monkeypatch):
    page, line, code, needs = block
    name = page.relative_to(ROOT).as_posix()
    compiled = compile(code, f"{name}:{line}", "exec")  # a syntax error fails even where the block is skipped
    own = [b for b in _BLOCKS if b[0] == page]
    index = next(i for i, b in enumerate(own) if b[1] == line)
    namespace, done, cwd = _SESSIONS.get(page, (None, -1, None))
    if namespace is None or done != index:  # run out of order (-k, a failure): start the page's session again
        namespace, done, cwd = {"__name__": "__docs__"}, 0, tmp_path_factory.mktemp(name.replace("/", "-"))
    monkeypatch.chdir(cwd)
    _SESSIONS.pop(page, None)
    for earlier in own[done:index]:  # the blocks above this one that have not run in this session yet
        if not _missing(earlier[3]):
            exec(compile(earlier[2], f"{name}:{earlier[1]}", "exec"), namespace)
    missing = _missing(needs)
    if missing:
        _SESSIONS[page] = (namespace, index + 1, cwd)
        pytest.skip(f"{name}:{line} requires {', '.join(missing)} (not installed; marked <!-- requires: ... -->)")
    exec(compiled, namespace)
    _SESSIONS[page] = (namespace, index + 1, cwd)


_LINK = re.compile(r"\]\(([^)\s]+)\)")


def _anchors(path: Path) -> set[str]:
    """GitHub's anchors of the headings of ``path``: lowercased, punctuation dropped, spaces as hyphens."""
    heads = [line.lstrip("#").strip() for line in path.read_text().splitlines() if re.match(r"^#{1,6} ", line)]
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in heads}


@pytest.mark.parametrize("page", _pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    bad = []
    for m in _LINK.finditer(page.read_text()):
        target = m.group(1)
        if re.match(r"^[a-z]+:", target):
            continue  # https:, mailto:
        file, _, anchor = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        if not dest.exists():
            bad.append(target)
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(target)
    assert not bad, f"{page.relative_to(ROOT)} links to what does not exist: {bad}"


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
