"""The documentation: the Sphinx site builds without a warning, the generated file-format tables
are the generator's, every relative link leads to a file, and the README's test line is CI's."""

import re
import subprocess
import sys
from pathlib import Path

from jaxmoto.outputs import layout_doc

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def test_the_documentation_builds_without_warnings(tmp_path):
    # A fresh output folder: Sphinx reports a page's warnings only when it reads the page.
    run = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "docs", str(tmp_path / "html")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert (tmp_path / "html" / "file-format.html").exists()


def test_the_generated_layout_tables_are_the_generators():
    for rel, (shown, wanted) in layout_doc.generated_blocks(ROOT).items():
        assert shown == wanted, f"{rel}: the layout table is stale; run `{layout_doc.COMMAND}` from the repository root"


def test_the_layout_comparison_finds_a_changed_row(tmp_path):
    for rel in layout_doc.BLOCKS:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text((ROOT / rel).read_text().replace("| `designs/valid` |", "| `designs/validity` |"))
    stale = [rel for rel, (shown, wanted) in layout_doc.generated_blocks(tmp_path).items() if shown != wanted]
    assert stale == list(layout_doc.BLOCKS)


def test_every_relative_link_of_the_readme_and_the_docs_leads_to_a_file():
    missing = []
    for page in PAGES:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            path = target.split("#")[0]
            if path and not re.match(r"[a-z]+:", path) and not (page.parent / path).exists():
                missing.append(f"{page.relative_to(ROOT)}: {target}")
    assert not missing


def test_the_readme_test_line_is_the_one_ci_runs():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert f"```bash\n{ci}\n```" in readme
