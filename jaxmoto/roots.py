"""Eigenvalues inside XLA: roots of the characteristic polynomial by Aberth-Ehrlich iteration.

Why: a survey that stores eigenvalues used to compute them on the host with LAPACK
(``np.linalg.eigvals`` on the kernel's state matrices), which dominated its run time, and LAPACK
cannot move into the compiled kernel (XLA's CPU runtime has hung with ``geev`` next to a
``while_loop``; cuSOLVER's ``eig`` is one matrix at a time on a GPU).  The kernel already has the
exact characteristic polynomial of every design as a polynomial in lambda and the speed
(:func:`jaxmoto.hurwitz.poly_det`), so the eigenvalues are its roots: pure ``jax.numpy``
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
  speed, rotated by a small angle ``kick`` for the same reason (real starting points of a
  real polynomial stay real and could never become a complex pair).
* Stop on convergence: ``lax.while_loop`` until ``|w_i| <= tol * max(|z_i|, floor * R)`` for
  every root (``R = max_j |z_j|``; the floor lets a zero root converge absolutely), or
  ``max_iter`` steps.  Under ``vmap`` XLA runs the loop until the slowest polynomial of the
  batch has converged, the others frozen by a select.
* Polish: ``polish`` more Aberth steps (Newton steps corrected for the other roots, which unlike
  plain Newton cannot jump to a neighbour of a cluster).
* Symmetrise (real coefficients): each root is paired with the root nearest to its conjugate,
  itself included, and replaced by the mean of itself and that conjugate.  A real root is its own
  nearest conjugate (``|z - conj z| = 2 |Im z|`` is noise), so it comes out with imaginary part
  exactly 0; the two members of a complex pair come out exact conjugates.  No threshold is
  involved.  Two nearly equal real roots whose imaginary noise exceeds their separation become
  a conjugate pair with an imaginary part of that noise size: within the bound below.
* Sort like :func:`jaxmoto.survey.host_eigenvalues`: decreasing real part, then decreasing
  imaginary part (an odd-even transposition network on scalars, so it fuses).

The recurrences are written on Python lists of scalars (one entry per root, real and imaginary
parts separately), as in :mod:`jaxmoto.hurwitz`: under ``vmap`` XLA fuses each one into a single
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

from .hurwitz import charpoly_at_speed

__all__ = ["polynomial_roots", "roots_along_speed"]

#: Default stopping tolerance on the relative Aberth correction.
TOL = 1e-10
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
    a = [c[k] / c[0] for k in range(1, n + 1)]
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
    """Odd-even transposition sort: decreasing real part, then decreasing imaginary part."""
    xr, xi = list(xr), list(xi)
    n = len(xr)
    for rnd in range(n):
        for i in range(rnd % 2, n - 1, 2):
            a_r, a_i, b_r, b_i = xr[i], xi[i], xr[i + 1], xi[i + 1]
            swap = (b_r > a_r) | ((b_r == a_r) & (b_i > a_i))
            xr[i], xr[i + 1] = jnp.where(swap, b_r, a_r), jnp.where(swap, a_r, b_r)
            xi[i], xi[i + 1] = jnp.where(swap, b_i, a_i), jnp.where(swap, a_i, b_i)
    return xr, xi


def _finish(xr, xi, s, symmetrise):
    if symmetrise:
        xr, xi = _symmetrise(xr, xi)
    xr, xi = _sort(xr, xi)
    return lax.complex(jnp.stack(xr, -1) * s, jnp.stack(xi, -1) * s)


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


@partial(jax.jit, static_argnames=("max_iter", "tol", "floor", "polish", "kick", "warm", "return_iterations"))
def roots_along_speed(
    Q,
    speeds,
    *,
    max_iter: int = MAX_ITER,
    tol: float = TOL,
    floor: float = FLOOR,
    polish: int = 1,
    kick: float = KICK,
    warm: bool = True,
    return_iterations: bool = False,
):
    """Eigenvalues of one design at every speed: ``(len(speeds), n)`` complex128, rows sorted by
    decreasing real part, then decreasing imaginary part (as :func:`jaxmoto.survey.host_eigenvalues`).

    ``Q`` from ``model.charpoly_in_speed(p, control)`` (shape ``(n + 1, d + 1)``); the polynomial
    at speed ``U`` is :func:`jaxmoto.hurwitz.charpoly_at_speed`.  A ``lax.scan`` over ``speeds``
    (in the given order; a sorted grid makes neighbours close) starts each speed from the roots
    of the previous one rotated by ``kick`` radians (``warm``; the first speed from the circle),
    iterates to convergence as :func:`polynomial_roots`, polishes and symmetrises.  With
    ``warm=False`` every speed starts cold (for comparison).  ``return_iterations`` also returns
    the loop steps per speed, ``(len(speeds),)`` int32.  vmap over designs for a survey chunk.
    """
    Q = jnp.asarray(Q)
    speeds = jnp.asarray(speeds)
    n = Q.shape[0] - 1
    rot_r, rot_i = math.cos(kick), math.sin(kick)

    def solve(xr, xi, U, cold):
        b, s, radius = _monic_scaled(charpoly_at_speed(Q, U))
        cr, ci = _circle(n, 1.0)
        # previous roots in this speed's scaled units, rotated by ``kick``
        wr = [(x * rot_r - y * rot_i) / s for x, y in zip(xr, xi, strict=True)]
        wi = [(x * rot_i + y * rot_r) / s for x, y in zip(xr, xi, strict=True)]
        zr = [jnp.where(cold, 0.5 * radius * c, w) for c, w in zip(cr, wr, strict=True)]
        zi = [jnp.where(cold, 0.5 * radius * c, w) for c, w in zip(ci, wi, strict=True)]
        zr, zi, k = _iterate(b, zr, zi, max_iter=max_iter, tol=tol, floor=floor, polish=polish)
        return [x * s for x in zr], [y * s for y in zi], _finish(zr, zi, s, True), k

    def step(carry, U):
        xr, xi, first = carry
        cold = first if warm else jnp.bool_(True)
        xr, xi, roots, k = solve(xr, xi, U, cold)
        return (xr, xi, jnp.bool_(False)), (roots, k)

    zero = jnp.zeros((), Q.dtype)
    init = ([zero] * n, [zero] * n, jnp.bool_(True))
    _, (roots, k) = lax.scan(step, init, speeds)
    return (roots, k) if return_iterations else roots
