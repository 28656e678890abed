"""The documentation cites only files that are in the repository, and the README stays short."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
DOCS = [REPO / "README.md", REPO / "CONTRIBUTING.md", *sorted((REPO / "docs").glob("*.md"))]
#: Folders whose files are written by the commands the docs show (gitignored outputs), not shipped files.
OUTPUT_DIRS = ("results/", "runs/")
_LINK = re.compile(r"\]\(([^)\s]+)\)")
_CODE = re.compile(r"`([^`\n]+)`")
_PATHLIKE = re.compile(r"^[\w.{},*-]+(/[\w.{},*-]*)+$")


def _expand(path: str) -> list[str]:
    """``baselines/{eppc,hpc}.py`` -> both paths."""
    parts = re.split(r"\{([^}]*)\}", path)
    choices = [[p] if i % 2 == 0 else p.split(",") for i, p in enumerate(parts)]
    return ["".join(c) for c in itertools.product(*choices)]


def cited_paths(text: str) -> tuple[list[str], list[str]]:
    """``(links, code paths)``: relative link targets, and the repository paths named in code spans."""
    links = [t.split("#")[0] for t in _LINK.findall(text) if not re.match(r"^[a-z]+:", t) and not t.startswith("#")]
    paths = []
    for span in _CODE.findall(text):
        for token in span.split():
            token = token.strip("(),;:'\"")
            if token.endswith(".md") and "/" not in token and _PATHLIKE.match("x/" + token):
                paths.append(token)  # a markdown file named alone: it must be in the repository somewhere
            elif (_PATHLIKE.match(token) and re.search(r"(\.[a-z]+|/)$", token) and not token.startswith(OUTPUT_DIRS)
                  and not token[0].isupper()):
                paths.append(token)
    return links, paths


def _exists(root: Path, path: str) -> bool:
    if "/" not in path and path.endswith(".md"):
        return any(REPO.rglob(path))
    return all(any(root.glob(p.rstrip("/"))) for p in _expand(path))


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_every_cited_file_is_in_the_repository(doc: Path) -> None:
    links, paths = cited_paths(doc.read_text())
    missing = [f"link {t}" for t in links if not _exists(doc.parent, t)]
    missing += [f"path {p}" for p in paths if not _exists(REPO, p)]
    assert not missing, f"{doc.name} cites what is not in the repository: {missing}"


def test_the_checker_finds_a_missing_file() -> None:
    links, paths = cited_paths("see [this](docs/nope.md), `baselines/{eppc,nothere}.py`, `facts.md` and "
                               "`results/demo/table.md` (an output)")
    assert links == ["docs/nope.md"] and paths == ["baselines/{eppc,nothere}.py", "facts.md"]
    assert not _exists(REPO, links[0]) and not _exists(REPO, paths[0]) and not _exists(REPO, paths[1])
    assert _exists(REPO, "baselines/{eppc,hpc}.py")


def test_readme_is_at_most_10_kb() -> None:
    assert (REPO / "README.md").stat().st_size <= 10_000
