"""The optimiser against brute force: wall time to the best design, in one process (issue 11).

The problem is the one of ``tests/test_optimize.py``: the Whipple bicycle, trail c, steer-axis tilt
lam and front-frame mass centre xH over a box, maximise the widest stable speed range
``stable_width/free`` subject to ``critical_speed/weave >= 4.5`` m/s, speeds 0.5-10 m/s (20 stored,
bracketed every 0.25 m/s).

* **Optimiser**: :func:`jaxmoto.optimize` with the defaults (16 runs x 200 steps) from 64 Sobol
  designs (seed 1), the independent LAPACK check of its top 10 designs included.
* **Brute force**: :func:`jaxmoto.run_survey` of Sobol surveys of the same box (seed 0) with 1024,
  4096, 16384 and 65536 designs, written to HDF5 as a user would, the best feasible design read back
  from the stored critical speeds and stable intervals; and, for 16384 designs, the survey kernel
  alone (:func:`jaxmoto.survey.kernel.compute_chunk` over every chunk, nothing written).

Also reported: when the optimiser's best feasible value first reached the best of the
16384-design survey (its history records the wall time of every evaluation).

Every program is compiled before it is timed (a warm-up run of each), so the times are those of a
warm process; all are measured in the same process, one after another, so their ratios are
meaningful on a shared machine even where the absolute times are not.  Writes a figure (best
value against wall time: the optimiser's convergence and the surveys) to ``--out``.

``python -m benchmarks.optimize [--out PATH] [--json]``
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import numpy as np

import jaxmoto

BOX = {"c": {"min": 0.04, "max": 0.12}, "lam": {"min": 0.2, "max": 0.5}, "xH": {"min": 0.8, "max": 1.0}}
WEAVE_MIN = 4.5
SPEC = {
    "name": "bench_opt",
    "model": "whipple_meijaard_2007",
    "chunk": 1024,
    "speeds": {"start": 0.5, "stop": 10.0, "count": 20, "bracket_step": 0.25},
    "sampling": {"method": "sobol", "count": 64, "seed": 1},
    "parameters": BOX,
    "objective": {"quantity": "stable_width/free", "sense": "max",
                  "constraints": [f"critical_speed/weave >= {WEAVE_MIN}"]},
}  # fmt: skip
SURVEY_SIZES = (1024, 4096, 16384, 65536)


def survey_spec(n: int):
    from jaxmoto.survey.spec import SurveySpec

    d = copy.deepcopy(SPEC)
    d.pop("objective")
    d["sampling"] = {"method": "sobol", "count": n, "seed": 0}
    return SurveySpec.from_dict(d)


def survey_best(path) -> float:
    """The best feasible stored design: widest free-control stable interval with weave >= 4.5 m/s."""
    r = jaxmoto.open_survey(path)
    iv = r.designs["stable_intervals"]["free"]
    width = np.nanmax(np.where(np.isnan(iv[..., 1] - iv[..., 0]), 0.0, iv[..., 1] - iv[..., 0]), axis=1)
    weave = r.designs["critical_speed"]["weave"]
    return float(np.max(width[weave >= WEAVE_MIN]))


def timed_survey(n: int, folder: Path) -> tuple[float, float]:
    spec = survey_spec(n)
    t = time.perf_counter()
    out = jaxmoto.run_survey(spec, folder / f"s{n}.h5", overwrite=True, progress=False)
    return time.perf_counter() - t, survey_best(out)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/benchmarks/optimize.png"), help="figure (PNG)")
    ap.add_argument("--json", action="store_true", help="also print the numbers as one JSON line")
    args = ap.parse_args(argv)
    jaxmoto.configure_jax()
    from jaxmoto.survey.kernel import compute_chunk
    from jaxmoto.survey.spec import SurveySpec

    spec = SurveySpec.from_dict(SPEC)
    folder = Path(tempfile.mkdtemp(prefix="jaxmoto-bench-opt-"))
    # Warm-up: compile the optimiser's programs and the survey chunk kernel.
    jaxmoto.optimize(spec.replace(objective=dataclasses.replace(spec.objective, iterations=2)))
    timed_survey(SURVEY_SIZES[0], folder)

    t = time.perf_counter()
    result = jaxmoto.optimize(spec)
    t_opt = time.perf_counter() - t
    surveys = {n: timed_survey(n, folder) for n in SURVEY_SIZES}
    n_big = 16384
    big = survey_spec(n_big)
    t = time.perf_counter()
    for k in range(big.n_chunks):
        compute_chunk(big, k)
    t_kernel = time.perf_counter() - t

    h = result.history
    reached = h["seconds"][np.flatnonzero(h["value"] >= surveys[n_big][1])[0]]
    out = {
        "optimiser": {"seconds": t_opt, "value": result.value, "independent_value": result.independent_value,
                      "sampled_designs": result.n_sampled, "runs": spec.objective.starts,
                      "steps": spec.objective.iterations, "phases": result.seconds},
        "surveys": {str(n): {"seconds": s, "best": b} for n, (s, b) in surveys.items()},
        "kernel_only_seconds": {str(n_big): t_kernel},
        "ratio_survey_over_optimiser": surveys[n_big][0] / t_opt,
        "ratio_kernel_over_optimiser": t_kernel / t_opt,
        "optimiser_seconds_to_the_16384_survey_best": float(reached),
    }  # fmt: skip
    print(f"optimiser: {result.value:.9f} m/s in {t_opt:.2f} s ({result.n_sampled} sampled designs, "
          f"{spec.objective.starts} runs x {spec.objective.iterations} steps, LAPACK check included; "
          f"independent route {result.independent_value:.9f})")  # fmt: skip
    for n, (s, b) in surveys.items():
        verdict = "worse" if b < result.value else "same or better"
        print(f"survey {n:6d} designs: best {b:.9f} m/s ({verdict}) in {s:.2f} s = {s / t_opt:.2f}x the optimiser")
    print(f"survey kernel alone, {n_big} designs: {t_kernel:.2f} s = {t_kernel / t_opt:.2f}x the optimiser")
    print(f"the optimiser passed the {n_big}-design survey's best after {reached:.2f} s "
          f"({surveys[n_big][0] / reached:.1f}x sooner than that survey)")  # fmt: skip
    _figure(result, surveys, t_opt, args.out)
    print(f"figure: {args.out}")
    if args.json:
        print(json.dumps(out))
    return out


def _figure(result, surveys, t_opt, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = result.history
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ok = np.isfinite(h["value"])
    ax.plot(h["seconds"][ok], h["value"][ok], "-", color="C0", label="optimiser: best feasible so far")
    ax.plot([t_opt], [result.value], "o", color="C0", label=f"optimiser done (LAPACK check): {result.value:.5f}")
    ts = [s for s, _ in surveys.values()]
    bs = [b for _, b in surveys.values()]
    ax.plot(ts, bs, "s--", color="C3", label="Sobol surveys (run_survey, HDF5)")
    for n, (s, b) in surveys.items():
        ax.annotate(f"{n}", (s, b), textcoords="offset points", xytext=(4, -10), fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("wall time (s), warm process")
    ax.set_ylabel("widest free stable range (m/s), weave >= 4.5 m/s")
    ax.set_title("Whipple: inverse design vs brute force (same box)")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
