"""Static structure of a model's equations: which descriptor entries are nonzero, and so which
coefficients of its characteristic polynomial can be (host-side, computed once per model and
control; the traced code never sees a structural zero)."""

from __future__ import annotations

import functools
import itertools

import jax
import numpy as np

from .polynomial import poly_det_support

__all__ = ["charpoly_support", "descriptor_structure", "u_degree"]


@functools.lru_cache(maxsize=64)
def descriptor_structure(model, control: str):
    """Structural nonzeros of ``(M, A_k)`` and the U power that clears each row's negative powers."""
    rng = np.random.default_rng(20261215)
    check = np.random.default_rng(20261221)  # the third design: its own stream, the first two unchanged
    names = list(model.reference_values)
    draws = {}
    for k in names:
        v = model.reference_values[k]
        u, w = np.append(rng.uniform(-1.0, 1.0, (2, 2)), check.uniform(-1.0, 1.0, (2, 1)), axis=1)
        draws[k] = np.asarray(v * (1.0 + 0.3 * u) + (0.1 * w if v == 0.0 else 0.0), np.float64)
    # One compiled program for the three designs: eager dispatch compiled each jnp op on its own
    # (~4.6 s of start-up).  A Compiled object runs on concrete arrays even inside the kernel's trace.
    f = jax.jit(jax.vmap(lambda values: model.terms(model.to_params(values), control)))
    M, A = f.lower(draws).compile()(draws)
    terms = {"M": np.asarray(M)} | {k: np.asarray(a) for k, a in A.items()}
    nz = {k: np.any(m[:2] != 0, axis=0) for k, m in terms.items()}
    # The pattern is read off two designs; a third must not contradict it (an entry that vanishes at
    # two random designs but not everywhere, say a `where` on a parameter, would be dropped).
    wrong = [(k, i, j) for k, m in terms.items() for i, j in zip(*np.nonzero((m[2] != 0) & ~nz[k]), strict=True)]
    if wrong:
        k, i, j = wrong[0]
        name = "M" if k == "M" else f"A_{k}"
        raise ValueError(f"{model.name}: descriptor entry {name}[{i}, {j}] ({control!r}) is zero at two random "
                         "designs but not at a third, so its structural zeros cannot be read off: write it as "
                         "a smooth expression of the parameters (no where or branch that zeroes it)")  # fmt: skip
    seen = {(k, i, j): bool(m[i, j]) for k, m in nz.items() for i in range(m.shape[0]) for j in range(m.shape[1])}
    n = model.n_states(control)
    powers = sorted(k for k in {key[0] for key in seen} if k != "M")
    shift = []
    for i in range(n):
        low = min((k for k in powers if any(seen[(k, i, j)] for j in range(n))), default=0)
        shift.append(max(0, -low))
    return seen, tuple(shift)


def u_degree(E) -> int:
    """The U degree of ``det E`` bound by each row's highest power (``E``: rows of
    :func:`~jaxmoto.core.polynomial.poly_det` entries)."""
    return sum(max((b for e in row for (_, b) in e), default=0) for row in E)


@functools.lru_cache(maxsize=64)
def charpoly_support(model, control: str) -> np.ndarray:
    """Static support of ``model.charpoly_in_speed(p, control)`` (:meth:`jaxmoto.LinearModel.charpoly_support`)."""
    pattern, shift = descriptor_structure(model, control)
    n = model.n_states(control)
    powers = sorted({key[0] for key in pattern} - {"M"})
    K = [[{(1, shift[i])} if pattern[("M", i, j)] else set() for j in range(n)] for i in range(n)]
    for i, j, k in itertools.product(range(n), range(n), powers):
        if pattern[(k, i, j)]:
            K[i][j].add((0, k + shift[i]))
    S = poly_det_support(K, n, u_degree(K))
    S.flags.writeable = False
    return S
