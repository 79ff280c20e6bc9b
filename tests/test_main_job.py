"""The main job regenerates every figure and prints the key numbers."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_main_job_writes_figures_3_to_15_and_prints_the_table(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "surveys" / "yeh_chen_1990.py"), "--out", str(tmp_path)],
                         check=True, capture_output=True, text=True)  # fmt: skip
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert [n[:5] for n in pngs] == [f"fig{k:02d}" for k in range(3, 16)]
    assert all((tmp_path / n).stat().st_size > 10_000 for n in pngs)
    assert (tmp_path / "summary.json").exists()
    keys = ("U_c (fixed", "U_c' (free", "U_c'' (free", "stable range", "r2/r1", "ratio zero", "strategy case")
    for key in keys:
        assert key in out.stdout
