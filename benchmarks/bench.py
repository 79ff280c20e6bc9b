"""Throughput benchmark: ``python benchmarks/bench.py [--points N] [--json] [--scaling] [--workers W]
[--shapes small,eigen,big] [--repeats R] [--memory]`` (``python -m jaxmoto bench`` runs it from a clone).

On the same N design/speed points (Sobol designs over 9 parameters around Table 1, 200 speeds
from 1 to 40 m/s each, both controls) it runs, in one process:

* the **NumPy baseline** -- what a careful user would write: chunks of ~65k points, the state
  matrices assembled vectorised from the same formulas (:func:`jaxmoto.yeh_chen.equations.free_speed_terms`
  with ``xp=numpy``), ``np.linalg.eigvals`` on the stacks, the same classification rules;
* **jaxmoto's survey kernel** (:func:`jaxmoto.survey.kernel.compute_chunk`) -- classes, boundaries,
  critical speeds and stable intervals of both controls -- in this process and in worker
  processes (one per core);

and prints points/s of each, their ratios (XLA's CPU runtime already spreads one process's
vmapped kernel over both cores; worker processes pay off where NumPy's single-threaded LAPACK
computes stored eigenvalues), the agreement of the classes (and of the
eigenvalues, with ``store.eigenvalues``), FLOPs per point from XLA's cost analysis against
the machine's nominal peak, and the cost of the critical speeds against classifying 200 speeds
per design.  ``--scaling`` adds N = 1e5, 1e6, 1e7 for jaxmoto alone (time linear in N, memory
flat).  Timings exclude jit compilation, reported separately, and are the median of three
passes.

Then, what a user sees: :mod:`benchmarks.end_to_end` times whole ``python -m jaxmoto survey``
commands of the three shapes of issue #13 (``--shapes``; ``none`` skips them) against the NumPy
baseline in this process and against the bare start-up, and with ``--memory`` the peak memory
of 1M, 10M and 100M-point commands.  ``--json`` prints one line with every figure and the
machine and versions (``machine``), so that two runs can be compared.
"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import time

import numpy as np

__all__ = ["main", "numpy_baseline", "parse_shapes"]

SPEEDS = 200
#: Timed passes over the same chunks; the median is reported (noisy shared machines).
REPEATS = 3


#: The benchmark's design space (9 parameters around Table 1), shared with end_to_end.py.
DESIGN_SPACE = {
    "eps": {"min": 0.30, "max": 0.65}, "t": {"min": 0.04, "max": 0.12}, "m1": {"min": 15.0, "max": 30.0},
    "k": {"min": 0.60, "max": 0.85}, "h1": {"min": 0.45, "max": 0.70}, "Ca1": {"min": 8000.0, "max": 14000.0},
    "Ca2": {"min": 9000.0, "max": 16000.0}, "Cg1": {"min": 400.0, "max": 900.0}, "Cg2": {"min": 700.0, "max": 1400.0},
}  # fmt: skip


def bench_spec(points: int, *, eigenvalues: bool = False, chunk: int | None = None):
    """The benchmark survey: ``points // 200`` Sobol designs x 200 speeds."""
    from jaxmoto.survey.spec import SurveySpec

    designs = max(1, points // SPEEDS)
    # At least ~16 chunks, so that steady-state timing (after the first chunk, which compiles)
    # means something; at most 512 designs (~100k points) per chunk.
    chunk = chunk or int(min(512, max(8, designs // 16)))
    return SurveySpec.from_dict({
        "name": "bench",
        "model": "yeh_chen_1990",
        "consistent": ["H", "j", "Z1", "c1"],
        "chunk": min(chunk, designs),
        "overrides": {"B": 1.0},
        "speeds": {"start": 1.0, "stop": 40.0, "count": SPEEDS},
        "sampling": {"method": "sobol", "count": designs, "seed": 2026},
        "parameters": DESIGN_SPACE,
        "store": {"eigenvalues": eigenvalues},
    })  # fmt: skip


def _design_params(spec, lo: int, hi: int):
    """Parameters of designs lo..hi-1 as NumPy arrays (the same designs the survey computes)."""
    from jaxmoto.survey.sampling import design_values
    from jaxmoto.yeh_chen.params import Params, consistent

    base = spec.base_params().to_dict()
    values = design_values(spec, lo, hi)
    p = Params(**{k: np.full(hi - lo, float(v)) for k, v in base.items()} | values)
    return consistent(p, spec.consistent)


def _numpy_state_matrices(M, C, K):
    """Stacked state matrices (..., n, n) from M w' + C w + K q = 0, states as jaxmoto.yeh_chen.STATES."""
    n, nq = M.shape[-1], K.shape[-1]
    rhs = np.linalg.solve(M, np.concatenate([-C, -np.broadcast_to(K, (*C.shape[:-1], nq))], axis=-1))
    ns = n + nq
    w_state = [0, 1] + [3 + 2 * i for i in range(nq)]  # v, r, phi', delta'
    q_state = [2 + 2 * i for i in range(nq)]
    A = np.zeros((*C.shape[:-2], ns, ns))
    for i, si in enumerate(w_state):
        for j, sj in enumerate(w_state + q_state):
            A[..., si, sj] = rhs[..., i, j]
    for i, q in enumerate(q_state):
        A[..., q, w_state[2 + i]] = 1.0
    return A


def _numpy_damping(t, U):
    """C = Cm1/U + C0 + C1 U of stacked free-control speed terms at speeds U: (designs, S, 4, 4)."""
    u = np.asarray(U, float)[None, :, None, None]
    return t.Cm1[:, None] / u + t.C0[:, None] + t.C1[:, None] * u


def _numpy_control_matrices(t, C, control):
    """Stacked state matrices of one control from the free-control terms (fixed: first 3 rows)."""
    n, nq = (3, 1) if control == "fixed" else (4, 2)
    return _numpy_state_matrices(t.M[:, None, :n, :n], C[..., :n, :n], t.K[:, None, :n, :nq])


def numpy_baseline(spec, *, eigenvalues: bool = False, chunk_points: int = 65536):
    """Classify every point of ``spec`` with NumPy/LAPACK: ``({control: classes (D, S)}, eig, seconds)``.

    Parameters
    ----------
    spec : SurveySpec
        The benchmark survey (Yeh & Chen model).
    eigenvalues : bool
        Also return the sorted eigenvalues (D, S, n) per control.
    chunk_points : int
        Points per NumPy chunk (memory bound).
    """
    from jaxmoto.core.modes import host_eigenvalues
    from jaxmoto.core.stability import class_from_counts, counts_from_eigenvalues
    from jaxmoto.yeh_chen.equations import free_speed_terms

    U = spec.speed_grid()
    D = spec.n_designs
    per = max(1, chunk_points // U.size)
    classes = {c: np.empty((D, U.size), np.int8) for c in ("fixed", "free")}
    eigs = (
        {"fixed": np.empty((D, U.size, 4), complex), "free": np.empty((D, U.size, 6), complex)} if eigenvalues else {}
    )
    t0 = time.perf_counter()
    for lo in range(0, D, per):
        hi = min(D, lo + per)
        t = free_speed_terms(_design_params(spec, lo, hi), xp=np)
        C = _numpy_damping(t, U)  # once for both controls
        for control in ("fixed", "free"):
            A = _numpy_control_matrices(t, C, control)
            if eigenvalues:
                lam = host_eigenvalues(A)  # sorted as the survey stores them
                eigs[control][lo:hi] = lam
            else:
                lam = np.linalg.eigvals(A)
            classes[control][lo:hi] = class_from_counts(*counts_from_eigenvalues(lam, xp=np), xp=np)
    return classes, eigs, time.perf_counter() - t0


def _jaxmoto_inprocess(spec, keep: bool = True):
    """Every chunk in this process: ({path: (D, ...)} or None, compile s, steady s, steady points)."""
    from jaxmoto.survey.kernel import compute_chunk

    t0 = time.perf_counter()
    first, _ = compute_chunk(spec, 0)
    compile_s = time.perf_counter() - t0
    rows = [first] if keep else None
    times = []
    for rep in range(REPEATS):  # this machine is shared and noisy: quote the median pass
        t0 = time.perf_counter()
        for k in range(1, spec.n_chunks):
            r = compute_chunk(spec, k)[0]
            if keep and rep == 0:
                rows.append(r)
        times.append(time.perf_counter() - t0)
    steady = float(np.median(times))
    return (_concat(rows) if keep else None), compile_s, steady, spec.n_points - _chunk_points(spec, 0)


def _jaxmoto_workers(spec, workers: int):
    """Every chunk in ``workers`` spawned processes, each compiled first (initializer)."""
    import concurrent.futures as cf
    import multiprocessing as mp

    from jaxmoto.executors.local import worker_compute, worker_init

    ctx = mp.get_context("spawn")
    spec_json = spec.to_json()
    t0 = time.perf_counter()
    init = (ctx.Value("i", 0), spec_json)
    with cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=worker_init, initargs=init) as pool:
        # Wait until every worker has compiled: one trivial task per worker.
        list(pool.map(_noop, range(workers)))
        compile_s = time.perf_counter() - t0
        times = []
        for _ in range(REPEATS):  # median pass, as in this process
            t0 = time.perf_counter()
            rows = list(pool.map(worker_compute, [spec_json] * spec.n_chunks, range(spec.n_chunks)))
            times.append(time.perf_counter() - t0)
        steady = float(np.median(times))
    return _concat([r[0] for r in rows]), compile_s, steady, spec.n_points


def _noop(_):
    time.sleep(0.05)  # long enough that each worker takes one
    return None


def _chunk_points(spec, k: int) -> int:
    return (min(spec.n_designs, (k + 1) * spec.chunk) - k * spec.chunk) * spec.speeds.count


def _concat(rows_list):
    return {k: np.concatenate([r[k] for r in rows_list]) for k in rows_list[0]}


def _flops_per_point(spec) -> float:
    import jax
    import jax.numpy as jnp

    from jaxmoto.survey.kernel import _chunk_jit, _opts
    from jaxmoto.survey.sampling import design_values

    values = {n: jnp.asarray(v) for n, v in design_values(spec, 0, spec.chunk).items()}
    base = jax.tree_util.tree_map(jnp.float64, spec.base_params())
    compiled = _chunk_jit.lower(values, base, jnp.asarray(spec.speed_grid()), model=spec.model_info,
                                consistent_fields=tuple(spec.consistent), opts=_opts(spec)).compile()  # fmt: skip
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost.get("flops", math.nan)) / (spec.chunk * spec.speeds.count)


def _peak_gflops() -> tuple[float, str]:
    """Nominal double-precision peak of this machine from /proc/cpuinfo."""
    try:
        text = open("/proc/cpuinfo").read()
    except OSError:
        return math.nan, "unknown"
    mhz = [float(line.split(":")[1]) for line in text.splitlines() if line.startswith("cpu MHz")]
    cores = os.cpu_count() or 1
    per_cycle = 32 if "avx512f" in text else 16 if "avx2" in text else 4
    ghz = (max(mhz) if mhz else math.nan) / 1000
    note = (
        f"{cores} cores x {ghz:.2f} GHz x {per_cycle} DP flop/cycle (FMA on {'AVX-512' if per_cycle == 32 else 'AVX2'})"
    )
    return cores * ghz * per_cycle, note


def _critical_vs_classification(spec):
    """Microseconds per design: classes at 200 speeds vs critical speeds (boundaries, U_c, U_c', U_c'')."""
    import jax
    import jax.numpy as jnp

    from jaxmoto.core.boundaries import find_boundaries
    from jaxmoto.core.polynomial import charpoly_at_speed, rhp_counts
    from jaxmoto.core.stability import MAX_BOUNDARIES, class_from_counts
    from jaxmoto.yeh_chen.closed_forms import closed_form_critical_speeds_kernel
    from jaxmoto.yeh_chen.model import YEH_CHEN

    n = min(spec.n_designs, 2048)
    p = jax.tree_util.tree_map(jnp.asarray, _design_params(spec, 0, n))
    U = jnp.asarray(spec.speed_grid())

    def classify(q):
        out = []
        for c in ("fixed", "free"):
            Q = YEH_CHEN.charpoly_in_speed(q, c)
            nr, rr = jax.vmap(lambda u, Q=Q: rhp_counts(charpoly_at_speed(Q, u)))(U)
            out.append(class_from_counts(rr, nr - rr))
        return out

    def critical(q):
        out = [closed_form_critical_speeds_kernel(q)]
        for c in ("fixed", "free"):
            Q = YEH_CHEN.charpoly_in_speed(q, c)
            out.append(
                find_boundaries(Q, U[0], U[-1], support=YEH_CHEN.charpoly_support(c), max_boundaries=MAX_BOUNDARIES)
            )
        return out

    times = {}
    for name, f in (("classify_200_speeds", classify), ("critical_speeds", critical)):
        g = jax.jit(jax.vmap(f))
        jax.block_until_ready(g(p))
        t0 = time.perf_counter()
        for _ in range(3):
            jax.block_until_ready(g(p))
        times[name] = (time.perf_counter() - t0) / 3 / n * 1e6
    return times


def _rss_mb() -> dict:
    self_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {"self": round(self_kb / 1024, 1), "largest_worker": round(child_kb / 1024, 1)}


def _scaling_child(points: int) -> None:
    """One scaling measurement in this (fresh) process: prints a JSON line."""
    from jaxmoto._checks import configure_jax

    configure_jax("off")  # compile time is reported, so measure it uncached
    spec = bench_spec(points, chunk=128)
    _, comp, steady, pts = _jaxmoto_inprocess(spec, keep=False)
    # VmHWM is this process's own peak; ru_maxrss would carry the parent's over fork/exec.
    peak = next(int(line.split()[1]) / 1024 for line in open("/proc/self/status") if line.startswith("VmHWM"))
    print(json.dumps({"points": spec.n_points, "compile_s": round(comp, 2), "steady_s": round(steady, 3),
                      "steady_points_per_s": pts / max(steady, 1e-12), "peak_rss_mb": round(peak, 1)}))  # fmt: skip


def main(points: int = 1_000_000, as_json: bool = False, scaling: bool = False, workers: int | None = None,
         shapes=("small", "eigen", "big"), repeats: int = 3, memory: bool = False,
         exported_kernel: bool = True) -> int:  # fmt: skip
    """Run the benchmark and print the report; exit status 1 if the classes disagree.

    Parameters
    ----------
    points : int
        Design/speed points (rounded down to a multiple of 200 speeds).
    as_json : bool
        Also print all results as one JSON line.
    scaling : bool
        Also time jaxmoto alone at N = 1e5, 1e6, 1e7 (in this process).
    workers : int, optional
        Worker processes for the multi-process measurement (default: one per core).
    shapes : tuple of str
        End-to-end CLI surveys to time (:data:`benchmarks.end_to_end.SHAPES`; empty: none).
    repeats : int
        Timed runs of each end-to-end command, after a warm-up run.
    memory : bool
        Also the peak memory of 1M, 10M and 100M-point CLI surveys.
    exported_kernel : bool
        Also time the small end-to-end survey with the opt-in exported kernel.
    """
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from benchmarks import end_to_end
    from jaxmoto.outputs.schema import paths

    # bad shapes or repeats fail here, not after minutes of kernel timing
    end_to_end.check_arguments(shapes, repeats)
    workers = workers or os.cpu_count() or 1
    out = {"machine": end_to_end.machine(), "points": 0, "speeds_per_design": SPEEDS}
    peak, peak_note = _peak_gflops()
    for eig in (False, True):
        spec = bench_spec(points, eigenvalues=eig)
        out["points"] = spec.n_points
        label = "eigenvalues" if eig else "classes"
        base_cls, base_eig, base_s = numpy_baseline(spec, eigenvalues=eig)
        base_rate = spec.n_points / base_s
        rows1, comp1, steady1, pts1 = _jaxmoto_inprocess(spec)
        rowsW, _, steadyW, ptsW = _jaxmoto_workers(spec, workers) if workers > 1 else (rows1, comp1, steady1, pts1)
        rate1, rateW = pts1 / max(steady1, 1e-12), ptsW / max(steadyW, 1e-12)
        disagree = {c: int(np.sum(rowsW[paths.point_class(c)] != base_cls[c])) for c in ("fixed", "free")}
        res = {
            "numpy_points_per_s": base_rate,
            "jaxmoto_1_process_points_per_s": rate1,
            f"jaxmoto_{workers}_workers_points_per_s": rateW,
            "ratio_1_process": rate1 / base_rate,
            f"ratio_{workers}_workers": rateW / base_rate,
            "compile_s": comp1,
            "class_disagreements": disagree,
            "class_disagreement_rate": sum(disagree.values()) / (2 * spec.n_points),
        }
        best = max(rate1, rateW)
        res["jaxmoto_best_points_per_s"] = best
        res["ratio_best"] = best / base_rate
        if eig:
            # Norm-wise: |d lambda| / max |lambda| of the same matrix.  Per-eigenvalue relative
            # differences are also reported; they are unbounded near a zero eigenvalue (at a
            # critical speed) and grow like sqrt(eps) near a double one, for LAPACK itself.
            normwise, elementwise = 0.0, 0.0
            for c in ("fixed", "free"):
                a, b = rowsW[paths.eigenvalues(c)], base_eig[c]
                ok = np.isfinite(a).all(axis=-1)
                d = np.abs(a[ok] - b[ok])
                normwise = max(normwise, float(np.max(d / np.abs(b[ok]).max(axis=-1, keepdims=True))))
                elementwise = max(elementwise, float(np.max(d / np.maximum(np.abs(b[ok]), 1e-300))))
            res["eigenvalue_max_normwise_rel_diff"] = normwise
            res["eigenvalue_max_elementwise_rel_diff"] = elementwise
        else:
            fpp = _flops_per_point(spec)
            res["flops_per_point"] = fpp
            res["achieved_gflops"] = fpp * best / 1e9
            res["peak_gflops"] = peak
            res["peak_note"] = peak_note
            res["critical_vs_classification_us_per_design"] = _critical_vs_classification(spec)
        out[label] = res
    out["memory_mb"] = _rss_mb()
    if scaling:
        # Each N in a fresh process, so that its peak memory is its own.
        import subprocess

        out["scaling"] = []
        for n in (100_000, 1_000_000, 10_000_000):
            code = f"import runpy; runpy.run_path({__file__!r})['_scaling_child']({n})"
            res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
            out["scaling"].append(json.loads(res.stdout.strip().splitlines()[-1]))
    _print(out, workers)
    if shapes or memory:
        out["end_to_end"] = end_to_end.main(shapes, repeats, as_json=False, memory=memory,
                                            exported_kernel=exported_kernel)  # fmt: skip
    if as_json:
        print(json.dumps(out, default=float))
    bad = out["classes"]["class_disagreement_rate"] > 1e-4 or out["eigenvalues"]["class_disagreement_rate"] > 1e-4
    if out["eigenvalues"]["eigenvalue_max_normwise_rel_diff"] > 1e-8:
        bad = True
    return 1 if bad else 0


def _print(out, workers):
    w = f"{workers}_workers"
    print(f"jaxmoto bench: {out['points']:,} design/speed points ({out['speeds_per_design']} speeds per design), "
          "both controls; timings exclude jit compilation")  # fmt: skip
    for label, title in (("classes", "classification (classes, boundaries, critical speeds)"),
                         ("eigenvalues", "with eigenvalues stored")):  # fmt: skip
        r = out[label]
        print(f"\n{title}:")
        print(f"  NumPy baseline          {r['numpy_points_per_s']:12.4g} points/s")
        print(f"  jaxmoto, 1 process      {r['jaxmoto_1_process_points_per_s']:12.4g} points/s   "
              f"x{r['ratio_1_process']:.1f}")  # fmt: skip
        rate, ratio = r[f"jaxmoto_{w}_points_per_s"], r[f"ratio_{w}"]
        print(f"  jaxmoto, {workers} workers      {rate:12.4g} points/s   x{ratio:.1f}")
        print(f"  class disagreements     {r['class_disagreements']} (rate {r['class_disagreement_rate']:.2e}); "
              f"compile {r['compile_s']:.1f} s")  # fmt: skip
        print(f"  best                    {r['jaxmoto_best_points_per_s']:12.4g} points/s   x{r['ratio_best']:.1f}")
        if "eigenvalue_max_normwise_rel_diff" in r:
            print(f"  eigenvalues vs NumPy    max |d lambda|/max|lambda| {r['eigenvalue_max_normwise_rel_diff']:.2e} "
                  f"(per eigenvalue {r['eigenvalue_max_elementwise_rel_diff']:.2e})")  # fmt: skip
        if "flops_per_point" in r:
            print(f"  XLA cost analysis       {r['flops_per_point']:.0f} FLOP/point -> "
                  f"{r['achieved_gflops']:.2f} GFLOP/s of a nominal {r['peak_gflops']:.0f} GFLOP/s peak "
                  f"({r['peak_note']})")  # fmt: skip
            cv = r["critical_vs_classification_us_per_design"]
            print(f"  per design              classify 200 speeds {cv['classify_200_speeds']:.1f} us, "
                  f"critical speeds {cv['critical_speeds']:.1f} us")  # fmt: skip
    mem = out["memory_mb"]
    print(f"\npeak memory: this process {mem['self']} MB, largest worker {mem['largest_worker']} MB")
    if out.get("scaling"):
        print("\nscaling (jaxmoto alone, one fresh process per N, 128 designs = 25,600 points per chunk):")
    for s in out.get("scaling", []):
        print(f"  N = {s['points']:>10,}: {s['steady_s']:8.3f} s after {s['compile_s']:.1f} s compile, "
              f"{s['steady_points_per_s']:.3g} points/s, peak RSS {s['peak_rss_mb']} MB")  # fmt: skip
    sys.stdout.flush()


def parse_shapes(text: str) -> tuple[str, ...]:
    """``"small,eigen"`` -> ``("small", "eigen")``; ``"none"`` or ``""`` -> ``()``."""
    return tuple(x.strip() for x in text.split(",") if x.strip() and x.strip() != "none")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000, help="design/speed points (default 1e6)")
    ap.add_argument("--json", action="store_true", help="also print the results as one JSON line")
    ap.add_argument("--scaling", action="store_true", help="also run N = 1e5, 1e6, 1e7 for jaxmoto alone")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    ap.add_argument("--shapes", default="small,eigen,big", help="end-to-end CLI surveys: a comma-separated "
                    "subset of small,eigen,big, or none")  # fmt: skip
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per end-to-end command (after a warm-up)")
    ap.add_argument("--memory", action="store_true", help="also peak memory of 1M, 10M, 100M-point surveys")
    ap.add_argument("--no-exported-kernel", action="store_true", help="do not also time the small survey "
                    "with JAXMOTO_EXPORTED_KERNEL=1")  # fmt: skip
    a = ap.parse_args()
    configure = __import__("jaxmoto").configure_jax
    configure()
    try:
        status = main(points=a.points, as_json=a.json, scaling=a.scaling, workers=a.workers,
                      shapes=parse_shapes(a.shapes), repeats=a.repeats, memory=a.memory,
                      exported_kernel=not a.no_exported_kernel)  # fmt: skip
    except ValueError as exc:  # a bad argument (python -m jaxmoto bench runs this): one line, status 2
        print(f"error: {exc}", file=sys.stderr)
        status = 2
    raise SystemExit(status)
