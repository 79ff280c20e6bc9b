"""Gradients per design: forward mode in the survey kernel against central finite differences.

``python -m benchmarks.gradients [--designs N] [--speeds S] [--params D] [--repeats R] [--json] [--no-cache]``
(from a clone's root; defaults 256 designs x 200 speeds, D = 9 varied parameters; XLA's persistent
compilation cache on unless ``--no-cache``).

One chunk of Sobol designs of the throughput benchmark's design space (``benchmarks/bench.py``:
Table 1 with B = 1 N m s/rad, consistent H, j, Z1, c1; the first D of its 9 parameters varied),
every per-design quantity (:func:`jaxmoto.survey.quantities.quantity_names`: the three critical
speeds and both stable widths), in one process:

* **forward mode** -- the survey kernel with ``[store] gradients`` (``jax.jacfwd`` over the D
  varied values inside the vmapped chunk kernel, boundaries by the implicit-function theorem):
  one call gives every output and every derivative;
* **central differences** -- the plain survey kernel (the same compiled program a survey without
  gradients runs) called 2D + 1 times: at the designs and at each varied parameter moved by
  ``+-h``, ``h = 1e-5 |x|`` (the step of ``tests/test_sensitivity.py``);
* the plain kernel once, for scale (what a survey without gradients pays).

Printed: designs/s of each (whole chunk, outputs and derivatives), their ratio, the cost of
forward mode against one plain evaluation, compile times (reported apart, excluded from the
rates), and the agreement of the two derivatives: the difference of ``x dq/dx`` (m/s: the change
of q per relative change of x) relative to ``max(|x dq/dx|, 1e-3 m/s)`` (:data:`SMALL`), the worst
and the median, and whether NaN appears in the same places.  What disagreement there is belongs
to the differences: truncation (h^2 times the third derivative, over 6) where a derivative is
large and curved -- near a fold of the boundaries, ``k dU_c''/dk`` ~ 100 m/s, off by a few 1e-6
at h = 1e-5 and within 1e-6 at h = 3e-6 (measured) -- and rounding where it is small.  Times are
the median of ``--repeats`` passes after a warm-up pass, the routes interleaved pass by pass; on
a shared machine only the ratios measured in the same process mean much.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["main", "measure"]

#: Relative central-difference step (tests/test_sensitivity.py: truncation and rounding both far below 1e-6).
FD_STEP = 1e-5
#: Floor (m/s) of ``|x dq/dx|`` in the relative differences: central differences' rounding is
#: ~(root error ~1e-14 m/s) / (2 * FD_STEP) ~ 1e-9 m/s there, so 1e-6 relative needs 1e-3 m/s.
SMALL = 1e-3


def _spec(designs: int, speeds: int, n_params: int):
    from benchmarks.bench import DESIGN_SPACE
    from jaxmoto.survey.quantities import quantity_names
    from jaxmoto.survey.registry import get_model
    from jaxmoto.survey.spec import SurveySpec

    return SurveySpec.from_dict({
        "name": "gradients_bench",
        "model": "yeh_chen_1990",
        "consistent": ["H", "j", "Z1", "c1"],
        "chunk": designs,
        "overrides": {"B": 1.0},
        "speeds": {"start": 1.0, "stop": 40.0, "count": speeds},
        "sampling": {"method": "sobol", "count": designs, "seed": 2026},
        "parameters": dict(list(DESIGN_SPACE.items())[:n_params]),
        "store": {"gradients": list(quantity_names(get_model("yeh_chen_1990")))},
    })  # fmt: skip


def _timed(fn):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn())
    return out, time.perf_counter() - t0


def measure(designs: int = 256, speeds: int = 200, n_params: int = 9, repeats: int = 3) -> dict:
    """Run the comparison (see the module docstring); returns the numbers it prints."""
    from jaxmoto.survey import kernel
    from jaxmoto.survey.sampling import design_values
    from jaxmoto.survey.spec import Store

    spec = _spec(designs, speeds, n_params)
    model, quantities, names = spec.model_info, spec.store.gradients, spec.varied
    values = {n: jnp.asarray(v) for n, v in design_values(spec, 0, designs).items()}
    base = jax.tree_util.tree_map(jnp.float64, spec.base_params())
    grid = jnp.asarray(spec.speed_grid())
    static = {"model": model, "consistent_fields": tuple(spec.consistent)}
    grad_opts, plain_opts = kernel._opts(spec), kernel._opts(spec.replace(store=Store()))

    def plain(v):
        return kernel._chunk_jit(v, base, grid, opts=plain_opts, **static)[1]

    def forward():
        return kernel._chunk_jit(values, base, grid, opts=grad_opts, **static)[1]

    steps = {n: FD_STEP * jnp.abs(values[n]) for n in names}

    def central():
        out = {"centre": plain(values)}  # the +1: the outputs themselves
        for n in names:
            out[n + "+"] = plain({**values, n: values[n] + steps[n]})
            out[n + "-"] = plain({**values, n: values[n] - steps[n]})
        return out

    routes = {"plain": lambda: plain(values), "forward": forward, "central": central}
    compile_s = {}
    for name in ("plain", "forward"):  # the first call compiles (central reuses plain's program)
        _, compile_s[name] = _timed(routes[name])
    seconds = {k: [] for k in routes}
    results = {}
    for _ in range(repeats):
        for k, fn in routes.items():
            results[k], s = _timed(fn)
            seconds[k].append(s)
    t = {k: statistics.median(v) for k, v in seconds.items()}

    fwd, cen = results["forward"], results["central"]
    rel, nan_same, total = [], 0, 0
    for q in quantities:
        for n in names:
            x = np.asarray(values[n])
            g = np.asarray(fwd["gradient"][q][n])
            up, down = (np.asarray(kernel.kernel_quantity(cen[n + sign], q)) for sign in "+-")
            fd = (up - down) / (2 * np.asarray(steps[n]))
            total += g.size
            nan_same += int(np.sum(np.isnan(g) == np.isnan(fd)))
            ok = np.isfinite(g) & np.isfinite(fd)
            gx, fx = g[ok] * x[ok], fd[ok] * x[ok]
            rel += list(np.abs(gx - fx) / np.maximum(np.abs(gx), SMALL))
    return {
        "designs": designs,
        "speeds": speeds,
        "varied_parameters": list(names),
        "quantities": list(quantities),
        "evaluations_central": 2 * len(names) + 1,
        "device": f"{jax.default_backend()} ({jax.devices()[0].device_kind})",
        "compile_s": compile_s,
        "seconds": t,
        "designs_per_s": {k: designs / v for k, v in t.items()},
        "gradient_entries_per_s_forward": designs * len(quantities) * len(names) / t["forward"],
        "forward_vs_central_speedup": t["central"] / t["forward"],
        "forward_cost_in_plain_evaluations": t["forward"] / t["plain"],
        "agreement": {
            "compared": len(rel),
            "max_rel": float(max(rel)) if rel else None,
            "median_rel": float(np.median(rel)) if rel else None,
            "within_1e-6": f"{sum(r <= 1e-6 for r in rel)}/{len(rel)}",
            "nan_pattern_same": f"{nan_same}/{total}",
        },
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.gradients", description=__doc__.split("\n\n")[0])
    ap.add_argument("--designs", type=int, default=256, help="designs in the chunk (default 256)")
    ap.add_argument("--speeds", type=int, default=200, help="speeds per design (default 200)")
    ap.add_argument("--params", type=int, default=9, choices=range(1, 10), metavar="D",
                    help="varied parameters, 1-9 (default 9)")  # fmt: skip
    ap.add_argument("--repeats", type=int, default=3, help="timed passes; the median is reported (default 3)")
    ap.add_argument("--json", action="store_true", help="print the numbers as one JSON object")
    ap.add_argument("--no-cache", action="store_true", help="no persistent compilation cache: honest compile times")
    a = ap.parse_args(argv)
    from jaxmoto import configure_jax

    configure_jax("off" if a.no_cache else None)  # float64; the cache only shortens the first calls
    r = measure(a.designs, a.speeds, a.params, a.repeats)
    if a.json:
        print(json.dumps(r))
        return 0
    D, d, ag = len(r["varied_parameters"]), r["designs_per_s"], r["agreement"]
    print(
        f"gradients of {len(r['quantities'])} per-design quantities w.r.t. D = {D} varied parameters; "
        f"{r['designs']} designs x {r['speeds']} speeds, {r['device']}, median of {a.repeats}"
    )
    print(f"  plain kernel (values only)               {d['plain']:10.1f} designs/s")
    print(
        f"  forward mode in the kernel               {d['forward']:10.1f} designs/s "
        f"({r['gradient_entries_per_s_forward']:.3g} derivatives/s; "
        f"{r['forward_cost_in_plain_evaluations']:.2f} plain evaluations)"
    )
    print(f"  central differences ({r['evaluations_central']} evaluations)     {d['central']:10.1f} designs/s")
    print(f"  forward mode / central differences       {r['forward_vs_central_speedup']:10.2f}x faster")
    print(
        f"  agreement of x dq/dx (relative to max(|x dq/dx|, {SMALL:g} m/s)): max {ag['max_rel']:.2e}, median "
        f"{ag['median_rel']:.2e} over {ag['compared']} finite derivatives ({ag['within_1e-6']} within 1e-6); "
        f"NaN in the same places {ag['nan_pattern_same']}"
    )
    first = "compile" if a.no_cache else "first call: compile, or load from XLA's cache"
    print(f"  {first}: plain {r['compile_s']['plain']:.1f} s, forward mode {r['compile_s']['forward']:.1f} s "
          "(excluded above)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
