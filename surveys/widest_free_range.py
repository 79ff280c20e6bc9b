"""Showcase (2): the widest free-control stable speed range within +-20 % of Table 1.

Varies rake eps, trail t, front-frame mass m1 and its position (k ahead of O, height h1) within
+-20 % of Table 1, and the steering damper B from 0 (Table 1) to 2 N m s/rad; H, j, Z1 and c1 are
kept consistent with them (``consistent``), so the base design is Table 1 with those four
recomputed.  Maximises ``stable_width/free`` (the widest interval of speeds, 1-40 m/s, in which the
free-control motorcycle is stable) with :func:`jaxmoto.optimize`; the optimum is confirmed by
LAPACK eigenvalues and brentq.
"""

from common import run_optimisation_script

import jaxmoto
from jaxmoto.survey.spec import SurveySpec

RANGES = {"eps": 0.2, "t": 0.2, "m1": 0.2, "k": 0.2, "h1": 0.2}
DAMPER = (0.0, 2.0)  # N m s/rad: Table 1 has none, so +-20 % of it would be no range at all


def make_spec(quick: bool) -> SurveySpec:
    p = jaxmoto.weir_125cc()
    params = {n: {"min": getattr(p, n) * (1 - f), "max": getattr(p, n) * (1 + f)} for n, f in RANGES.items()}
    params["B"] = {"min": DAMPER[0], "max": DAMPER[1]}
    return SurveySpec.from_dict({
        "name": "widest_free_range", "model": "yeh_chen_1990", "consistent": ["H", "j", "Z1", "c1"],
        "speeds": {"start": 1.0, "stop": 40.0, "count": 40, "bracket_step": 0.25},
        "sampling": {"method": "sobol", "count": 128 if quick else 1024, "seed": 11},
        "parameters": params,
        "objective": {"quantity": "stable_width/free", "sense": "max", "starts": 16,
                      "iterations": 20 if quick else 150, "top": 5},
    })  # fmt: skip


def report(result) -> str:
    spec = result.spec
    base = spec.model_info.as_dict(spec.base_params())
    best = result.top[0] if result.top[0].verified else next(d for d in result.top if d.verified)
    rows = ["| parameter | range | base (Table 1, consistent) | optimum | change |", "|---|---|---|---|---|"]
    for a in spec.parameters:
        b, v = float(base[a.name]), result.best[a.name]
        change = f"{100 * (v - b) / b:+.1f} %" if b else f"{v - b:+.4g}"
        rows.append(f"| {a.name} | {a.min:.5g}-{a.max:.5g} | {b:.5g} | {v:.5g} | {change} |")
    base_iv = jaxmoto.stable_intervals(spec.base_params(), "free", speed_range=(1.0, 40.0))
    opt_iv = best.stable_intervals["free"]
    rows += ["", "| quantity | base | optimum |", "|---|---|---|"]
    rows.append(f"| free-control stable range (m/s) | {_iv(base_iv)} | {_iv(opt_iv)} |")
    rows.append(f"| stable_width/free (m/s), kernel | {max((h - lo for lo, h in base_iv), default=0):.4f} | "
                f"{result.value:.6f} |")  # fmt: skip
    rows.append(f"| stable_width/free (m/s), LAPACK + brentq | | {result.independent_value:.6f} |")
    crit = jaxmoto.critical_speeds(spec.base_params(), speed_range=(1.0, 40.0))
    for n in ("free_oscillatory", "free_divergence", "fixed"):
        q = f"critical_speed/{n}"
        rows.append(f"| {q} (m/s) | {crit[n]:.4f} | {best.quantities[q]:.4f} |")
    return "\n".join(rows)


def _iv(intervals) -> str:
    return ", ".join(f"{lo:.4f}-{hi:.4f}" for lo, hi in intervals) or "none"


if __name__ == "__main__":
    run_optimisation_script(make_spec, report, description=__doc__)
