"""Conditioning of the grid-free boundary finder: ``python -m benchmarks.boundary_conditioning [--designs N]``.

For random designs of both built-in models (each parameter but g scaled by a factor in [0.8, 1.2];
Yeh & Chen made consistent), per control, it prints:

* the spread of the characteristic polynomial's coefficients ``Q[a, b]`` (largest / smallest
  nonzero magnitude);
* the error of the Bernstein coefficients of the reduced ``P0`` and ``P1`` (``D0 = c_n = U^s0 P0``,
  ``D1 = Delta_(n-1) = U^s1 P1``) that :func:`jaxmoto.core.isolation.boundary_polynomials`
  computes in float64, against the exact values from the same ``Q`` (60-digit mpmath, relative to
  the largest coefficient), and how many coefficients have the wrong sign (what Descartes' rule
  reads);
* the largest difference of the boundary speeds from LAPACK eigenvalues + brentq on a fine grid
  (an independent route; pairs closer than its grid excluded).
"""

from __future__ import annotations

import argparse

import numpy as np

__all__ = ["main"]


def _mp_bernstein(Q, lo, hi, support, mp):
    """Bernstein coefficients of the reduced P0, P1 (:func:`jaxmoto.core.isolation.boundary_polynomials`)
    computed exactly (60-digit mpmath) from the same float64 ``Q``, each divided by its largest."""
    from jaxmoto.core.isolation import boundary_structure

    r0, r1 = boundary_structure(support)
    n, d = Q.shape[0] - 1, Q.shape[1] - 1
    lo, hi = mp.mpf(lo), mp.mpf(hi)
    c = [[mp.mpf(float(Q[n - j, b])) * hi**b for b in range(d + 1)] for j in range(n + 1)]

    def mul(f, g):
        out = [mp.mpf(0)] * (len(f) + len(g) - 1)
        for i, x in enumerate(f):
            for j, y in enumerate(g):
                out[i + j] += x * y
        return out

    def add(f, g, sign):
        L = max(len(f), len(g))
        return [(f[i] if i < len(f) else 0) + sign * (g[i] if i < len(g) else 0) for i in range(L)]

    k, memo = n - 1, {}

    def minor(r, cols):  # Laplace along the rows of the Hurwitz matrix H[r, j] = c_(2j - r + 1)
        if r == k:
            return [mp.mpf(1)]
        if cols not in memo:
            total = [mp.mpf(0)]
            for idx, j in enumerate(cols):
                m = 2 * j - r + 1
                if 0 <= m <= n:
                    total = add(total, mul(c[m], minor(r + 1, cols[:idx] + cols[idx + 1:])), -1 if idx % 2 else 1)
            memo[cols] = total
        return memo[cols]

    def bernstein(D, r):
        P = [D[r.s + r.g * i] if r.s + r.g * i < len(D) else mp.mpf(0) for i in range(r.m + 1)]
        v0, m = (lo / hi) ** r.g, r.m
        # Blossom of v^b on [v0, 1]: sum_k binom(i, k) binom(m - i, b - k) / binom(m, b) 1^k v0^(b - k).
        out = [sum(P[b] * sum(mp.binomial(i, kk) * mp.binomial(m - i, b - kk) * v0 ** (b - kk)
                              for kk in range(min(i, b) + 1) if b - kk <= m - i) / mp.binomial(m, b)
                   for b in range(m + 1)) for i in range(m + 1)]  # fmt: skip
        scale = max(abs(x) for x in out) or mp.mpf(1)
        return [x / scale for x in out]

    D1 = minor(0, tuple(range(k))) if n >= 2 else [mp.mpf(1)]
    return bernstein(c[n], r0), bernstein(D1, r1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.boundary_conditioning")
    ap.add_argument("--designs", type=int, default=20, help="random designs per model (default 20)")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import mpmath

    import jaxmoto
    from jaxmoto.core.isolation import boundary_polynomials
    from jaxmoto.core.modes import state_matrix_sweep
    from jaxmoto.survey.registry import get_model

    mpmath.mp.dps = 60
    rng = np.random.default_rng(7)
    for name, lo, hi in (("yeh_chen_1990", 0.5, 60.0), ("whipple_meijaard_2007", 0.5, 10.0)):
        model = get_model(name)
        base = model.base_sets[model.default_base]()
        for control in model.controls:
            spread, err0, err1, wrong, dspeed = [], [], [], 0, []
            support = model.charpoly_support(control)
            bp = jax.jit(lambda Q, lo=lo, hi=hi, support=support: boundary_polynomials(Q, lo, hi, support))
            done = 0
            while done < args.designs:
                values = {k: v * rng.uniform(0.8, 1.2) if k != "g" else v for k, v in model.as_dict(base).items()}
                if "B" in values:  # the added camber (0 in Table 1) breaks the polynomial's parity in U
                    values["B"] = rng.uniform(0.0, 1.0)
                p = model.to_params(values)
                if model.consistent_fields:
                    p = model.make_consistent(p, ("H", "j", "Z1"))
                if int(model.validity(p)) != 0:
                    continue
                done += 1
                Q = np.asarray(model.charpoly_in_speed(p, control))
                nz = np.abs(Q[np.abs(Q) > 0])
                spread.append(nz.max() / nz.min())
                D0, D1 = (np.asarray(x) for x in bp(Q))
                e0, e1 = (np.array([float(x) for x in e]) for e in _mp_bernstein(Q, lo, hi, support, mpmath.mp))
                err0.append(np.max(np.abs(D0 - e0)) / np.max(np.abs(e0)))
                err1.append(np.max(np.abs(D1 - e1)) / np.max(np.abs(e1)))
                # An exact zero (a coefficient the structure allows but the algebra cancels) has no sign
                # to get wrong: Descartes' rule reads the rounding there, bounded by the error above.
                wrong += int(sum(np.sum((np.sign(x) != np.sign(e)) & (e != 0)) for x, e in ((D0, e0), (D1, e1))))
                got = jaxmoto.core.analysis.stability_boundaries(model, p, control, (lo, hi))
                grid = np.linspace(lo, hi, 3000)
                A = np.asarray(state_matrix_sweep(model, p, grid, control))
                lam = np.linalg.eigvals(A)
                N = np.sum(lam.real > 1e-9 * np.maximum(1, np.abs(lam).max(-1, keepdims=True)), -1)
                if sum(N[1:] != N[:-1]) == len(got):
                    cells = np.nonzero(N[1:] != N[:-1])[0]
                    for b, c in zip(got, cells, strict=True):
                        dspeed.append(abs(b.speed - _brentq_cell(p, model, control, grid[c], grid[c + 1])))
            print(f"{name} {control}: coefficient spread median {np.median(spread):.1e} (max {np.max(spread):.1e}); "
                  f"Bernstein error D0 {np.max(err0):.1e}, D1 {np.max(err1):.1e} of the largest; wrong signs {wrong}; "
                  f"boundary speed vs LAPACK+brentq max {np.max(dspeed) if dspeed else float('nan'):.1e} m/s "
                  f"({len(dspeed)} boundaries)")  # fmt: skip
    return 0


def _brentq_cell(p, model, control, a, b):
    from scipy.optimize import brentq

    from jaxmoto.core.modes import state_matrix_sweep

    def f(U, which):
        lam = np.linalg.eigvals(np.asarray(state_matrix_sweep(model, p, np.array([U]), control))[0])
        if which == 0:
            return float(np.prod(lam).real)
        i, j = np.triu_indices(lam.size, 1)
        return float(np.prod(lam[i] + lam[j]).real)

    which = 0 if f(a, 0) * f(b, 0) < 0 else 1
    return brentq(lambda U: f(U, which), a, b, xtol=1e-14, rtol=1e-15)


if __name__ == "__main__":
    raise SystemExit(main())
