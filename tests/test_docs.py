"""The README and docs/ name only files that exist in the repository, link only to headings that exist,
and nothing in the repository refers to files outside it (issue 17)."""

from __future__ import annotations

import glob
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "models" / "urdf" / "README.md"]
TOP = ("pinsts", "tests", "benchmarks", "examples", "docs", "models", "results")
LINK = re.compile(r"\]\(([^)\s]+)\)")
CODE_PATH = re.compile(r"`((?:%s)/[A-Za-z0-9_./*-]+)`" % "|".join(TOP))


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    return {_slug(line.lstrip("#")) for line in path.read_text().splitlines() if line.startswith("#")}


def _tracked() -> list[Path]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [ROOT / name for name in out.splitlines()]


@pytest.mark.parametrize("doc", DOCS, ids=[str(p.relative_to(ROOT)) for p in DOCS])
def test_links_point_to_files_and_headings_that_exist(doc):
    text = doc.read_text()
    for target in LINK.findall(text):
        if re.match(r"[a-z]+://", target) or target.startswith("mailto:"):
            continue
        path, _, anchor = target.partition("#")
        resolved = (doc.parent / path).resolve() if path else doc
        assert resolved.is_relative_to(ROOT), f"{doc.name} links outside the repository: {target}"
        assert resolved.exists(), f"{doc.name} links to a missing file: {target}"
        if anchor and resolved.suffix == ".md":
            assert anchor in _anchors(resolved), f"{doc.name}: no heading #{anchor} in {path or doc.name}"


@pytest.mark.parametrize("doc", DOCS, ids=[str(p.relative_to(ROOT)) for p in DOCS])
def test_every_repository_path_named_exists(doc):
    for name in CODE_PATH.findall(doc.read_text()):
        name = name.rstrip(".")
        assert glob.glob(str(ROOT / name)), f"{doc.relative_to(ROOT)} names {name}, which does not exist"


def test_the_readme_starts_with_the_two_commands_and_how_to_run_pinsts():
    first_screen = "\n".join((ROOT / "README.md").read_text().splitlines()[:20])
    for needed in ("make demo", "make test", ".venv/bin/pinsts", "source .venv/bin/activate"):
        assert needed in first_screen, needed


def test_nothing_refers_to_files_outside_the_repository():
    pattern = re.compile(r"\.\./shared|SPEC\s*(§|section)")
    for path in _tracked():
        if path.suffix not in (".py", ".md", ".toml", ".txt", ".cfg", ".json") and path.name != "Makefile":
            continue
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
            where = f"{path.relative_to(ROOT)}:{number}"
            assert not pattern.search(line), f"{where} refers outside the repository: {line.strip()}"


def test_the_architecture_module_map_is_the_package():
    """docs/architecture.md's module map names every module of pinsts, and each one it names imports."""
    import importlib
    import pkgutil

    import pinsts

    text = (ROOT / "docs" / "architecture.md").read_text()
    table = text.split("## Module map", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"^\| `(pinsts(?:\.\w+)*)` \|", table, flags=re.M))
    from pinsts import core

    if not core.available():  # built without a compiler: tests/test_core.py says so
        named.discard("pinsts._core")
    package = {"pinsts"} | {m.name for m in pkgutil.walk_packages(pinsts.__path__, "pinsts.")}
    if not (core.available() and core.module().cpu_has_avx2_fma()) or "pinsts._kernels" not in package:
        named.discard("pinsts._kernels")  # not built (not x86-64), or not for this CPU: not to be loaded
        package.discard("pinsts._kernels")
    for name in sorted(named):
        importlib.import_module(name)  # raises if the map names a module that is not there
    assert named == package, (sorted(package - named), sorted(named - package))
