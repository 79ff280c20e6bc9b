"""Main job: reproduce Yeh & Chen (1990) for Table 1.

Regenerates Figs 3-15 as PNGs under ``results/yeh_chen_1990/`` and prints the paper's key
numbers next to what the paper reports.  Run: ``python surveys/yeh_chen_1990.py [--out DIR]``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

import jaxmoto

jaxmoto.configure_jax()  # an entry point: float64 and the compilation cache

import jaxmoto  # noqa: E402
from jaxmoto.outputs.paper_figures import paper_figures  # noqa: E402
from jaxmoto.yeh_chen.modes import mode_names  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def summary(p: jaxmoto.yeh_chen.Params) -> dict:
    crit = jaxmoto.critical_speeds(p)
    cc = jaxmoto.yeh_chen.curvature_coefficients(p)
    free = jaxmoto.stable_intervals(p, "free")
    fixed = jaxmoto.stable_intervals(p, "fixed")
    return {
        "U_c (fixed, eq 10) [m/s]": crit["fixed"],
        "U_c' (free divergence, eq 20) [m/s]": crit["free_divergence"],
        "U_c'' (free oscillatory) [m/s]": crit["free_oscillatory"],
        "free-control stable range [m/s]": free,
        "fixed-control stable range [m/s]": fixed,
        **_beyond_the_paper(p, "fixed", crit["fixed"], "fixed-control boundary ending the stable range"),
        **_beyond_the_paper(p, "free", crit["free_divergence"], "free-control boundary above U_c'"),
        "r1 [1/m/rad]": float(cc.r1),
        "r2 [1/m/rad]": float(cc.r2),
        "r2/r1": float(cc.r2 / cc.r1),
        "mean Cg/Ca of the tyres": 0.5 * (p.Cg1 / p.Ca1 + p.Cg2 / p.Ca2),
        "P1 [s^2/m^2]": float(cc.P1),
        "r3 [1/m/(N m)]": float(cc.r3),
        "r4 [1/m/rad]": float(cc.r4),
        "P2 [s^2/m^2]": float(cc.P2),
        "roll-response ratio zero at [m/s]": jaxmoto.yeh_chen.roll_ratio_zero_speed(p),
        "lateral-response ratio extreme at [m/s]": jaxmoto.yeh_chen.sideslip_zero_speed(p),
        "strategy case (section 4.5)": jaxmoto.yeh_chen.strategy_case(p),
    }


def _beyond_the_paper(p: jaxmoto.yeh_chen.Params, control: str, above: float, key: str) -> dict:
    """The boundary above the paper's last critical speed of ``control``: its speed (``key``),
    kind, mode and the stability class just above it.

    The paper's figures stop at 50 m/s (fixed) and 40 m/s (Fig. 10, free); the search range
    (0.5-60 m/s) goes further.  The mode is named from the eigenvectors of the eigenvalue that
    crosses (:func:`jaxmoto.yeh_chen.modes.mode_names`), its frequency is Im(lambda)/(2 pi) there.
    """
    found = [b for b in jaxmoto.stability_boundaries(p, control) if b.speed > above + 1e-6]
    if not found:
        return {}
    b = found[0]
    lam, names = mode_names(p, [b.speed], control)
    crossing = int(np.argmin(np.abs(lam[0].real)))  # the eigenvalue on the imaginary axis
    what = f"{b.kind}, {'destabilising' if b.destabilising else 'stabilising'}: {names[0, crossing]}"
    if b.kind == "oscillatory":
        what += f" at {abs(lam[0, crossing].imag) / (2 * np.pi):.3g} Hz"
    what += f"; above it: {jaxmoto.classify(p, b.speed + 0.1, control).name.lower()}"
    return {f"{key} [m/s]": b.speed, f"{key}: kind, mode": what}


PAPER = {
    "U_c (fixed, eq 10) [m/s]": "about 26",
    "U_c' (free divergence, eq 20) [m/s]": "about 8",
    "U_c'' (free oscillatory) [m/s]": "about 6",
    "free-control stable range [m/s]": "6-8",
    "fixed-control stable range [m/s]": "above U_c",
    "fixed-control boundary ending the stable range [m/s]": "beyond what the paper reports (Fig. 8 stops at 50)",
    "free-control boundary above U_c' [m/s]": "beyond what the paper reports (Fig. 10 stops at 40)",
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
