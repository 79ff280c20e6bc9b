"""Designs of a survey: a full grid, or Sobol / Latin-hypercube / uniform random samples with a
seed (:mod:`scipy.stats.qmc`), or Saltelli's cross-sampled Sobol design for Sobol indices
(:func:`SALib.sample.sobol.sample`), each a deterministic function of the spec and the design
index (Sobol by ``fast_forward``, uniform by per-block seeds, Latin hypercube and Saltelli as one
matrix per process), so that any chunk can be recomputed alone: what makes ``--resume`` and
distributed execution give identical results.

Saltelli (``method = "saltelli"``, ``count = N`` a power of two, ``D`` varied parameters):
``N (2D + 2)`` designs in SALib's order, one block of ``2D + 2`` rows per base sample ``i``:
``A_i``, then ``AB_i^(j)`` (``A_i`` with column ``j`` from ``B_i``) for ``j = 1..D``, then
``BA_i^(j)`` (``B_i`` with column ``j`` from ``A_i``), then ``B_i``, where ``(A_i, B_i)`` is row
``i`` of a scrambled ``2D``-dimensional Sobol sequence seeded with ``seed``.  It is what
:func:`SALib.analyze.sobol.analyze` (``calc_second_order=True``) expects, and what
:func:`jaxmoto.sobol_indices` hands it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .spec import SurveySpec

import functools
import importlib
import os
import threading

import numpy as np

__all__ = ["UNIFORM_BLOCK", "design_values"]


#: Designs per random-number block of the "uniform" method (independent of the chunk size).
UNIFORM_BLOCK = 4096


@functools.lru_cache(maxsize=4)
def _saltelli_matrix(d: int, n_base: int, seed: int) -> np.ndarray:
    """SALib's Saltelli matrix on the unit cube, ``(n_base (2d + 2), d)``; scaled by the caller
    like every other method (SALib's own scaling is the same ``u (max - min) + min``)."""
    from SALib.sample import sobol as salib_sobol

    # The whole matrix at once (it is built row block by row block from one Sobol sequence),
    # once per process: chunks are slices of it.
    problem = {"num_vars": d, "names": [f"x{j}" for j in range(d)], "bounds": [[0.0, 1.0]] * d}
    return salib_sobol.sample(problem, n_base, calc_second_order=True, seed=seed)


@functools.lru_cache(maxsize=4)
def _sobol_engine(d: int, seed: int):
    """A scrambled Sobol engine and the lock that serialises its use, once per process: drawing
    the scrambling (linear matrix scrambles and digital shift) cost more than the points of a
    chunk, 0.63 ms against 0.27 ms per 256-design chunk; ``reset`` + ``fast_forward`` give the
    points of a fresh engine exactly."""
    from scipy.stats import qmc

    return qmc.Sobol(d=d, scramble=True, seed=seed), threading.Lock()


# A forked child must not inherit a lock that another thread held at the fork (nor share state).
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_sobol_engine.cache_clear)


@functools.lru_cache(maxsize=4)
def _lhs_matrix(d: int, n: int, seed: int) -> np.ndarray:
    from scipy.stats import qmc

    # A Latin hypercube is defined for all n designs at once; generate it once per process.
    return qmc.LatinHypercube(d=d, seed=seed).random(n)


def prefetch(spec: SurveySpec) -> threading.Thread | None:
    """Start importing :mod:`scipy.stats` in a daemon thread if the spec's sampling needs it; the
    thread (to join before exiting), or ``None``.

    Importing it costs ~0.55 s, an eighth of a small survey's whole command; started before the
    base design's kernel is loaded (XLA's work, which releases the GIL) it is mostly hidden.  The
    import lock makes the later ``from scipy.stats import qmc`` wait for it or find it done.
    """
    if spec.sampling.method not in ("sobol", "lhs", "saltelli"):
        return None
    thread = threading.Thread(target=importlib.import_module, args=("scipy.stats",), daemon=True)
    thread.start()
    return thread


def _unit_samples(spec: SurveySpec, lo: int, hi: int) -> np.ndarray:
    d = len(spec.parameters)
    m = spec.sampling.method
    if m == "sobol":
        import warnings

        eng, lock = _sobol_engine(d, spec.sampling.seed)
        with lock, warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # balance warning for non-2^m counts
            eng.reset()  # back to the first point, with the scrambling drawn at construction
            if lo:
                eng.fast_forward(lo)
            return eng.random(hi - lo).copy()  # never the engine's own array (its first point)
    if m == "lhs":
        return _lhs_matrix(d, spec.n_designs, spec.sampling.seed)[lo:hi]
    if m == "saltelli":
        return _saltelli_matrix(d, spec.sampling.count, spec.sampling.seed)[lo:hi]
    # uniform: fixed-size blocks, each from its own seed, so values do not depend on chunking.
    out = np.empty((hi - lo, d))
    for b in range(lo // UNIFORM_BLOCK, (hi - 1) // UNIFORM_BLOCK + 1):
        block = np.random.default_rng([spec.sampling.seed, b]).random((UNIFORM_BLOCK, d))
        s, e = max(lo, b * UNIFORM_BLOCK), min(hi, (b + 1) * UNIFORM_BLOCK)
        out[s - lo : e - lo] = block[s - b * UNIFORM_BLOCK : e - b * UNIFORM_BLOCK]
    return out


def design_values(spec: SurveySpec, lo: int, hi: int) -> dict[str, np.ndarray]:
    """Values of the varied parameters for designs ``lo..hi-1`` (deterministic)."""
    if not spec.parameters:
        return {}
    if spec.sampling.method == "grid":
        idx = np.unravel_index(np.arange(lo, hi), spec.grid_shape)
        return {a.name: a.grid_values()[i] for a, i in zip(spec.parameters, idx, strict=True)}
    u = _unit_samples(spec, lo, hi)
    return {a.name: a.min + u[:, j] * (a.max - a.min) for j, a in enumerate(spec.parameters)}
