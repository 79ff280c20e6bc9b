"""Eigenvalues of a survey's state matrices: LAPACK on the host vs jaxmoto's in-XLA root route.

Run as ``python benchmarks/eigen_route.py [n_designs] [n_speeds]`` (defaults 1000 x 200, Yeh & Chen
free control, 6 x 6).  The same random designs (the base design with 8 parameters perturbed by
up to +-20 %, seeded; invalid designs redrawn) and speeds (1-40 m/s) feed both routes:

* ``np.linalg.eigvals`` on the stacked state matrices (LAPACK ``geev``, outside XLA);
* :func:`jaxmoto.core.roots.roots_along_speed` vmapped over designs, from the characteristic
  polynomials ``Q`` (their construction, once per design, is timed separately): warm start
  along speed with the defaults (no polish step), the same with one polish step (the default
  before issue #13's measurements), and, for comparison, a cold start at every speed.

Times are the median of 3 runs after a warm-up run (which includes compilation), the runs of
all contenders interleaved round by round.  Printed: per matrix rates and their ratio, the worst
error relative to the spectral radius (ordinary and near-defective points: minimum pairwise
eigenvalue distance below 1e-4 of the spectral radius), and the loop steps per point (polish
included).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxmoto.core.roots import roots_along_speed  # noqa: E402
from jaxmoto.survey.registry import get_model  # noqa: E402

NEAR_DEFECTIVE = 1e-4


def random_designs(m, n_designs, seed=0, n_perturb=8, spread=0.2):
    """Stacked designs (a pytree of (n_designs,) arrays): valid perturbations of the base design."""
    rng = np.random.default_rng(seed)
    base = jax.tree_util.tree_map(jnp.float64, m.base_sets[m.default_base]())
    ref = m.as_dict(base)
    names = [k for k in m.parameter_names if float(ref[k]) != 0.0]
    validity = jax.jit(jax.vmap(m.validity))
    draws = 2 * n_designs
    factor = np.ones((draws, len(names)))
    for row in factor:
        pick = rng.choice(len(names), n_perturb, replace=False)
        row[pick] = 1 + rng.uniform(-spread, spread, n_perturb)
    values = {k: jnp.asarray(float(ref[k]) * factor[:, i]) for i, k in enumerate(names)}
    stacked = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (draws,)), m.replace(base, values))
    keep = np.flatnonzero(np.asarray(validity(stacked)) == 0)[:n_designs]
    assert keep.size == n_designs, "too many invalid designs"
    return jax.tree_util.tree_map(lambda x: x[keep], stacked)


def timed(fs, repeat=3):
    """``{name: (median seconds, last result)}`` of ``repeat`` runs of each ``fs[name]`` after a warm-up
    run (compilation).  The runs are interleaved round by round, so that a machine shared with
    other jobs loads every contender alike and the ratios stay meaningful."""
    out = {name: f() for name, f in fs.items()}
    times = {name: [] for name in fs}
    for _ in range(repeat):
        for name, f in fs.items():
            t0 = time.perf_counter()
            out[name] = f()
            times[name].append(time.perf_counter() - t0)
    return {name: (statistics.median(times[name]), out[name]) for name in fs}


def main(n_designs=1000, n_speeds=200, model="yeh_chen_1990", control="free"):
    m = get_model(model)
    designs = random_designs(m, n_designs)
    speeds = jnp.linspace(1.0, 40.0, n_speeds)
    points = n_designs * n_speeds

    charpoly = jax.jit(jax.vmap(lambda p: m.charpoly_in_speed(p, control)))
    states = jax.jit(jax.vmap(lambda p: jax.vmap(lambda U: m.state_space(p, U, control)[0])(speeds)))
    Q = jax.block_until_ready(charpoly(designs))
    A = np.asarray(states(designs)).reshape(points, Q.shape[1] - 1, -1)
    n = A.shape[-1]

    def route(**kw):
        f = jax.jit(jax.vmap(lambda q: roots_along_speed(q, speeds, return_iterations=True, **kw)))
        return lambda: jax.block_until_ready(f(Q))

    variants = {
        "roots warm start": {},
        "  same, one polish step": {"polish": 1},
        "roots cold start": {"warm": False, "polish": 1},
    }

    fs = {"Q": lambda: jax.block_until_ready(charpoly(designs)), "eigvals": lambda: np.linalg.eigvals(A)}
    fs.update({label: route(**kw) for label, kw in variants.items()})
    times = timed(fs)
    t_q, t_lapack, lam = times.pop("Q")[0], *times.pop("eigvals")

    ref = np.take_along_axis(lam, np.lexsort((-lam.imag, -lam.real), axis=-1), axis=-1)  # as host_eigenvalues
    rho = np.abs(ref).max(-1)
    gaps = np.abs(ref[:, :, None] - ref[:, None, :]) + np.where(np.eye(n, dtype=bool), np.inf, 0.0)
    near = gaps.min(axis=(1, 2)) / rho < NEAR_DEFECTIVE
    print(f"{model} / {control}: {n_designs} designs x {n_speeds} speeds (1-40 m/s) = {points} points, {n}x{n}")
    print(f"  devices: {jax.devices()}; near-defective points: {near.sum()}")
    print(f"  build Q once per design   : {t_q * 1e3:8.1f} ms  ({n_designs / t_q:.3g} designs/s)")
    print(f"  np.linalg.eigvals         : {t_lapack * 1e3:8.1f} ms  ({points / t_lapack:.3g} matrices/s)")
    for label, (t, (roots, k)) in times.items():
        roots = np.asarray(roots).reshape(points, n)
        k = np.asarray(k)
        err = np.abs(roots - ref).max(-1) / rho
        print(
            f"  {label:26s}: {t * 1e3:8.1f} ms  ({points / t:.3g} matrices/s, {t_lapack / t:.1f}x eigvals; "
            f"with Q: {t_lapack / (t + t_q):.1f}x)"
        )
        print(
            f"      steps per point mean {k.mean():.2f} max {k.max()}; worst error / spectral radius: "
            f"ordinary {err[~near].max():.2e}, near-defective {err[near].max() if near.any() else float('nan'):.2e}"
        )


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
