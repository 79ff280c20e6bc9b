"""Showcase (3): the nearest design to Table 1 with steering strategy case B or C (section 4.5).

Case B or C: U_c' >= U_c -- the free-control critical speed U_c' (eq 20) at or above the
fixed-control one U_c (eq 10), so the rider can steer by free control up to U_c and by fixed
control above it, with no unstable gap between (case A, Table 1, has the gap U_c' = 8.4 <
U_c = 26.1 m/s).  The closed forms alone do not make the strategy work: the paper assumes the
free-control stable range runs from U_c'' up to U_c' and fixed control is stable above U_c, but an
oscillatory (wobble) boundary can cut either short -- without the last two constraints below the
nearest "case C" design has U_c = 99 m/s, far above a wobble that leaves fixed control stable
nowhere.  So the constraints are, with S the stable widths:

* ``critical_speed/free_divergence >= critical_speed/fixed`` (U_c' >= U_c: case B or C);
* ``critical_speed/free_oscillatory + stable_width/free >= critical_speed/fixed`` (the widest
  free-control stable range, which starts at U_c'', reaches U_c: no unstable gap);
* ``stable_width/fixed >= 10`` (a fixed-control stable range of at least 10 m/s above U_c).

Minimises ``distance_to_base`` -- the root sum of squares of the relative changes of the varied
parameters -- over +-50 % of Table 1 in the ten parameters that move U_c and U_c' most
(rake eps, trail t, front-frame mass m1 and position k, h1, rear-frame mass m2, rear contact b,
camber stiffnesses Cg1, Cg2, front-wheel spin inertia iyy1), with H, j, Z1 and c1 kept
consistent.  Within +-20 % of every Table 1 parameter no design is case B or C (20,000 random
designs, printed first: the smallest gap U_c - U_c' is 3.2 m/s), hence the wider box.  The speed range reaches
150 m/s: U_c' = sqrt(-1/P2) grows without bound as P2 -> 0-, so case B/C designs crowd against the
top of the range, where the critical speed ceases to exist (NaN, infeasible) -- a range ending at
60 m/s left a sliver of feasible designs (6 of 4096 sampled) that the runs kept stepping out of.
"""

from common import run_optimisation_script

import jaxmoto
from jaxmoto.survey.spec import SurveySpec

VARIED = ("eps", "t", "m1", "k", "h1", "m2", "b", "Cg1", "Cg2", "iyy1")
SPREAD = 0.5


def make_spec(quick: bool) -> SurveySpec:
    p = jaxmoto.weir_125cc()
    params = {n: {"min": getattr(p, n) * (1 - SPREAD), "max": getattr(p, n) * (1 + SPREAD)} for n in VARIED}
    return SurveySpec.from_dict({
        "name": "nearest_case_bc", "model": "yeh_chen_1990", "consistent": ["H", "j", "Z1", "c1"],
        "speeds": {"start": 1.0, "stop": 150.0, "count": 150, "bracket_step": 1.0},
        "sampling": {"method": "sobol", "count": 256 if quick else 4096, "seed": 5},
        "parameters": params,
        "objective": {"quantity": "distance_to_base", "sense": "min",
                      "constraints": ["critical_speed/free_divergence >= critical_speed/fixed",
                                      "critical_speed/free_oscillatory + stable_width/free >= critical_speed/fixed",
                                      "stable_width/fixed >= 10"],
                      "starts": 16, "iterations": 20 if quick else 200, "top": 5},
    })  # fmt: skip


def report(result) -> str:
    spec = result.spec
    base_p = spec.base_params()
    base = spec.model_info.as_dict(base_p)
    best = next(d for d in result.top if d.verified)
    rows = ["| parameter | base (Table 1, consistent) | nearest case B/C | change |", "|---|---|---|---|"]
    for a in spec.parameters:
        b, v = float(base[a.name]), result.best[a.name]
        rows.append(f"| {a.name} | {b:.5g} | {v:.5g} | {100 * (v - b) / b:+.1f} % |")
    p = jaxmoto.yeh_chen.consistent(base_p.replace(**result.best), ("H", "j", "Z1", "c1"))
    crit_b = jaxmoto.critical_speeds(base_p, speed_range=(1.0, 150.0))
    rows += ["", "| quantity | base | nearest case B/C |", "|---|---|---|"]
    rows.append(f"| distance_to_base (relative RSS) | 0 | {result.value:.4f} |")
    for n, label in (("fixed", "U_c"), ("free_divergence", "U_c'"), ("free_oscillatory", "U_c''")):
        q = f"critical_speed/{n}"
        rows.append(f"| {label} = {q} (m/s), kernel / LAPACK | {crit_b[n]:.4f} | {best.quantities[q]:.4f} / "
                    f"{best.independent[q]:.4f} |")  # fmt: skip
    rows.append(f"| strategy case | {jaxmoto.yeh_chen.strategy_case(base_p)} | {jaxmoto.yeh_chen.strategy_case(p)} |")
    for c in ("free", "fixed"):
        base_iv = jaxmoto.stable_intervals(base_p, c, speed_range=(1.0, 150.0))
        rows.append(f"| {c}-control stable ranges (m/s) | {_iv(base_iv)} | {_iv(best.stable_intervals[c])} |")
    return closest_within_20_percent() + "\n\n" + "\n".join(rows)


def closest_within_20_percent(n: int = 20000, seed: int = 0) -> str:
    """The smallest gap U_c - U_c' (closed forms, eqs 10 and 20) over ``n`` random designs with every
    Table 1 parameter but g scaled by a factor in [0.8, 1.2] (H, j, Z1, c1 consistent)."""
    import jax
    import numpy as np

    from jaxmoto.yeh_chen.closed_forms import closed_form_critical_speeds_kernel

    base = jaxmoto.weir_125cc()
    rng = np.random.default_rng(seed)
    names = [k for k in base.to_dict() if k not in ("g", "H", "j", "Z1", "c1")]
    draws = {k: getattr(base, k) * rng.uniform(0.8, 1.2, n) for k in names}
    draws["B"] = rng.uniform(0.0, 2.0, n)  # Table 1 has no damper

    def speeds(d):
        return closed_form_critical_speeds_kernel(
            jaxmoto.yeh_chen.consistent(base.replace(**d), ("H", "j", "Z1", "c1"))
        )

    Uc, Ucp = (np.asarray(x) for x in jax.jit(jax.vmap(speeds))(draws))
    gap = Uc - Ucp
    ok = np.isfinite(gap)
    return (f"within +-20 % of Table 1 ({n} random designs, {ok.sum()} with both U_c and U_c'): smallest "
            f"U_c - U_c' = {gap[ok].min():.2f} m/s; case B or C: {(gap[ok] <= 0).sum()}")  # fmt: skip


def _iv(intervals) -> str:
    return ", ".join(f"{lo:.3f}-{hi:.3f}" for lo, hi in intervals) or "none"


if __name__ == "__main__":
    run_optimisation_script(make_spec, report, description=__doc__)
