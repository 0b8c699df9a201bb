"""The README, the documentation pages and the example scripts stay true.

- The README keeps its two first command lines, and every relative link in it (and in the
  getting-started and examples pages) names a file of the repository.
- Each section that moved out of the README is a page of the user guide, linked from it.
- The getting-started page's Python block runs.
- Each example script states its physics, cost and command, and its ``--quick`` version runs
  and computes what it says (the notebooks: tests/test_notebooks.py).
- docs/conf.py's docstring filter turns the docstrings' plain-text habits into
  reStructuredText (the site itself is built with -W in .ci/run).
"""

from __future__ import annotations

import importlib.util
import math
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
EXAMPLES = ROOT / "examples"

needs_checkout = pytest.mark.skipif(not (DOCS / "conf.py").exists(),
                                    reason="docs/ is not next to tests/")

# the README's former sections, now pages of docs/guide/ (title, page)
MOVED = {
    "Python API": "python-api",
    "Architecture": "architecture",
    "Command line": "command-line",
    "A ring in physical units: Saturn's A ring": "physical-units",
    "The run file": "run-file",
    "Checkpoints, kills and resume": "checkpoints",
    "What ringbox guarantees": "guarantees",
    "Analysis": "analysis",
    "Viscosity and the energy budget": "viscosity",
    "Synthetic occultations: the ring as Cassini saw it": "occultations",
    "Physics and numerics": "physics",
    "Performance": "performance",
    "Validation": "validation",
    "Reproducing the paper": "reproducing",
}


def _links(md: Path) -> list[str]:
    """Relative link targets of a Markdown file (images included), without anchors."""
    text = re.sub(r"```.*?```", "", md.read_text(), flags=re.S)  # code blocks hold no links
    targets = re.findall(r"\]\(([^)\s]+)\)", text) + re.findall(r'<img src="([^"]+)"', text)
    return [t.split("#")[0] for t in targets
            if not re.match(r"[a-z]+:", t) and not t.startswith("#")]


@needs_checkout
def test_readme_keeps_its_first_two_command_lines():
    lines = README.read_text().splitlines()
    start = lines.index("```") + 1
    assert lines[start].startswith("pip install . && ringbox run ")
    assert lines[start + 1].startswith("pip install '.[test]' && python -m pytest -q ")


@needs_checkout
@pytest.mark.parametrize("page", ["README.md", "docs/getting-started.md", "docs/examples.md",
                                  "docs/index.md"])
def test_relative_links_name_files_of_the_repository(page):
    path = ROOT / page
    targets = _links(path)
    assert targets, f"{page} has no links"
    missing = [t for t in targets if not (path.parent / t).exists()]
    assert not missing, f"{page} links to files that do not exist: {missing}"


@needs_checkout
def test_every_moved_section_is_a_guide_page_linked_from_the_readme_and_the_guide():
    readme_links = {(ROOT / t).resolve() for t in _links(README)}
    guide_index = (DOCS / "guide" / "index.md").read_text()
    for title, page in MOVED.items():
        path = DOCS / "guide" / f"{page}.md"
        assert path.read_text().splitlines()[0] == f"# {title}"
        assert path.resolve() in readme_links, f"the README does not link {path.name}"
        assert re.search(rf"^{re.escape(page)}$", guide_index, re.M), \
            f"docs/guide/index.md's toctree lacks {page}"
    # the README itself is short now: the long sections live in the guide
    assert len(README.read_text().splitlines()) < 150


@needs_checkout
def test_getting_started_python_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = (DOCS / "getting-started.md").read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    code = re.sub(r"orbits=\d+(\.\d*)?", "orbits=0.01", block)  # the same calls, but short
    namespace: dict = {}
    exec(compile(code, "getting-started.md", "exec"), namespace)
    assert namespace["same"].timeseries.n_rows == namespace["series"].n_rows > 0
    assert namespace["last"].pos.shape == (300, 3)


# --- the example scripts -------------------------------------------------------------------

SCRIPTS = sorted(EXAMPLES.glob("*.py"))


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(f"example_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@needs_checkout
def test_there_are_four_example_scripts_listed_on_the_examples_page():
    names = {p.name for p in SCRIPTS}
    assert names >= {"first_run.py", "paper_analysis.py", "saturn_a_ring.py",
                     "parameter_study.py"}
    page = (DOCS / "examples.md").read_text()
    assert all(f"({'../examples/' + name})" in page for name in names)


@needs_checkout
@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.stem)
def test_example_docstring_states_physics_cost_and_command(path):
    doc = _load(path).__doc__
    for part in ("Physics.", "Cost.", "Command:"):
        assert part in doc, f"{path.name}'s docstring lacks {part!r}"
    assert f"python examples/{path.name}" in doc
    assert "--quick" in doc


def _run(path: Path, tmp_path, *args):
    return _load(path).main([*args, "--quick", "--out", str(tmp_path)])


@needs_checkout
def test_first_run_example(tmp_path, capsys):
    result = _run(EXAMPLES / "first_run.py", tmp_path)
    for name in ("vx_rms", "vy_rms", "vz_rms"):
        assert 0.5 < result[name] < 10, result  # r_h Omega: a ring, not a blown-up state
    assert (tmp_path / "first_run.h5").exists()
    assert (tmp_path / "first_run-snapshot.png").stat().st_size > 1000
    assert "vx_rms = " in capsys.readouterr().out


@needs_checkout
def test_paper_analysis_example_makes_and_analyses_a_run(tmp_path):
    summary = _run(EXAMPLES / "paper_analysis.py", tmp_path)
    assert summary["n"] == 200 and summary["tau"] == pytest.approx(1.2, rel=0.02)
    assert math.isfinite(summary["vx_rms"]) and math.isfinite(summary["Q"])
    assert summary["t_min"] == pytest.approx(0.5)  # the second half of its 1-orbit run
    assert (tmp_path / "paper_analysis-timeseries.png").exists()
    assert len(list(tmp_path.glob("paper_analysis-*.png"))) >= 5


@needs_checkout
def test_saturn_a_ring_example_reports_in_si(tmp_path):
    summary = _run(EXAMPLES / "saturn_a_ring.py", tmp_path)
    # what the ring was given: 400 kg/m^2, radii 0.5-5 m, a box of one lambda_cr (~61 m)
    assert summary["sigma"] == pytest.approx(400.0, rel=0.05)
    assert 0.5 <= summary["r_min"] < 1.0 and 3.0 < summary["r_max"] <= 5.0
    assert summary["lx"] == pytest.approx(61.0, rel=0.03)
    # the small particles are hotter: number-weighted above mass-weighted (mm/s)
    assert summary["vx_rms"] > summary["vx_rms_m"] > 0
    assert (tmp_path / "a_ring-snapshot.png").exists()


@needs_checkout
def test_parameter_study_example(tmp_path):
    rows = _run(EXAMPLES / "parameter_study.py", tmp_path)
    assert [r["tau"] for r in rows] == [0.1, 0.4]
    assert [r["n"] for r in rows] == [77, 308]  # tau fixes N in the 30 r_h box
    assert all(0.5 < r["vx_rms"] < 10 and r["Q"] > 0 for r in rows)
    assert (tmp_path / "table1_small.png").exists()


# --- docs/conf.py's docstring filter ---------------------------------------------------------


@pytest.fixture(scope="module")
def rst_docstring():
    pytest.importorskip("sphinx")
    spec = importlib.util.spec_from_file_location("ringbox_docs_conf", DOCS / "conf.py")
    conf = importlib.util.module_from_spec(spec)
    saved = list(sys.path)
    try:
        spec.loader.exec_module(conf)
    finally:
        sys.path[:] = saved
    return conf.rst_docstring


@needs_checkout
def test_bars_become_literal_outside_quotes_and_literal_blocks(rst_docstring):
    lines = ["the modulus |dx| and ``a|b``", "Layout::", "", "    |x| kept", "after |y|"]
    assert rst_docstring(lines) == [r"the modulus \|dx\| and ``a|b``", "Layout::", "",
                                    "    |x| kept", r"after \|y\|"]


@needs_checkout
def test_lists_touching_paragraphs_get_blank_lines(rst_docstring):
    lines = ["Three conditions:", "- one;", "  still one", "- two.", "The end.", "",
             "- alone", "", "text"]
    assert rst_docstring(lines) == ["Three conditions:", "", "- one;", "  still one", "- two.",
                                    "", "The end.", "", "- alone", "", "text"]
