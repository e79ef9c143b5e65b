"""The front page and the manual: the README stays a front page, its links resolve, and ``docs/`` builds
with ``mkdocs build --strict`` (broken links and anchors are errors)."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys

import pytest

from helpers import REPO

LINK = re.compile(r"\]\(([^)\s]+)\)")


def github_slug(heading: str) -> str:
    """GitHub's anchor for a Markdown heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]", "", heading.strip().lstrip("#").strip()).lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(path) -> set[str]:
    fence, out = False, set()
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            fence = not fence
        elif not fence and re.match(r"#{1,6} ", line):
            out.add(github_slug(line))
    return out


def test_github_slug_by_hand():
    assert github_slug("## The dense family (GG-CNN, GR-ConvNet)") == "the-dense-family-gg-cnn-gr-convnet"
    assert github_slug("### The quickstart, measured") == "the-quickstart-measured"
    assert github_slug("## Configuration (`conf/`)") == "configuration-conf"


def test_the_readme_is_a_front_page_whose_links_resolve():
    readme = REPO / "README.md"
    assert len(readme.read_text().splitlines()) <= 250
    links = LINK.findall(readme.read_text())
    assert len(links) >= 10
    for link in links:
        if link.startswith(("http://", "https://")):
            continue
        target, _, anchor = link.partition("#")
        path = (REPO / target) if target else readme
        assert path.is_file(), f"README links to {link}, and {path} does not exist"
        if anchor:
            assert anchor in anchors(path), f"README links to {link}: no such heading in {path.name}"


def test_every_docs_page_is_in_the_nav():
    nav = (REPO / "mkdocs.yml").read_text()
    pages = sorted(p.name for p in (REPO / "docs").glob("*.md"))
    assert pages and all(f": {name}" in nav for name in pages), pages


@pytest.mark.skipif(importlib.util.find_spec("material") is None,
                    reason="mkdocs-material is not installed (the dev extra installs it)")
def test_the_docs_build_strictly(tmp_path):
    p = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(REPO / "mkdocs.yml"),
                        "-d", str(tmp_path / "site")], cwd=REPO, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert (tmp_path / "site" / "results" / "index.html").is_file()


def test_every_test_the_reliability_page_names_exists():
    """docs/reliability.md lists each guarantee with its test: every file and test function named is real."""
    text = (REPO / "docs" / "reliability.md").read_text()
    cited = re.findall(r"Tested: `(tests/[\w/]+\.py)`(?:: ([^.]*))?\.", text)
    assert len(cited) >= 15
    for path, names in cited:
        source = (REPO / path).read_text()
        for name in re.findall(r"`(test_\w+)`", names or ""):
            assert f"def {name}(" in source, f"docs/reliability.md cites {path}::{name}, which does not exist"
