"""Conditioning of the grid-free boundary finder: ``python -m benchmarks.boundary_conditioning [--designs N]``.

For random designs of both built-in models (each parameter but g scaled by a factor in [0.8, 1.2];
Yeh & Chen made consistent), per control, it prints:

* the spread of the characteristic polynomial's coefficients ``Q[a, b]`` (largest / smallest
  nonzero magnitude);
* the error of the Bernstein coefficients of ``D0 = c_n`` and ``D1 = Delta_(n-1)`` that
  :func:`jaxmoto.core.isolation.boundary_polynomials` computes in float64, against the same
  arithmetic carried out with 60-digit mpmath numbers from the same ``Q`` (relative to the largest
  coefficient), and how many coefficients have the wrong sign (what Descartes' rule reads);
* the largest difference of the boundary speeds from LAPACK eigenvalues + brentq on a fine grid
  (an independent route; pairs closer than its grid excluded).
"""

from __future__ import annotations

import argparse
from math import comb

import numpy as np

__all__ = ["main"]


def _mp_bernstein(Q, lo, hi, mp):
    """D0, D1 Bernstein coefficients with mpmath numbers (the float64 code's arithmetic, exactly)."""
    n, d = Q.shape[0] - 1, Q.shape[1] - 1
    lo, hi = mp.mpf(lo), mp.mpf(hi)
    T = [[sum(comb(i, k) * comb(d - i, b - k) * hi**k * lo ** (b - k) for k in range(min(i, b) + 1)
              if b - k <= d - i) / comb(d, b) for i in range(d + 1)] for b in range(d + 1)]  # fmt: skip
    C = [[sum(mp.mpf(float(Q[n - j, b])) * T[b][i] for b in range(d + 1)) for i in range(d + 1)] for j in range(n + 1)]
    S = [[C[j][i] * comb(d, i) for i in range(d + 1)] for j in range(n + 1)]
    k = n - 1
    memo = {}

    def conv(f, g):
        out = [mp.mpf(0)] * (len(f) + len(g) - 1)
        for i, x in enumerate(f):
            for j, y in enumerate(g):
                out[i + j] += x * y
        return out

    def minor(r, cols):
        if r == k:
            return [mp.mpf(1)]
        if cols not in memo:
            total = [mp.mpf(0)] * ((k - r) * d + 1)
            for idx, j in enumerate(cols):
                m = 2 * j - r + 1
                if 0 <= m <= n:
                    t = conv(S[m], minor(r + 1, cols[:idx] + cols[idx + 1:]))
                    total = [a + (-b if idx % 2 else b) for a, b in zip(total, t, strict=True)]
            memo[cols] = total
        return memo[cols]

    D1 = [x / comb(k * d, i) for i, x in enumerate(minor(0, tuple(range(k))))]
    scale = max(abs(x) for row in C for x in row)
    return np.array([float(x / scale) for x in C[n]]), np.array([float(x / scale**k) for x in D1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.boundary_conditioning")
    ap.add_argument("--designs", type=int, default=20, help="random designs per model (default 20)")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import mpmath

    import jaxmoto
    from jaxmoto.core.isolation import boundary_polynomials
    from jaxmoto.survey.kernel import state_matrix_sweep
    from jaxmoto.survey.registry import get_model

    mpmath.mp.dps = 60
    rng = np.random.default_rng(7)
    for name, lo, hi in (("yeh_chen_1990", 0.5, 60.0), ("whipple_meijaard_2007", 0.5, 10.0)):
        model = get_model(name)
        base = model.base_sets[model.default_base]()
        for control in model.controls:
            spread, err0, err1, wrong, dspeed = [], [], [], 0, []
            bp = jax.jit(lambda Q, lo=lo, hi=hi: boundary_polynomials(Q, lo, hi))
            done = 0
            while done < args.designs:
                values = {k: v * rng.uniform(0.8, 1.2) if k != "g" else v for k, v in model.as_dict(base).items()}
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
                e0, e1 = _mp_bernstein(Q, lo, hi, mpmath.mp)
                err0.append(np.max(np.abs(D0 - e0)) / np.max(np.abs(e0)))
                err1.append(np.max(np.abs(D1 - e1)) / np.max(np.abs(e1)))
                wrong += int(np.sum(np.sign(D0) != np.sign(e0)) + np.sum(np.sign(D1) != np.sign(e1)))
                got = jaxmoto.core.analysis.stability_boundaries(model, p, control, (lo, hi))
                grid = np.linspace(lo, hi, 3000)
                A = np.asarray(state_matrix_sweep(p, grid, model, control))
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

    from jaxmoto.survey.kernel import state_matrix_sweep

    def f(U, which):
        lam = np.linalg.eigvals(np.asarray(state_matrix_sweep(p, np.array([U]), model, control))[0])
        if which == 0:
            return float(np.prod(lam).real)
        i, j = np.triu_indices(lam.size, 1)
        return float(np.prod(lam[i] + lam[j]).real)

    which = 0 if f(a, 0) * f(b, 0) < 0 else 1
    return brentq(lambda U: f(U, which), a, b, xtol=1e-14, rtol=1e-15)


if __name__ == "__main__":
    raise SystemExit(main())
