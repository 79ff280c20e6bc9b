"""The tests' independent route to the Whipple bicycle's stability: one copy, imported by
test_analyze, test_optimize and test_boundaries (``tests/`` is on ``sys.path``, as for
``toy_models``; conftest.py lists the shared helpers).

The benchmark's canonical matrices ``M q'' + v C1 q' + (g K0 + v^2 K2) q = 0`` (Meijaard et al.
2007, eq (A1)) are put in first-order form here in NumPy, their eigenvalues come from LAPACK
(``numpy.linalg.eigvals``) and crossings from scipy's ``brentq``.  Nothing of jaxmoto's own route
(characteristic polynomials, the in-XLA root finder, the boundary refinement) is used; only the
four canonical matrices are shared, and those are pinned against the published benchmark values
in test_whipple.
"""

import numpy as np
from scipy.optimize import brentq

import jaxmoto

#: |Im lambda| above which an eigenvalue counts as one of a complex pair (the benchmark's
#: eigenvalues are O(1-10) 1/s, so real ones have exactly zero or ~1e-15 imaginary parts).
COMPLEX = 1e-6


def whipple_A(p):
    """``v -> A(v)``: the Whipple state matrix ``[[0, I], [-M^-1 (g K0 + v^2 K2), -v M^-1 C1]]``
    of design ``p`` (``v`` a scalar or an array of speeds, m/s; the result stacks on its shape)."""
    M, C1, K0, K2 = (np.asarray(x) for x in jaxmoto.whipple.canonical_matrices(p))
    Mi = np.linalg.inv(M)
    g = float(jaxmoto.whipple.WHIPPLE.as_dict(p)["g"])

    def A(v):
        v = np.asarray(v, float)[..., None, None]
        lower = np.concatenate([-Mi @ (g * K0 + v**2 * K2), -v * (Mi @ C1)], axis=-1)
        upper = np.broadcast_to(np.concatenate([np.zeros((2, 2)), np.eye(2)], axis=-1), lower.shape)
        return np.concatenate([upper, lower], axis=-2)

    return A


def largest_real_part(A, v, oscillatory):
    """The largest real part of the complex (``oscillatory``: the weave) or of the real (the
    capsize) eigenvalues of ``A(v)``; -inf where there are none (no complex pair at the lowest speeds)."""
    w = np.linalg.eigvals(A(v))
    pick = np.abs(w.imag) > COMPLEX if oscillatory else np.abs(w.imag) <= COMPLEX
    return w.real[pick].max(initial=-np.inf)


def weave_and_capsize(p, brackets, xtol=1e-14, rtol=1e-15):
    """``{"weave": m/s, "capsize": m/s}``: brentq of :func:`largest_real_part` in
    ``brackets[name] = (low, high)`` (brentq fails loudly if a bracket holds no sign change)."""
    A = whipple_A(p)
    return {name: brentq(lambda v, osc=(name == "weave"): largest_real_part(A, v, osc), *brackets[name],
                         xtol=xtol, rtol=rtol)
            for name in ("weave", "capsize")}  # fmt: skip
