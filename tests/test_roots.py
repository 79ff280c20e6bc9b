"""The in-XLA eigenvalue route (jaxmoto.core.roots) against LAPACK and against polynomials with known roots."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from jaxmoto.core.modes import host_eigenvalues
from jaxmoto.core.polynomial import charpoly_at_speed
from jaxmoto.core.roots import polynomial_roots, roots_along_speed
from jaxmoto.survey.registry import get_model

ORDINARY = 1e-9  # worst error / spectral radius at ordinary points
NEAR_DEFECTIVE = 1e-6  # ... where two LAPACK eigenvalues are closer than GAP * spectral radius
GAP = 1e-4
SPEEDS = np.linspace(1.0, 40.0, 40)
CASES = [("yeh_chen_1990", "fixed"), ("yeh_chen_1990", "free"), ("whipple_meijaard_2007", "free")]
# One fixed seed per case: the same random designs in every process and every run (``hash`` of a
# string, the seed before, changes with PYTHONHASHSEED, so a failure could not be reproduced).
SEEDS = dict(zip(CASES, (1990, 1991, 2007), strict=True))


def _along_speed(Q, speeds, **kw):
    """``roots_along_speed`` of every polynomial ``Q[i]`` (the survey kernel's vmap)."""
    return jax.vmap(lambda q: roots_along_speed(q, speeds, **kw))(Q)


# Compiled once per shape and option and shared by the tests of a case (as the survey kernel
# compiles it), instead of eager vmaps that dispatch every operation outside the loops on its own.
# test_vmap_jit_and_no_custom_calls still compares the compiled route with the eager one.
_along_speed_jit = jax.jit(_along_speed, static_argnames=("warm", "return_iterations"))


def host_sorted(lam):
    """Rows sorted as :func:`jaxmoto.survey.host_eigenvalues` sorts LAPACK's eigenvalues."""
    order = np.lexsort((-lam.imag, -lam.real), axis=-1)
    return np.take_along_axis(lam, order, axis=-1)


def matched_error(a, b):
    """Largest |a_i - b_pi(i)| under the best one-to-one matching, per row (independent of sorting)."""
    out = np.empty(a.shape[0])
    for r in range(a.shape[0]):
        cost = np.abs(a[r][:, None] - b[r][None, :])
        i, j = linear_sum_assignment(cost)
        out[r] = cost[i, j].max()
    return out


def random_designs(name, count, seed):
    """Valid designs: the base design with 5-10 nonzero parameters perturbed by up to +-20 %."""
    m = get_model(name)
    base = jax.tree_util.tree_map(jnp.float64, m.base_sets[m.default_base]())
    ref = m.as_dict(base)
    names = [k for k in m.parameter_names if float(ref[k]) != 0.0]
    rng = np.random.default_rng(seed)
    out, skipped = [], 0
    while len(out) < count:
        pick = rng.choice(names, rng.integers(5, 11), replace=False)
        p = m.replace(base, {k: jnp.float64(float(ref[k]) * (1 + rng.uniform(-0.2, 0.2))) for k in pick})
        if int(m.validity(p)) != 0:
            skipped += 1
            continue
        out.append(p)
    assert skipped < count  # the perturbations mostly stay physical
    return m, out


# The fast tier keeps Yeh & Chen's fixed control (quartics, whose programs compile in ~5 s); the
# free-control sextics of both models compile for ~20 s per program and option, in the slow tier.
@pytest.fixture(scope="module", params=[
    pytest.param(c, id=f"{c[0]}-{c[1]}", marks=() if c == CASES[0] else pytest.mark.slow) for c in CASES])  # fmt: skip
def survey(request):
    name, control = request.param
    m, designs = random_designs(name, 12, seed=SEEDS[request.param])
    stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *designs)
    Q = jax.jit(jax.vmap(lambda p: m.charpoly_in_speed(p, control)))(stacked)
    speeds = jnp.asarray(SPEEDS)
    A = jax.jit(jax.vmap(lambda p: jax.vmap(lambda U: m.state_space(p, U, control)[0])(speeds)))(stacked)
    n = Q.shape[1] - 1
    ref = host_eigenvalues(np.asarray(A).reshape(-1, n, n))
    return Q, speeds, ref


def near_defective(ref):
    n = ref.shape[-1]
    gaps = np.abs(ref[:, :, None] - ref[:, None, :]) + np.where(np.eye(n, dtype=bool), np.inf, 0.0)
    return gaps.min(axis=(1, 2)) / np.abs(ref).max(-1) < GAP


def test_matches_lapack_on_random_designs(survey):
    Q, speeds, ref = survey
    n = ref.shape[-1]
    roots = np.asarray(_along_speed_jit(Q, speeds)).reshape(-1, n)
    rho = np.abs(ref).max(-1)
    err = matched_error(roots, ref) / rho
    near = near_defective(ref)
    assert err[~near].max() < ORDINARY, err[~near].max()
    if near.any():
        assert err[near].max() < NEAR_DEFECTIVE, err[near].max()
    # sorted as stored: wherever no two real parts nearly tie, elementwise equal to LAPACK's order
    re = np.sort(ref.real, -1)
    clear = (np.diff(re, axis=-1) == 0) | (np.diff(re, axis=-1) > 1e-6 * rho[:, None])
    clear = clear.all(-1)
    assert clear.mean() > 0.5
    elementwise = np.abs(roots - ref).max(-1) / rho
    assert elementwise[clear & ~near].max() < ORDINARY


def test_rows_sorted_and_exactly_conjugate_symmetric(survey):
    Q, speeds, ref = survey
    n = ref.shape[-1]
    roots = np.asarray(_along_speed_jit(Q, speeds)).reshape(-1, n)
    assert roots.dtype == np.complex128
    np.testing.assert_array_equal(roots, host_sorted(roots))
    # the set is closed under conjugation exactly (real roots have imaginary part exactly 0)
    np.testing.assert_array_equal(host_sorted(np.conj(roots)), roots)


def test_warm_start_agrees_with_cold_start(survey):
    Q, speeds, ref = survey
    warm, kw = _along_speed_jit(Q, speeds, return_iterations=True)
    cold, kc = _along_speed_jit(Q, speeds, warm=False, return_iterations=True)
    n = ref.shape[-1]
    warm, cold = np.asarray(warm).reshape(-1, n), np.asarray(cold).reshape(-1, n)
    rho = np.abs(ref).max(-1)
    near = near_defective(ref)
    err = matched_error(warm, cold) / rho
    assert err[~near].max() < ORDINARY
    # and the same as the single-polynomial entry point, speed by speed (its input polynomials
    # built by one compiled program: an eager double vmap dispatches every operation on its own)
    C = jax.jit(jax.vmap(jax.vmap(lambda q, U: charpoly_at_speed(q, U), (None, 0)), (0, None)))(Q, speeds)
    single = np.asarray(jax.jit(jax.vmap(jax.vmap(polynomial_roots)))(C)).reshape(-1, n)
    assert (matched_error(warm, single) / rho)[~near].max() < ORDINARY
    assert float(np.mean(kw)) < float(np.mean(kc))  # the point of warm starts


@pytest.mark.parametrize(
    "roots, tol",
    [
        ([-3.0, -1.0, 2.0, 5.0], 1e-13),  # distinct reals
        ([-1 + 2j, -1 - 2j, -0.5, 3.0, 0.25 + 1j, 0.25 - 1j], 1e-13),  # complex pairs
        ([0.0, -2.0, -1 + 1j, -1 - 1j], 1e-13),  # a zero root (det A = 0)
        ([0.0, 0.0, -1.0, 1.0], 1e-7),  # a double zero root
        ([-2.0, -2.0, 1 + 3j, 1 - 3j], 3e-7),  # a real double root (a pair splitting): a few sqrt(eps)
        ([-2.0, -2.0 + 1e-6, -2.0 - 1e-6, 4.0], 1e-5),  # a cluster of three: ~eps^(1/3)
        ([-1.0, -1.0 - 1e-5, 3.0, -4.0], 1e-9),  # a close pair (near-defective)
        ([-1420.0, -1170.0, -7.7, -0.02, 3.1 + 0.8j, 3.1 - 0.8j], 1e-13),  # the Yeh & Chen spread
        ([1e-3, -1e4, 2e2 + 5e3j, 2e2 - 5e3j, -0.5, 50.0], 1e-13),  # seven decades
    ],
)
def test_known_roots(roots, tol):
    roots = np.asarray(roots, complex)
    c = np.real(np.poly(roots)) * 37.0  # a leading coefficient that is not 1
    got = np.asarray(jax.jit(polynomial_roots)(jnp.asarray(c)))
    want = host_sorted(roots[None])[0]
    scale = np.abs(roots).max()
    assert matched_error(got[None], want[None])[0] / scale < tol
    np.testing.assert_array_equal(got, host_sorted(got[None])[0])


def test_leading_coefficient_scale_does_not_matter():
    c = np.real(np.poly([-700.0, -3.0, 2.0 + 1j, 2.0 - 1j, -40.0, 0.5]))
    roots = jax.jit(polynomial_roots)  # compiled once for the four polynomials
    a = np.asarray(roots(jnp.asarray(c)))
    for factor in (1e-30, 4.0e9, 1e40):
        b = np.asarray(roots(jnp.asarray(c * factor)))
        assert np.abs(a - b).max() < 1e-12 * 700


def test_initial_guess_and_iteration_count():
    c = jnp.asarray(np.real(np.poly([-5.0, -1.0, 2.0 + 3j, 2.0 - 3j])))
    exact = jnp.asarray([2.0 + 3j, 2.0 - 3j, -1.0, -5.0])
    roots, k = polynomial_roots(c, exact * (1 + 1e-3j), return_iterations=True)
    cold, kc = polynomial_roots(c, return_iterations=True)
    assert np.abs(np.asarray(roots) - np.asarray(exact)).max() < 1e-13
    assert np.abs(np.asarray(cold) - np.asarray(exact)).max() < 1e-13
    assert int(k) < int(kc)
    _, capped = polynomial_roots(c, max_iter=2, polish=0, return_iterations=True)
    assert int(capped) == 2


def test_nan_coefficients_stop_at_once():
    roots, k = polynomial_roots(jnp.full(5, jnp.nan), return_iterations=True)
    assert np.isnan(np.asarray(roots).real).all() and int(k) <= 2


def test_vmap_jit_and_no_custom_calls():
    m = get_model("yeh_chen_1990")
    p = jax.tree_util.tree_map(jnp.float64, m.base_sets[m.default_base]())
    Q = m.charpoly_in_speed(p, "free")
    Qs = jnp.stack([Q, 1.1 * Q, Q])
    speeds = jnp.asarray(SPEEDS)
    batched = jax.jit(jax.vmap(lambda q: roots_along_speed(q, speeds)))
    out = batched(Qs)
    assert out.shape == (3, len(SPEEDS), 6) and out.dtype == jnp.complex128
    np.testing.assert_allclose(np.asarray(out[0]), np.asarray(roots_along_speed(Q, speeds)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(out[0]), np.asarray(out[1]), rtol=0, atol=1e-9)  # same roots
    C = jax.vmap(lambda U: charpoly_at_speed(Q, U))(speeds)
    for f, arg in ((batched, Qs), (jax.vmap(polynomial_roots), C)):
        text = jax.jit(f).lower(arg).as_text()
        assert "custom_call" not in text
        assert "lapack" not in text.lower() and "cusolver" not in text.lower()


def test_at_a_pair_splitting_speed_the_weaker_bound_holds():
    # The Whipple bicycle's two real capsize/weave roots meet and turn into the weave pair between
    # 0.5 and 1 m/s: bisect (with LAPACK) to the speed where they meet, a (nearly) defective point.
    m = get_model("whipple_meijaard_2007")
    p = jax.tree_util.tree_map(jnp.float64, m.base_sets[m.default_base]())

    def n_real(U):
        lam = np.linalg.eigvals(np.asarray(m.state_space(p, U, "free")[0]))
        return int(np.sum(np.abs(lam.imag) < 1e-12 * np.abs(lam).max()))

    lo, hi = 0.5, 1.0
    assert n_real(lo) != n_real(hi)
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if n_real(mid) == n_real(lo) else (lo, mid)
    speeds = jnp.asarray(np.concatenate([np.linspace(0.5, lo, 20), [hi], np.linspace(hi, 1.0, 20)[1:]]))
    A = np.asarray(jax.vmap(lambda U: m.state_space(p, U, "free")[0])(speeds))
    ref = host_eigenvalues(A)
    near = near_defective(ref)
    assert near.sum() >= 2  # the points next to the split are flagged by the independent measure
    roots = np.asarray(roots_along_speed(m.charpoly_in_speed(p, "free"), speeds))
    err = matched_error(roots, ref) / np.abs(ref).max(-1)
    assert err[near].max() < NEAR_DEFECTIVE
    assert err[~near].max() < ORDINARY
