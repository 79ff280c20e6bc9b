"""Every ``python -m jaxmoto analyze`` command of the README and the docs pages runs (in-process, from
the repository root, output under a temporary folder), and the output they show is what it prints."""

import json
import re
import shlex
from pathlib import Path

import pytest

from jaxmoto.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _examples():
    """``(command, shown output lines)`` of each ``$ python -m jaxmoto analyze`` line in a console block."""
    text = "".join(p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))])
    out = []
    for block in re.findall(r"```console\n(.*?)```", text, re.S):
        lines = block.splitlines()
        for i, line in enumerate(lines):
            if line.startswith("$ python -m jaxmoto analyze"):
                shown = []
                for later in lines[i + 1 :]:
                    if later.startswith("$ "):
                        break
                    shown.append(later)
                out.append((line[2:], shown))
    return out


EXAMPLES = _examples()


def test_the_readme_and_the_docs_have_analyze_examples():
    assert len(EXAMPLES) >= 3


@pytest.mark.parametrize(("command", "shown"), EXAMPLES, ids=[c for c, _ in EXAMPLES])
def test_readme_analyze_command(command, shown, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    argv = shlex.split(command)[3:]  # after "python -m jaxmoto"
    argv = [str(tmp_path / a) if a.startswith("results/") else a for a in argv]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    if "--json" in argv:
        assert json.loads(printed)["designs"]
    # The page's text is the command's (trailing spaces aside): every shown line, in order.
    got = [line.rstrip() for line in printed.splitlines()]
    assert [line.rstrip() for line in shown] == got[: len(shown)]
    if "--out" in argv:
        out = Path(argv[argv.index("--out") + 1])
        assert any(out.rglob("eigenvalues_*.png")) and any(out.rglob("bode_*.png"))
