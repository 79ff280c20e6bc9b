"""Class agreement of the survey's polynomial route with LAPACK eigenvalues at adversarial points:
speeds a relative offset away from a critical speed or a double real root (the benchmark's former
adversarial study, now a test: agreement is a property to pin, not a speed to report)."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.bench import SPEEDS, _design_params, _numpy_control_matrices, _numpy_damping, bench_spec
from jaxmoto.core.polynomial import charpoly_at_speed, rhp_counts
from jaxmoto.core.stability import class_from_counts, counts_from_eigenvalues
from jaxmoto.yeh_chen.equations import free_speed_terms
from jaxmoto.yeh_chen.model import YEH_CHEN
from jaxmoto.yeh_chen.stability import critical_speeds as single_critical


def _adversarial(n_designs: int = 200, seed: int = 7) -> dict:
    """Class agreement (polynomial route vs LAPACK eigenvalues) on adversarial points.

    For random designs of the benchmark space: speeds at relative offsets ``+-delta`` from U_c
    (fixed control, a real eigenvalue near zero), U_c' and U_c'' (free control), and from the
    speed where free control's unstable real pair merges into a complex pair (a near-repeated
    eigenvalue).  Returns ``{category: {delta: [disagreements, points]}}``.  Disagreement is
    expected once the offset moves an eigenvalue's real part below the eigenvalue classifier's
    tolerance (1e-10 of the spectral radius), where the two routes legitimately differ.

    Parameters
    ----------
    n_designs : int
        Random designs.
    seed : int
        Seed of the design sample.
    """
    spec = bench_spec(n_designs * SPEEDS)
    spec = spec.replace(sampling=spec.sampling.__class__("uniform", n_designs, seed))
    P = _design_params(spec, 0, n_designs)
    designs = [jax.tree_util.tree_map(lambda x, i=i: float(x[i]), P) for i in range(n_designs)]

    def eig_class(p, U, control):
        t = free_speed_terms(jax.tree_util.tree_map(np.atleast_1d, p), xp=np)
        lam = np.linalg.eigvals(_numpy_control_matrices(t, _numpy_damping(t, U), control))[0]
        return class_from_counts(*counts_from_eigenvalues(lam, xp=np), xp=np)

    def one_class(Q, u):
        n, r = rhp_counts(charpoly_at_speed(Q, u))
        return class_from_counts(r, n - r)

    poly_class = jax.jit(
        lambda p, U, control: jax.vmap(lambda u: one_class(YEH_CHEN.charpoly_in_speed(p, control), u))(U),
        static_argnames="control",
    )
    deltas = (1e-2, 1e-4, 1e-6, 1e-8, 1e-10)
    out: dict = {}

    def record(cat, control, p, U0):
        if not np.isfinite(U0):
            return
        for d in deltas:
            U = np.array([U0 * (1 - d), U0 * (1 + d)])
            e = eig_class(p, U, control)
            q = np.asarray(poly_class(jax.tree_util.tree_map(jnp.float64, p), jnp.asarray(U), control=control))
            slot = out.setdefault(cat, {}).setdefault(f"{d:g}", [0, 0])
            slot[0] += int(np.sum(e != q))
            slot[1] += U.size

    for p in designs:
        crit = single_critical(p, (0.5, 60.0))
        record("near U_c (fixed)", "fixed", p, crit["fixed"])
        record("near U_c' (free)", "free", p, crit["free_divergence"])
        record("near U_c'' (free)", "free", p, crit["free_oscillatory"])
        record("near double real root (free)", "free", p, _merge_speed(p, eig_class))
    return out


def _merge_speed(p, eig_class) -> float:
    """Speed in 0.3-3 m/s where free control's unstable pair turns from two real roots into a
    complex pair (divergent -> oscillatory with no boundary), by bisection on the LAPACK class."""
    U = np.linspace(0.3, 3.0, 55)
    cls = eig_class(p, U, "free")
    hits = np.flatnonzero((cls[:-1] == 1) & (cls[1:] == 2))
    if hits.size == 0:
        return math.nan
    lo, hi = U[hits[0]], U[hits[0] + 1]
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        if eig_class(p, np.array([mid]), "free")[0] == 1:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_classes_agree_with_lapack_at_adversarial_points_down_to_relative_offsets_of_1e_6():
    res = _adversarial(12, seed=3)
    assert set(res) == {"near U_c (fixed)", "near U_c' (free)", "near U_c'' (free)", "near double real root (free)"}
    for by_delta in res.values():
        for delta in ("0.01", "0.0001", "1e-06"):
            wrong, total = by_delta[delta]
            assert total > 0 and wrong == 0, (by_delta, delta)
