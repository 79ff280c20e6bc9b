"""Showcase 1 of issue 11: which parameters set U_c, U_c' and U_c'', globally and locally?

Every parameter of Table 1 (Yeh & Chen 1990; Weir's 125 cc motorcycle) varies by +-20 % around
its value, uniformly and independently, except

* the derived H, j, Z1 and c1, recomputed from the varied masses and geometry
  (``consistent = ["H", "j", "Z1", "c1"]``: H from the masses and heights, j = hb - h1, Z1 from
  statics, c1 from the steering geometry), so every design is a consistent motorcycle;
* the steering damper B, 0 in Table 1 (no range), and g (not in Table 1).

That is 25 parameters, sampled with Saltelli's design (``method = "saltelli"``, N base samples:
N (2 * 25 + 2) = 52 N designs).  Globally: SALib's first-order and total Sobol indices S1, ST of
the three critical speeds (:func:`jaxmoto.sobol_indices`; stored in the file's
``/sensitivity/`` group, bar charts ``sobol_<quantity>.png``).  Locally, at the base design (Table
1 with H, j, Z1, c1 made consistent): the elasticities ``E = d ln U / d ln p`` from JAX
(:func:`jaxmoto.elasticities`), with the derived parameters following their inputs by the chain
rule, as they do in the survey.  For a response linear in the parameters' relative changes, all
of equal range, S1 = E^2 / sum E^2: the column ``E^2 share`` says where the local picture is
the global one.

Missing critical speeds.  In this box U_c, U_c' or U_c'' does not exist in 1-60 m/s for a
sizeable share of the designs (fixed or free understeer: no divergence at any speed; a weave
that never stabilises; rarely, a U_c' below 1 m/s), which the file stores as NaN.  The indices
here are those of the speed censored at the end of the range it lies beyond (:func:`censored`:
U_c and U_c' from their closed forms, understeer as "none below 60 m/s"; no U_c'' as not below
60 m/s), so they also say which parameters decide whether the critical speed exists at all.  (Dropping the base samples
that hold a NaN, ``nan="drop"``, would keep too few of them: each block has 52 designs; a single
``nan=60.0`` would put the few speeds below the range at the wrong end.)

``python surveys/sensitivity.py [--base-samples N]`` (default N = 1024: 53,248 designs; one
worker process unless ``--workers`` says otherwise); ``--quick`` is N = 32.
"""

import copy
import dataclasses
import sys

import jax
import numpy as np
from common import run_script

import jaxmoto
from jaxmoto.outputs.sensitivity_figures import plot_sobol_indices
from jaxmoto.outputs.sobol import sobol_indices, store_sobol_indices
from jaxmoto.survey.spec import SurveySpec
from jaxmoto.yeh_chen.closed_forms import closed_form_critical_speeds_kernel
from jaxmoto.yeh_chen.params import PARAMETER_NAMES

#: The quantities and their names in the paper.
QUANTITIES = {"critical_speed/fixed": "U_c", "critical_speed/free_divergence": "U_c'",
              "critical_speed/free_oscillatory": "U_c''"}  # fmt: skip
DERIVED = ("H", "j", "Z1", "c1")
FIXED = ("B", "g")  # B = 0 in Table 1 (a +-20 % range of 0 is empty); g is not a design parameter
SPREAD = 0.2
BASE_SAMPLES = 1024
STOP = 60.0  # m/s, the top of the speed range


def _base_samples(argv) -> int:
    if "--base-samples" in argv:
        i = argv.index("--base-samples")
        n = int(argv[i + 1])
        del argv[i : i + 2]
        return n
    return BASE_SAMPLES


def make_spec(quick: bool, n_base: int = BASE_SAMPLES) -> SurveySpec:
    p = jaxmoto.weir_125cc().to_dict()
    ranges = {}
    for k, v in p.items():
        if k in DERIVED or k in FIXED:
            continue
        lo, hi = sorted((v * (1 - SPREAD), v * (1 + SPREAD)))  # Ixz < 0
        ranges[k] = {"min": lo, "max": hi}
    return SurveySpec.from_dict({
        "name": "sensitivity",
        "model": "yeh_chen_1990",
        "consistent": list(DERIVED),
        "chunk": 1024,
        # U_c reaches about 40 m/s in this box; 60 m/s leaves room.  Boundaries are bracketed on a
        # 0.25 m/s grid, refined to round-off; the stored class grid is coarse (it is not used).
        "speeds": {"start": 1.0, "stop": STOP, "count": 60, "bracket_step": 0.25},
        "sampling": {"method": "saltelli", "count": 32 if quick else n_base, "seed": 1990},
        "parameters": ranges,
        "rerun": {"root_loci": [0]},
    })  # fmt: skip


#: The censoring rule, stored as the indices' ``nan`` attribute.
CENSORING = "censored at the speed range's ends (U_c, U_c' from their closed forms; no U_c'': the top)"


def censored(result, q: str) -> tuple[np.ndarray, np.ndarray]:
    """The stored critical speed of every design, NaN (none in the speed range) replaced by the end
    of the range it lies beyond, and a mask of the designs replaced by the start.

    U_c and U_c' are closed forms, sqrt(-1/P1) and sqrt(-1/P2) (eqs (10), (20)): a value outside
    the range is clipped to it, understeer (P >= 0: no critical speed at any speed) counts as the
    top.  U_c'' is the lowest oscillatory boundary of free control (where the weave stabilises):
    none in the range counts as the top, "not below 60 m/s".
    """
    name = q.rpartition("/")[2]
    y = np.array(result.designs["critical_speed"][name], dtype=np.float64)
    lo, hi = result.points["speed"][[0, -1]]
    missing = np.isnan(y) & (result.designs["valid"] == 0)  # invalid designs stay NaN: refused
    if name == "free_oscillatory":
        y[missing] = hi
    else:
        p = jaxmoto.yeh_chen.Params(**{k: result.designs[k][missing] for k in PARAMETER_NAMES})
        u = np.asarray(closed_form_critical_speeds_kernel(p)[0 if name == "fixed" else 1])
        y[missing] = np.clip(np.where(np.isnan(u), np.inf, u), lo, hi)
    return y, missing & (y <= lo)


def indices(result) -> dict:
    """Sobol indices of the three critical speeds, censored at the speed range's ends (:func:`censored`)."""
    out = {}
    for q in QUANTITIES:
        r = dataclasses.replace(result, designs=copy.deepcopy(result.designs))
        r.designs["critical_speed"][q.rpartition("/")[2]] = censored(result, q)[0]
        out[q] = dataclasses.replace(sobol_indices(r, q, seed=1), nan=CENSORING)
    return out


def figures(result):
    return {f"sobol_{q.rpartition('/')[2]}": plot_sobol_indices(s, title=f"Sobol indices of {QUANTITIES[q]} "
            f"({q}), Table 1 +-20 %") for q, s in indices(result).items()}  # fmt: skip


def local_elasticities(spec: SurveySpec) -> dict:
    """``{quantity: {parameter: d ln U / d ln p}}`` at the base design, the derived parameters
    recomputed from the varied ones (chain rule through :func:`jaxmoto.yeh_chen.consistent`, whose
    Jacobian is JAX's): ``E_i = e_i + sum_d e_d (d ln d / d ln p_i)``, e from :func:`jaxmoto.elasticities`."""
    p = spec.base_params()
    names = list(spec.varied)

    def derived(x):
        return {d: getattr(jaxmoto.yeh_chen.consistent(p.replace(**x), DERIVED), d) for d in DERIVED}

    x0 = {k: float(getattr(p, k)) for k in names}
    d0, jac = derived(x0), jax.jacfwd(derived)(x0)
    out = {}
    for q in QUANTITIES:
        e = jaxmoto.elasticities(p, q.rpartition("/")[2])
        out[q] = {k: e[k] + sum(e[d] * float(jac[d][k]) * x0[k] / float(d0[d]) for d in DERIVED) for k in names}
    return out


def print_tables(sobol: dict, local: dict, result, top: int = 8) -> None:
    lo, hi = result.points["speed"][[0, -1]]
    for q, s in sobol.items():
        e = local[q]
        share = {k: v**2 / sum(x**2 for x in e.values()) for k, v in e.items()}
        y = result.designs["critical_speed"][q.rpartition("/")[2]]
        below = censored(result, q)[1]
        print(f"\n{QUANTITIES[q]} ({q}): in {lo:g}-{hi:g} m/s for {100 * np.mean(np.isfinite(y)):.1f} % of the "
              f"designs, below for {100 * np.mean(below):.2f} % (counted as {lo:g}), none below {hi:g} for "
              f"{100 * np.mean(np.isnan(y) & ~below):.1f} % (counted as {hi:g}); N = {s.n_base} base samples; "
              f"sum S1 = {sum(s[k]['S1'] for k in s):.3f}; top {top} of {len(s)} by ST")  # fmt: skip
        print("| parameter | S1 | ST | local E = d ln U / d ln p | E^2 share |")
        print("|---|---|---|---|---|")
        for k in s.by_total()[:top]:
            r = s[k]
            print(f"| {k} | {r['S1']:.3f} ± {r['S1_conf']:.3f} | {r['ST']:.3f} ± {r['ST_conf']:.3f} | "
                  f"{e[k]:+.3f} | {share[k]:.3f} |")  # fmt: skip


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    n_base = _base_samples(argv)
    if "--workers" not in argv:  # one process: it compiles the kernel once and keeps both cores busy
        argv += ["--workers", "1"]
    summary = run_script(lambda quick: make_spec(quick, n_base), figures, argv, description=__doc__)
    h5 = summary["file"]
    result = jaxmoto.open_survey(h5)
    sobol = indices(result)
    for s in sobol.values():
        store_sobol_indices(h5, s)
    spec = make_spec("--quick" in argv, n_base)
    print_tables(sobol, local_elasticities(spec), result)
    print(f"\nwall time of the survey: {summary['wall_seconds']} s for {summary['designs']:,} designs; "
          f"indices stored in {h5}:/sensitivity/", file=sys.stderr)  # fmt: skip
    return sobol


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
