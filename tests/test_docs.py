"""The README and the report cite what the repository ships, and say what the code does."""

import dataclasses
import re
from pathlib import Path

import soarbench
import soarbench.controllers
from soarbench.report import paper, paper_sections

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text(encoding="utf-8")


def test_the_names_the_readme_uses_exist():
    assert soarbench.Controller is soarbench.controllers.Controller
    assert soarbench.Observation is soarbench.controllers.Observation


def test_every_relative_link_of_the_readme_is_in_the_repository():
    targets = re.findall(r"\]\(([^)#\s]+)\)", README) + re.findall(r"`((?:\.\./|docs/)[^`\s]+\.md)`", README)
    assert "docs/spec.md" in targets
    for target in targets:
        if "://" in target:
            continue
        path = (REPO / target).resolve()
        assert REPO in path.parents and path.exists(), target
    assert "../shared" not in README


def test_the_report_cites_the_shipped_spec():
    spec = (REPO / "docs" / "spec.md").read_text(encoding="utf-8")
    assert "## 1. The reference experiment" in spec and "## 2. Beyond the paper" in spec
    for module in (paper_sections, paper):
        text = Path(module.__file__).read_text(encoding="utf-8")
        assert "docs/spec.md section 1" in text and "SPEC.md section" not in text


def test_make_bench_takes_the_shipped_references_as_the_readme_says():
    makefile = (REPO / "Makefile").read_text(encoding="utf-8")
    bench = makefile.split("\nbench:", 1)[1].split("\n\n", 1)[0]
    optimal = [line for line in bench.splitlines() if "soarbench optimal" in line]
    # takes what is shipped, solves nothing (a turbulent seed without a shipped reference would take an hour)
    assert optimal and all("--shipped none" not in line and "--shipped-only" in line for line in optimal)
    quick_start = README.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    assert "shipped" in quick_start and "fresh clone" in quick_start


def test_the_readme_solves_the_paper_references_as_make_bench_does():
    commands = [line for line in README.splitlines() if line.startswith("soarbench optimal --suite paper ")]
    assert commands and all("--max-seeds 5" in line for line in commands)


def test_the_readme_lists_every_observation_field_and_the_clipping():
    section = README.split("## Write your own controller", 1)[1]
    for field in dataclasses.fields(soarbench.Observation):
        assert f"`{field.name}`" in section, field.name
    assert "clipped" in section


# the pages the README points to for what it leaves out (one topic each)
GUIDE_PAGES = ("model", "running", "results", "controllers", "suite-format", "extending", "optimal")


def test_the_readme_is_a_guide_and_points_to_every_guide_page():
    assert len(README.splitlines()) <= 450  # a guide: field tables and long explanations live in docs/
    for page in GUIDE_PAGES:
        assert f"(docs/{page}.md)" in README, page


def test_every_relative_link_of_the_guide_pages_is_in_the_repository():
    for page in GUIDE_PAGES:
        path = REPO / "docs" / f"{page}.md"
        for target in re.findall(r"\]\(([^)#\s]+)\)", path.read_text(encoding="utf-8")):
            if "://" not in target:
                assert (path.parent / target).resolve().exists(), (page, target)
