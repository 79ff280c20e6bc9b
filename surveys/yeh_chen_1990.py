"""Main job: reproduce Yeh & Chen (1990) for Table 1.

Regenerates Figs 3-15 as PNGs under ``results/yeh_chen_1990/`` and prints the paper's key
numbers next to what the paper reports.  Run: ``python surveys/yeh_chen_1990.py [--out DIR]``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import jaxmoto

jaxmoto.configure_jax()  # an entry point: float64 and the compilation cache

import jaxmoto  # noqa: E402
from jaxmoto.plots import paper_figures  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def summary(p: jaxmoto.Params) -> dict:
    crit = jaxmoto.critical_speeds(p)
    cc = jaxmoto.curvature_coefficients(p)
    free = jaxmoto.stable_intervals(p, "free")
    fixed = jaxmoto.stable_intervals(p, "fixed")
    return {
        "U_c (fixed, eq 10) [m/s]": crit["fixed"],
        "U_c' (free divergence, eq 20) [m/s]": crit["free_divergence"],
        "U_c'' (free oscillatory) [m/s]": crit["free_oscillatory"],
        "free-control stable range [m/s]": free,
        "fixed-control stable range [m/s]": fixed,
        "r1 [1/m/rad]": float(cc.r1),
        "r2 [1/m/rad]": float(cc.r2),
        "r2/r1": float(cc.r2 / cc.r1),
        "mean Cg/Ca of the tyres": 0.5 * (p.Cg1 / p.Ca1 + p.Cg2 / p.Ca2),
        "P1 [s^2/m^2]": float(cc.P1),
        "r3 [1/m/(N m)]": float(cc.r3),
        "r4 [1/m/rad]": float(cc.r4),
        "P2 [s^2/m^2]": float(cc.P2),
        "roll-response ratio zero at [m/s]": jaxmoto.roll_ratio_zero_speed(p),
        "lateral-response ratio extreme at [m/s]": jaxmoto.sideslip_zero_speed(p),
        "strategy case (section 4.5)": jaxmoto.strategy_case(p),
    }


PAPER = {
    "U_c (fixed, eq 10) [m/s]": "about 26",
    "U_c' (free divergence, eq 20) [m/s]": "about 8",
    "U_c'' (free oscillatory) [m/s]": "about 6",
    "free-control stable range [m/s]": "6-8",
    "fixed-control stable range [m/s]": "above U_c",
    "r2/r1": "about 0.07",
    "mean Cg/Ca of the tyres": "close to r2/r1",
    "P1 [s^2/m^2]": "< 0 (oversteer)",
    "r3 [1/m/(N m)]": "< 0",
    "r4 [1/m/rad]": "< 0",
    "P2 [s^2/m^2]": "< 0",
    "roll-response ratio zero at [m/s]": "about 7.5",
    "lateral-response ratio extreme at [m/s]": "about 16",
    "strategy case (section 4.5)": "A",
}


def _fmt(v) -> str:
    if isinstance(v, float):
        return "none in range" if math.isnan(v) else f"{v:.6g}"
    if isinstance(v, list):
        return ", ".join(f"{a:.4f}-{b:.4f}" for a, b in v) or "none"
    return str(v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "yeh_chen_1990",
                    help="output folder for the PNGs and summary.json")  # fmt: skip
    args = ap.parse_args(argv)
    p = jaxmoto.weir_125cc()
    table = summary(p)
    width = max(map(len, table))
    print(f"Yeh & Chen (1990), Table 1 (Weir & Zellner 125 cc), jaxmoto {jaxmoto.__version__}")
    print(f"{'quantity':<{width}}  {'jaxmoto':>22}  paper")
    for key, value in table.items():
        print(f"{key:<{width}}  {_fmt(value):>22}  {PAPER.get(key, '')}")
    paths = paper_figures(p, args.out)
    (args.out / "summary.json").write_text(json.dumps(table, indent=2, default=str) + "\n")
    print(f"\nwrote {len(paths)} figures and summary.json to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
