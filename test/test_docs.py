"""The README and the docs: generated pages in step with the code, no diary, no references to
files outside the repository, and a site that builds.

The diary check reads README.md, docs/**/*.md and the docstrings and comments of every Python
file (picked with `tokenize`, so that a constant in code, such as a hex number or a format
string, is never taken for prose). Dates, commit hashes and stories of test runs belong in
CHANGELOG.md and in commit messages, which it does not read.
"""

from __future__ import annotations

import importlib.util
import io
import re
import subprocess
import sys
import tokenize
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent
PY_DIRS = ("imcic_ros", "sim_node", "test", "bench", "examples", "tools")

#: What a diary leaves in prose, each pattern with the reason it is one.
DIARY = {
    # a day: what was measured or changed when
    "date": re.compile(r"\b20\d\d-\d\d-\d\d\b"),
    # a commit named by its hash: 7-12 lowercase hex digits with both a digit and a letter, not
    # part of a longer word or path
    "commit hash": re.compile(r"(?<![\w./-])(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,12}(?![\w/-])"),
    # the work's own bookkeeping: an issue, a work session or a stop, with its number
    "issue/session/stop number": re.compile(r"\b(?:issue|session|stop)s?\s+#?\d+\b", re.IGNORECASE),
    # a story of one CI run rather than a statement of how things are
    "CI story": re.compile(
        r"\bCI (?:failed|fails|lost|saw|caught|found)\b"
        r"|\bfresh[- ]clone (?:CI|run)\b"
        r"|\b(?:seen|once|twice|failed|happened) (?:once |twice )?in (?:the )?CI\b"
        r"|\bin CI,? (?:it|all|once|the test)\b"
        r"|\bin (?:one|a|the) CI run\b",
    ),
}


def _prose_of_python(path: Path) -> Iterator[tuple[int, str]]:
    """(line, text) of every comment and docstring of `path`.

    A docstring is a string token that forms a statement of its own: it follows the start of
    the file, a NEWLINE, an INDENT or a DEDENT, and a NEWLINE follows it."""
    tokens = [
        t
        for t in tokenize.generate_tokens(io.StringIO(path.read_text(encoding="utf-8")).readline)
        if t.type not in (tokenize.NL,)
    ]
    prev = tokenize.NEWLINE
    for i, tok in enumerate(tokens):
        if tok.type == tokenize.COMMENT:
            yield tok.start[0], tok.string
            continue
        if tok.type == tokenize.STRING and prev in (tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT):
            nxt = next((t for t in tokens[i + 1 :] if t.type != tokenize.COMMENT), None)
            if nxt is None or nxt.type in (tokenize.NEWLINE, tokenize.ENDMARKER):
                for k, line in enumerate(tok.string.splitlines()):
                    yield tok.start[0] + k, line
        prev = tok.type


def _prose_of_markdown(path: Path) -> Iterator[tuple[int, str]]:
    yield from enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)


def _prose() -> Iterator[tuple[Path, int, str]]:
    files = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    for path in files:
        for n, line in _prose_of_markdown(path):
            yield path, n, line
    for folder in PY_DIRS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            for n, line in _prose_of_python(path):
                yield path, n, line


def _hits(patterns: dict[str, re.Pattern[str]]) -> list[str]:
    out = []
    for path, n, line in _prose():
        for what, pattern in patterns.items():
            for m in pattern.finditer(line):
                out.append(f"{path.relative_to(ROOT)}:{n}: {what} {m.group(0)!r}: {line.strip()[:120]}")
    return out


def test_no_diary_in_the_readme_the_docs_docstrings_and_comments() -> None:
    hits = _hits(DIARY)
    assert not hits, "diary (put it in CHANGELOG.md or a commit message):\n" + "\n".join(hits)


@pytest.mark.parametrize(
    ("text", "what"),
    [
        ("measured on 2026-12-20", "date"),
        ("before d0de828 it was", "commit hash"),
        ("Against issue 12's goal", "issue/session/stop number"),
        ("session 7's run", "issue/session/stop number"),
        ("seen once in CI", "CI story"),
        ("a fresh-clone CI run", "CI story"),
    ],
)
def test_the_diary_patterns_find_a_diary(text: str, what: str) -> None:
    assert DIARY[what].search(text)


@pytest.mark.parametrize(
    "text",
    ["0x1f2e3d4c", "the 1e4 N·m limit", "the CRC-32 of the bag", "results/paper/fig9_sigma.png", "1.09951e+12",
     "make docs runs before make test", "one session per profile", "stops at its next check"],
)
def test_the_diary_patterns_leave_prose_alone(text: str) -> None:
    assert not [w for w, p in DIARY.items() if p.search(text)], text


def test_docstrings_and_comments_are_told_from_code(tmp_path: Path) -> None:
    src = tmp_path / "m.py"
    src.write_text('"""Module doc."""\nX = "in code"\n\n\ndef f() -> None:\n    """Doc of f."""\n    # a comment\n')
    assert [t for _, t in _prose_of_python(src)] == ['"""Module doc."""', '"""Doc of f."""', "# a comment"]


# Built from parts, so that this file does not cite them itself.
OUTSIDE = re.compile(r"\.\./shared|(?<![\w/])(?:" + "SCENARIO" + "|" + "INTERFACE" + r")\.md")


@pytest.mark.process  # git ls-files
def test_no_file_cites_the_specifications_outside_the_repository() -> None:
    """The scenario and the interface are docs/scenario.md and docs/interface.md; nothing in
    the repository points at files beside it."""
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    hits = []
    for name in files:
        path = ROOT / name
        if path.suffix in (".png", ".gif", ".mp4", ".mcap", ".svg") or not path.is_file():
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for n, line in enumerate(text.splitlines(), start=1):
            if OUTSIDE.search(line):
                hits.append(f"{name}:{n}: {line.strip()[:120]}")
    assert not hits, "cite docs/scenario.md or docs/interface.md instead:\n" + "\n".join(hits)


def _generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location("generate_docs", ROOT / "tools" / "generate_docs.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_the_parameters_page_is_the_current_output_of_imcic_params() -> None:
    gen = _generator()
    assert (ROOT / "docs" / "parameters.md").read_text() == gen.parameters_page(), (
        "docs/parameters.md is stale: make docs-generate"
    )


def test_the_readme_is_a_front_door() -> None:
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    image = re.search(r"!\[[^\]]*\]\((docs/images/[^)]+\.png)\)", text)
    assert image and (ROOT / image.group(1)).is_file()
    for command in ("make demo", "make test", "ros2 run imcic_ros sim_node", "imcic analyze", "imcic replay"):
        assert command in text


@pytest.mark.process  # run_offline(jobs=2): a process pool
@pytest.mark.parametrize("profile", ["paper", "realistic"])
def test_the_results_tables_are_those_of_a_fresh_run(profile: str) -> None:
    """Every table of docs/results.md, and the README's headline table, equal the tables of a
    fresh in-process run (the runs through the nodes are the same runs, bit for bit)."""
    gen = _generator()
    from imcic_ros.paper import experiments, run_offline

    reports = [r for r, _ in run_offline(experiments(profile=profile), jobs=2)]
    page = (ROOT / "docs" / "results.md").read_text()
    for table in gen.profile_tables(profile, reports):
        assert table in page, f"docs/results.md: the {profile} tables are stale (make demo && make docs-generate)"
    if profile == "paper":
        readme = (ROOT / "README.md").read_text()
        assert gen.headline_table(reports) in readme, "README.md: the headline table is stale (make docs-generate)"


@pytest.mark.process  # mkdocs build
def test_the_site_builds_strictly(tmp_path: Path) -> None:
    mkdocs = Path(sys.executable).parent / "mkdocs"
    if not mkdocs.exists():
        pytest.skip("mkdocs is not installed (requirements-dev.txt)")
    subprocess.run(
        [str(mkdocs), "build", "--strict", "--quiet", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    assert (tmp_path / "site" / "index.html").is_file()
