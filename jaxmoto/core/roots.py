"""Eigenvalues inside XLA: roots of the characteristic polynomial by Aberth-Ehrlich iteration.

Why: a survey that stores eigenvalues used to compute them on the host with LAPACK
(``np.linalg.eigvals`` on the kernel's state matrices), which dominated its run time, and LAPACK
cannot move into the compiled kernel (XLA's CPU runtime has hung with ``geev`` next to a
``while_loop``; cuSOLVER's ``eig`` is one matrix at a time on a GPU).  The kernel already has the
exact characteristic polynomial of every design as a polynomial in lambda and the speed
(:func:`jaxmoto.core.polynomial.poly_det`), so the eigenvalues are its roots: pure ``jax.numpy``
arithmetic, no custom calls, vmap-able, the same program on CPU and GPU.

Method
------
* Monic normalisation ``a_k = c_k / c_0`` and an exact power-of-two scaling of lambda,
  ``lambda = s y`` with ``s`` near the Fujiwara bound ``F = 2 max(|a_1|, |a_2|^(1/2), ...,
  |a_(n-1)|^(1/(n-1)), |a_n / 2|^(1/n))`` (every root lies in ``|lambda| <= F``), so that
  Horner values stay O(1) whatever the units (the Yeh & Chen eigenvalues span ~1e3 1/s at low
  speed and coefficients ~1e19).
* Aberth-Ehrlich simultaneous iteration (Jacobi form): with ``N_i = p(z_i) / p'(z_i)`` and
  ``S_i = sum_(j != i) 1 / (z_i - z_j)``, every root moves by ``w_i = N_i / (1 - N_i S_i)``.
  Locally cubically convergent for simple roots (linear for exactly multiple ones).
* Cold start: ``n`` points on a circle of radius ``F / 2`` at angles ``2 pi k / n + pi / (2 n)``; the
  offset makes the set not conjugate-symmetric (a conjugate-symmetric start of a real
  polynomial stays symmetric and can never split a complex pair into two distinct reals).
  Warm start (:func:`roots_along_speed`): the unsorted, unsymmetrised roots of the previous
  speed (linearly extrapolated from the two before), rotated by a small angle ``kick`` for the
  same reason (real starting points of a real polynomial stay real and could never become a
  complex pair).
* Stop on convergence: ``lax.while_loop`` until ``|w_i| <= tol * max(|z_i|, floor * R)`` for
  every root (``R = max_j |z_j|``; the floor lets a zero root converge absolutely), or
  ``max_iter`` steps.  Under ``vmap`` XLA runs the loop until the slowest polynomial of the
  batch has converged, the others frozen by a select.  Default ``tol = 1e-6``: the step that
  meets it leaves an error ~``tol^3`` (cubic convergence; ``tol^2 / delta`` next to a root at
  relative distance ``delta``): rounding level (:func:`polynomial_roots` still takes one polish step).
* Polish: ``polish`` more Aberth steps (Newton steps corrected for the other roots, which unlike
  plain Newton cannot jump to a neighbour of a cluster): one by default in :func:`polynomial_roots`,
  none in :func:`roots_along_speed` (its cold first speed and ``warm=False`` included).
* Symmetrise (real coefficients): each root is paired with the root nearest to its conjugate,
  itself included, and replaced by the mean of itself and that conjugate.  A real root is its own
  nearest conjugate (``|z - conj z| = 2 |Im z|`` is noise), so it comes out with imaginary part
  exactly 0; the two members of a complex pair come out exact conjugates.  No threshold is
  involved.  Two nearly equal real roots whose imaginary noise exceeds their separation become
  a conjugate pair with an imaginary part of that noise size: within the bound below.
* Sort like :func:`jaxmoto.core.modes.host_eigenvalues`: decreasing real part, then
  decreasing imaginary part (by rank: each root's position is the number of roots before it in
  that order, which XLA fuses; a compare-exchange network duplicated work).

The recurrences are written on Python lists of scalars (one entry per root, real and imaginary
parts separately), as in :mod:`jaxmoto.core.polynomial`: under ``vmap`` XLA fuses each one into a single
elementwise loop.

Accuracy
--------
Where the iteration has converged the residual is at rounding level, so a simple root is
accurate to about ``eps * cond`` with ``cond = sum_k |a_k| |z|^(n-k) / |p'(z)|`` (the backward
error of Horner's rule times the root's condition number): for the models here, ~1e-14 of the
spectral radius.  A cluster of ``m`` roots of diameter ``delta`` is accurate only to about
``(eps * S / |p^(m)(z) / m!|)^(1/m)``; for a (near-)double root -- a complex pair that is
splitting into two real roots -- that is ``~sqrt(eps) ~ 1e-8`` relative to the scale of the
roots.  LAPACK shares that bound: the eigenvalues of a (near-)defective matrix are themselves
only ``~sqrt(eps) ||A||`` accurate, an intrinsic conditioning, not a weakness of the method.
Roots of the characteristic polynomial can be worse conditioned than the eigenvalues of the
matrix it came from; the tests measure the difference from LAPACK on both models' state
matrices (1e-9 of the spectral radius at ordinary points, 1e-6 near defective ones).
"""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
from jax import lax

from .polynomial import charpoly_at_speed

__all__ = ["polynomial_roots", "roots_along_speed"]

#: Default stopping tolerance on the relative Aberth correction.
TOL = 1e-6
#: Default iteration cap of the while loop (per polynomial).
MAX_ITER = 60
#: Relative floor of the convergence scale: a root below ``FLOOR * max|z|`` converges absolutely.
FLOOR = 1e-4
#: Rotation (radians) of a warm start, which breaks its conjugate symmetry.
KICK = 1e-3


# ---------------------------------------------------------------------------------------
# Scalar building blocks (lists of batched scalars)


def _monic_scaled(c):
    """``(b, s)``: coefficients ``b_k = a_k / s^k`` (``b_0 = 1`` omitted) of the monic polynomial in
    ``y = lambda / s``, ``s`` a power of two near the Fujiwara bound, and ``F / s``."""
    n = c.shape[-1] - 1
    a = [c[..., k] / c[..., 0] for k in range(1, n + 1)]
    terms = [jnp.abs(a[k - 1]) ** (1.0 / k) for k in range(1, n)] + [jnp.abs(0.5 * a[n - 1]) ** (1.0 / n)]
    F = 2.0 * terms[0]
    for t in terms[1:]:
        F = jnp.maximum(F, 2.0 * t)
    F = jnp.where(F > 0, F, 1.0)  # every root zero: any scale
    s = jnp.exp2(jnp.round(jnp.log2(F)))
    b = [a[k - 1] / s**k for k in range(1, n + 1)]
    return b, s, F / s


def _aberth_step(b, xr, xi):
    """One Aberth step on the scaled monic polynomial: ``(new xr, new xi, |w_i|^2 list)``."""
    n = len(xr)
    Nr, Ni = [], []
    for i in range(n):
        x, y = xr[i], xi[i]
        pr, pi_ = x + b[0], y  # p = y + b_1 after the first Horner step
        dr, di = jnp.ones_like(x), jnp.zeros_like(x)  # p' = 1
        for k in range(1, n):
            dr, di = dr * x - di * y + pr, dr * y + di * x + pi_
            pr, pi_ = pr * x - pi_ * y + b[k], pr * y + pi_ * x
        den = jnp.maximum(dr * dr + di * di, 1e-300)
        Nr.append((pr * dr + pi_ * di) / den)
        Ni.append((pi_ * dr - pr * di) / den)
    Sr = [jnp.zeros_like(x) for x in xr]
    Si = [jnp.zeros_like(x) for x in xr]
    for i in range(n):
        for j in range(i + 1, n):
            ur, ui = xr[i] - xr[j], xi[i] - xi[j]
            inv = 1.0 / jnp.maximum(ur * ur + ui * ui, 1e-300)
            rr, ri = ur * inv, -ui * inv  # 1 / (z_i - z_j)
            Sr[i], Si[i] = Sr[i] + rr, Si[i] + ri
            Sr[j], Si[j] = Sr[j] - rr, Si[j] - ri
    out_r, out_i, w2 = [], [], []
    for i in range(n):
        # w = N / (1 - N S)
        qr = 1.0 - (Nr[i] * Sr[i] - Ni[i] * Si[i])
        qi = -(Nr[i] * Si[i] + Ni[i] * Sr[i])
        den = jnp.maximum(qr * qr + qi * qi, 1e-300)
        wr = (Nr[i] * qr + Ni[i] * qi) / den
        wi = (Ni[i] * qr - Nr[i] * qi) / den
        out_r.append(xr[i] - wr)
        out_i.append(xi[i] - wi)
        w2.append(wr * wr + wi * wi)
    return out_r, out_i, w2


def _converged_measure(xr, xi, w2, floor):
    """``max_i |w_i|^2 / max(|z_i|, floor R)^2`` (the squared relative correction)."""
    m2 = [x * x + y * y for x, y in zip(xr, xi, strict=True)]
    R2 = m2[0]
    for v in m2[1:]:
        R2 = jnp.maximum(R2, v)
    f2 = floor * floor * R2
    err = None
    for w, v in zip(w2, m2, strict=True):
        e = w / jnp.maximum(jnp.maximum(v, f2), 1e-300)
        err = e if err is None else jnp.maximum(err, e)
    return err


def _iterate(b, xr, xi, *, max_iter, tol, floor, polish):
    """Aberth steps until converged (or ``max_iter``), then ``polish`` more: ``(xr, xi, steps)``.

    The polish steps run inside the same ``while_loop`` (a step outside it would be compiled into
    the surrounding expression, which XLA fuses very slowly: minutes for n = 6).  ``steps``
    counts every step taken, polish included.
    """
    tol2 = tol * tol

    def cond(state):
        _, _, k, err, done = state
        # NaN coefficients make err NaN: stop at once
        return (k < max_iter + polish) & ((err > tol2) | (done < polish)) & ~jnp.isnan(err)

    def body(state):
        xr, xi, k, err, done = state
        done = jnp.where(err <= tol2, done + 1, done)
        xr, xi, w2 = _aberth_step(b, xr, xi)
        return xr, xi, k + 1, _converged_measure(xr, xi, w2, floor), done

    inf = jnp.full_like(b[0], jnp.inf)
    zero = jnp.zeros(jnp.shape(b[0]), jnp.int32)
    xr, xi, k, _, _ = lax.while_loop(cond, body, (list(xr), list(xi), zero, inf, zero))
    return xr, xi, k


def _circle(n, radius):
    theta0 = math.pi / (2 * n)
    angles = [2 * math.pi * k / n + theta0 for k in range(n)]
    return [radius * math.cos(t) for t in angles], [radius * math.sin(t) for t in angles]


def _symmetrise(xr, xi):
    """Pair each root with the root nearest its conjugate (itself included) and average."""
    n = len(xr)
    out_r, out_i = [], []
    for i in range(n):
        best_d, best_r, best_i = None, xr[i], xi[i]
        for j in range(n):
            # |z_j - conj z_i|^2
            d = (xr[j] - xr[i]) ** 2 + (xi[j] + xi[i]) ** 2
            if best_d is None:
                best_d, best_r, best_i = d, xr[j], xi[j]
            else:
                closer = d < best_d
                best_d = jnp.where(closer, d, best_d)
                best_r = jnp.where(closer, xr[j], best_r)
                best_i = jnp.where(closer, xi[j], best_i)
        out_r.append(0.5 * (xr[i] + best_r))
        out_i.append(0.5 * (xi[i] - best_i))
    return out_r, out_i


def _sort(xr, xi):
    """Decreasing real part, then decreasing imaginary part (ties by position), by ranks.

    ``rank_i`` = the number of roots that go before root ``i``; output ``k`` is the root of rank
    ``k``.  Every output depends on the inputs at depth one, so XLA fuses it without the
    duplication that a compare-exchange network's chain of selects causes.
    """
    n = len(xr)
    rank = []
    for i in range(n):
        r = jnp.zeros(jnp.shape(xr[i]), jnp.int32)
        for j in range(n):
            if j == i:
                continue
            tie = (xi[j] > xi[i]) if j > i else (xi[j] >= xi[i])
            before = (xr[j] > xr[i]) | ((xr[j] == xr[i]) & tie)
            r = r + before.astype(jnp.int32)
        rank.append(r)
    out_r, out_i = [], []
    for k in range(n):
        sel_r, sel_i = jnp.zeros_like(xr[0]), jnp.zeros_like(xr[0])
        for i in range(n):
            hit = rank[i] == k
            sel_r = jnp.where(hit, xr[i], sel_r)
            sel_i = jnp.where(hit, xi[i], sel_i)
        out_r.append(sel_r)
        out_i.append(sel_i)
    return out_r, out_i


def _finish(xr, xi, s, symmetrise):
    # Barriers keep the stages apart: fused into one expression XLA duplicates producers
    # into their many consumers, which costs far more than materialising 2n scalars.
    xr, xi = lax.optimization_barrier((xr, xi))
    if symmetrise:
        xr, xi = lax.optimization_barrier(_symmetrise(xr, xi))
    bad = jnp.zeros(jnp.shape(xr[0]), bool)
    for x, y in zip(xr, xi, strict=True):
        bad = bad | jnp.isnan(x) | jnp.isnan(y)
    xr, xi = _sort(xr, xi)
    # a NaN root (NaN or infinite coefficients) would scramble the ranks: NaN throughout
    xr = [jnp.where(bad, jnp.nan, x) for x in xr]
    return lax.complex(jnp.stack(xr, -1) * s, jnp.stack(xi, -1) * s)


def _extrapolation_weights(U, order):
    """``W[i]``: weights of the roots at speeds ``i-1, i-2, i-3`` in the Lagrange extrapolation of
    degree ``order`` (at most ``i - 1``) to speed ``i``; ``(1, 0, 0)`` where two speeds coincide."""
    m = U.shape[0]
    pad = jnp.full((3,), U[0])
    P = jnp.concatenate([pad, U])
    u, u1, u2, u3 = U, P[2 : m + 2], P[1 : m + 1], P[:m]
    i = jnp.arange(m)
    one, zero = jnp.ones_like(U), jnp.zeros_like(U)

    def safe(d):
        return jnp.where(d == 0, 1.0, d)

    lin_ok = (i >= 2) & (u1 != u2)
    g = (u - u1) / safe(u1 - u2)
    lin = (jnp.where(lin_ok, 1 + g, one), jnp.where(lin_ok, -g, zero), zero)
    quad_ok = (i >= 3) & (u1 != u2) & (u1 != u3) & (u2 != u3)
    L1 = (u - u2) * (u - u3) / safe((u1 - u2) * (u1 - u3))
    L2 = (u - u1) * (u - u3) / safe((u2 - u1) * (u2 - u3))
    L3 = (u - u1) * (u - u2) / safe((u3 - u1) * (u3 - u2))
    quad = tuple(jnp.where(quad_ok, L, w) for L, w in zip((L1, L2, L3), lin, strict=True))
    W = {0: (one, zero, zero), 1: lin, 2: quad}[order]
    return jnp.stack(W, -1)


# ---------------------------------------------------------------------------------------
# Public API


def polynomial_roots(
    c,
    init=None,
    *,
    max_iter: int = MAX_ITER,
    tol: float = TOL,
    floor: float = FLOOR,
    polish: int = 1,
    real: bool = True,
    return_iterations: bool = False,
):
    """Roots of ``c[0] x^n + c[1] x^(n-1) + ... + c[n]`` (real float64 ``c``, ``c[0] != 0``).

    Aberth-Ehrlich iteration (see the module docstring) from ``init`` (``n`` complex starting
    points) or from a circle of radius half the Fujiwara bound; stops when every relative
    correction ``|w_i| / max(|z_i|, floor * max|z|)`` is below ``tol`` (or after ``max_iter``
    steps), then takes ``polish`` more steps.  Returns ``n`` complex128 roots sorted by decreasing
    real part, then decreasing imaginary part; with ``real`` (the default) conjugate pairs are
    exact conjugates and real roots exactly real.  ``return_iterations`` also returns the number
    of loop steps (polish excluded).

    Accuracy: ~``eps * cond`` for simple roots (~1e-14 of the spectral radius for the models
    here), ~``sqrt(eps)`` relative for a double root; see the module docstring.  Pure
    ``jax.numpy``: jit- and vmap-able, no custom calls.
    """
    c = jnp.asarray(c)
    n = c.shape[-1] - 1
    b, s, radius = _monic_scaled(c)
    if init is None:
        xr, xi = _circle(n, 0.5 * radius)
        xr = [x + jnp.zeros_like(radius) for x in xr]
        xi = [y + jnp.zeros_like(radius) for y in xi]
    else:
        init = jnp.asarray(init)
        xr = [jnp.real(init[i]) / s for i in range(n)]
        xi = [jnp.imag(init[i]) / s for i in range(n)]
    xr, xi, k = _iterate(b, xr, xi, max_iter=max_iter, tol=tol, floor=floor, polish=polish)
    roots = _finish(xr, xi, s, real)
    return (roots, k) if return_iterations else roots


@partial(
    jax.jit,
    static_argnames=("max_iter", "tol", "floor", "polish", "kick", "warm", "predict", "block", "return_iterations"),
)
def roots_along_speed(
    Q,
    speeds,
    *,
    max_iter: int = MAX_ITER,
    tol: float = TOL,
    floor: float = FLOOR,
    polish: int = 0,
    kick: float = KICK,
    warm: bool = True,
    predict: int = 1,
    block: int = 8,
    return_iterations: bool = False,
):
    """Eigenvalues of one design at every speed: ``(len(speeds), n)`` complex128, rows sorted by
    decreasing real part, then decreasing imaginary part (as :func:`jaxmoto.core.modes.host_eigenvalues`).

    ``Q`` from ``model.charpoly_in_speed(p, control)`` (shape ``(n + 1, d + 1)``); the polynomial
    at speed ``U`` is :func:`jaxmoto.core.polynomial.charpoly_at_speed`.  The speeds are taken in the given
    order (a sorted grid makes neighbours close).  The first starts cold (the circle of
    :func:`polynomial_roots`); each later one (``warm``) starts from the roots of the previous
    speed -- extrapolated by the polynomial of degree ``predict`` (0, 1 or 2) through the last
    ``predict + 1`` speeds' roots (the roots keep their identity along the sweep) -- rotated by
    ``kick`` radians, and iterates to convergence as :func:`polynomial_roots` (same ``tol``,
    ``floor``, ``max_iter``, ``polish``); then the roots are symmetrised and sorted.  No polish
    step by default: from a warm start the step that meets ``tol`` already leaves the roots at
    the polynomial's own conditioning (on 600 Yeh & Chen designs x 200 speeds the worst error
    against LAPACK, 4.9e-13 of the spectral radius, was the same with and without one), and it
    cost a third of the steps (3.3 -> 2.3 per point; 1.13-1.27x the rate).  With
    ``warm=False`` every speed starts cold (for comparison).

    Layout: a ``lax.scan`` over blocks of ``block`` consecutive speeds; within a block one
    ``lax.while_loop`` in which each trip takes one Aberth step and moves on to the next speed
    once the current one has converged.  Under ``vmap`` over designs a while loop runs until its
    slowest design is done, so a loop per speed would cost the sum over speeds of the slowest
    design's steps; a loop per block costs the slowest design's *total* over the block, which
    averages the stragglers out (1000 Yeh & Chen designs x 200 speeds: 860 lockstep steps with
    blocks of 8 against 1207 with one loop per speed, for a mean of 659 per design).  One loop
    over all speeds would need a scatter into a ``(len(speeds), n)`` buffer per step, which XLA's
    CPU backend makes ~10x dearer than the step; a block's buffer is small enough for a masked
    select.  Longer blocks cost more per step (the select touches the whole buffer).

    ``return_iterations`` also returns the steps per speed (polish included), ``(len(speeds),)``
    int32.  vmap over designs for a survey chunk.
    """
    Q = jnp.asarray(Q)
    speeds = jnp.asarray(speeds)
    n = Q.shape[0] - 1
    m = speeds.shape[0]
    nb = -(-m // block)
    pad = nb * block - m
    U = jnp.concatenate([speeds, jnp.broadcast_to(speeds[-1:], (pad,))]) if pad else speeds
    rot_r, rot_i = math.cos(kick), math.sin(kick)
    tol2 = tol * tol
    cr, ci = _circle(n, 0.5)

    C = jax.vmap(lambda u: charpoly_at_speed(Q, u))(U)  # (nb * block, n + 1)
    b_all, s_all, rad_all = _monic_scaled(C)
    b_all = jnp.stack(b_all, -1)
    W = _extrapolation_weights(U, predict)  # (nb * block, 3): start of speed i from speeds i-1, i-2, i-3
    cold_all = jnp.arange(nb * block) == 0 if warm else jnp.ones(nb * block, bool)
    per_block = [x.reshape((nb, block, *x.shape[1:])) for x in (b_all, s_all, rad_all, W, cold_all)]
    slots = jnp.arange(block, dtype=jnp.int32)

    def start(j, bb, ss, rr, ww, cold, hist):
        """Scaled starting points of slot ``j`` of the block from the last three converged speeds."""
        s, rad = ss[j], rr[j]
        (h1r, h1i), (h2r, h2i), (h3r, h3i) = hist
        w1, w2, w3 = ww[j, 0], ww[j, 1], ww[j, 2]
        pr = [w1 * a + w2 * b + w3 * c for a, b, c in zip(h1r, h2r, h3r, strict=True)]
        pi_ = [w1 * a + w2 * b + w3 * c for a, b, c in zip(h1i, h2i, h3i, strict=True)]
        wr = [(x * rot_r - y * rot_i) / s for x, y in zip(pr, pi_, strict=True)]
        wi = [(x * rot_i + y * rot_r) / s for x, y in zip(pr, pi_, strict=True)]
        zr = [jnp.where(cold[j], c * rad, w) for c, w in zip(cr, wr, strict=True)]
        zi = [jnp.where(cold[j], c * rad, w) for c, w in zip(ci, wi, strict=True)]
        return zr, zi

    def one_block(hist, blk):
        bb, ss, rr, ww, cold = blk
        xr, xi = start(0, bb, ss, rr, ww, cold, hist)

        def cond(state):
            return state[0] < block

        def body(state):
            j, xr, xi, hist, k, err, done, buf_r, buf_i, steps = state
            b = [bb[j, q] for q in range(n)]
            s = ss[j]
            done = jnp.where(err <= tol2, done + 1, done)
            xr, xi, w2 = _aberth_step(b, xr, xi)
            err = _converged_measure(xr, xi, w2, floor)
            k = k + 1
            going = (k < max_iter + polish) & ((err > tol2) | (done < polish)) & ~jnp.isnan(err)
            finished = ~going
            new = ([x * s for x in xr], [y * s for y in xi])
            here = (slots == j) & finished
            buf_r = jnp.where(here[:, None], jnp.stack(new[0])[None, :], buf_r)
            buf_i = jnp.where(here[:, None], jnp.stack(new[1])[None, :], buf_i)
            steps = jnp.where(here, k, steps)
            shifted = (new, hist[0], hist[1])
            hist = jax.tree_util.tree_map(lambda a, h: jnp.where(finished, a, h), shifted, hist)
            nxt = jnp.minimum(j + 1, block - 1)
            nr, ni = start(nxt, bb, ss, rr, ww, cold, hist)
            xr = [jnp.where(finished, a, x) for a, x in zip(nr, xr, strict=True)]
            xi = [jnp.where(finished, a, x) for a, x in zip(ni, xi, strict=True)]
            k = jnp.where(finished, 0, k)
            err = jnp.where(finished, jnp.inf, err)
            done = jnp.where(finished, 0, done)
            j = j + finished.astype(j.dtype)
            return j, xr, xi, hist, k, err, done, buf_r, buf_i, steps

        izero = jnp.zeros((), jnp.int32)
        buf = jnp.zeros((block, n), Q.dtype)
        inf = jnp.array(jnp.inf, Q.dtype)
        state = (izero, xr, xi, hist, izero, inf, izero, buf, buf, jnp.zeros((block,), jnp.int32))
        state = lax.while_loop(cond, body, state)
        hist, buf_r, buf_i, steps = state[3], state[7], state[8], state[9]
        return hist, (buf_r, buf_i, steps)

    zeros = [jnp.zeros((), Q.dtype)] * n
    hist0 = ((zeros, zeros), (zeros, zeros), (zeros, zeros))
    _, (buf_r, buf_i, steps) = lax.scan(one_block, hist0, tuple(per_block))
    buf_r = buf_r.reshape(nb * block, n)[:m]
    buf_i = buf_i.reshape(nb * block, n)[:m]
    roots = _finish([buf_r[:, q] for q in range(n)], [buf_i[:, q] for q in range(n)], 1.0, True)
    return (roots, steps.reshape(-1)[:m]) if return_iterations else roots
