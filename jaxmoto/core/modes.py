r"""Modes of one design over many speeds: eigenvalues, frequency, damping, time to double or
halve, normalised eigenvectors and the model's mode names, for any model of the protocol.

For an eigenvalue :math:`\lambda = \sigma + i\omega_d` (1/s) of the state matrix ``A(U)``:

* frequency ``f = |omega_d| / (2 pi)`` in Hz (0 for a real eigenvalue);
* damping ratio ``zeta = -sigma / |lambda|`` (1 for a stable real root, -1 for an unstable one;
  positive is damped);
* time to double ``ln 2 / sigma`` (s) where ``sigma > 0``, time to halve ``ln 2 / -sigma`` where
  ``sigma < 0`` (the amplitude's envelope ``e^{sigma t}``); NaN otherwise;
* the eigenvector scaled so that its largest component (in the states' own units: rad, rad/s,
  m/s) is 1 at phase 0; the mode shape is then each state's magnitude and phase (degrees)
  relative to it.

The state matrices of every speed come from one compiled call (``jax.vmap`` of
:meth:`jaxmoto.LinearModel.state_space`); eigenvalues and eigenvectors from LAPACK, in NumPy on
the host for :func:`modes`, in a small jitted program of their own for :func:`eigenvalue_sweep`
(never inside a loop: :mod:`jaxmoto.core.linalg`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import as_float64
from .analysis import checked, model_first
from .protocol import LinearModel, speed_ok
from .stability import sorted_eigenvalues

__all__ = ["Modes", "eigenvalue_sweep", "host_eigenvalues", "modes", "modes_of_matrices", "state_matrix_sweep",
           "track_branches"]  # fmt: skip


def _state(p, U, model, control):
    return model.state_space(p, U, control)[0]


def _states(p, speeds, model, control):
    return jax.vmap(lambda U: _state(p, U, model, control))(speeds)


def _eigs(p, speeds, model, control):
    return jax.vmap(lambda U: sorted_eigenvalues(_state(p, U, model, control)))(speeds)


_states_jit = jax.jit(_states, static_argnames=("model", "control"))
_eigs_jit = jax.jit(_eigs, static_argnames=("model", "control"))


def _checked_speeds(model: LinearModel, p, speeds, control):
    p, _, control = checked(model, p, None, control)
    speeds = jnp.atleast_1d(as_float64(speeds, "speeds"))
    if speeds.ndim != 1:
        raise ValueError(f"speeds must be a speed or a 1-D array of speeds (m/s), got shape {speeds.shape}")
    if not bool(jnp.all(speed_ok(model, speeds))):
        rule = ">= 0" if model.min_speed == "nonnegative" else "> 0"
        raise ValueError(f"non-physical input: every forward speed must be finite and {rule} m/s, "
                         f"got {np.asarray(speeds)}")  # fmt: skip
    return p, speeds, control


def host_eigenvalues(A: np.ndarray) -> np.ndarray:
    """Eigenvalues of stacked state matrices with NumPy (LAPACK ``geev``, outside XLA), each row
    sorted by decreasing real part, then decreasing imaginary part (as :func:`jaxmoto.eigenvalues`).

    Parameters
    ----------
    A : numpy.ndarray
        State matrices, ``(..., n, n)``.

    Returns
    -------
    numpy.ndarray
        ``(..., n)`` complex eigenvalues.
    """
    lam = np.linalg.eigvals(A)
    order = np.lexsort((-lam.imag, -lam.real), axis=-1)
    return np.take_along_axis(lam, order, axis=-1)


def state_matrix_sweep(model: LinearModel, p, speeds, control=None):
    """State matrices ``A(U)`` of one design at every speed, one compiled call: (len(speeds), n, n).

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model.
    p : pytree or mapping
        One design (float64, physical).
    speeds : float or 1-D array
        Forward speeds, m/s.
    control : str, optional
        A control of the model (may be left out if it has only one).
    """
    p, speeds, control = _checked_speeds(model, p, speeds, control)
    return _states_jit(p, speeds, model=model, control=control)


def eigenvalue_sweep(model: LinearModel, p, speeds, control=None):
    """Eigenvalues (1/s, complex128) at every speed in one compiled call, each row sorted by
    decreasing real part: (len(speeds), n).  Differentiable in ``p`` (distinct eigenvalues).

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model.
    p : pytree or mapping
        One design.
    speeds : float or 1-D array
        Forward speeds, m/s.
    control : str, optional
        A control of the model.
    """
    p, speeds, control = _checked_speeds(model, p, speeds, control)
    return _eigs_jit(p, speeds, model=model, control=control)


class Modes(NamedTuple):
    """Modes of one design and control at ``speeds[s]`` (m/s); mode ``i`` of speed ``s`` is column
    ``i`` (sorted by decreasing real part).  See the module docstring for the definitions."""

    speeds: np.ndarray  #: (S,) m/s
    eigenvalues: np.ndarray  #: (S, n) complex, 1/s
    frequency_hz: np.ndarray  #: (S, n) Hz
    damping_ratio: np.ndarray  #: (S, n)
    time_to_double: np.ndarray  #: (S, n) s, NaN unless growing
    time_to_halve: np.ndarray  #: (S, n) s, NaN unless decaying
    eigenvectors: np.ndarray  #: (S, n_states, n) complex, largest component 1
    names: np.ndarray | None  #: (S, n) str, the model's mode names, or None if it names none
    states: tuple[str, ...]
    control: str


@model_first
def modes(model: LinearModel, p, speeds, control=None) -> Modes:
    """Eigenvalues, frequencies, damping ratios, times to double or halve, normalised eigenvectors
    and (where the model names them: ``LinearModel(mode_names=...)``) names of every mode of one
    design at every speed.

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model; may be left out when ``p`` is a parameter pytree that names it
        (``f(p, ...)``: :func:`jaxmoto.core.protocol.model_of`).
    p : pytree or mapping
        One design.
    speeds : float or 1-D array
        Forward speeds, m/s.
    control : str, optional
        A control of the model (may be left out if it has only one).

    Returns
    -------
    Modes
    """
    p, speeds, control = _checked_speeds(model, p, speeds, control)
    return modes_of_matrices(model, _states_jit(p, speeds, model=model, control=control), speeds, control)


def modes_of_matrices(model: LinearModel, A, speeds, control: str) -> Modes:
    """:class:`Modes` from state matrices already computed (host side, NumPy LAPACK).

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model (its ``mode_names`` and states).
    A : (S, n, n) array
        State matrices at ``speeds``.
    speeds : (S,) array
        Forward speeds, m/s.
    control : str
        The control of ``A``.
    """
    A = np.asarray(A)
    w, V = np.linalg.eig(A)
    order = np.argsort(-w.real, axis=-1, kind="stable")
    w = np.take_along_axis(w, order, axis=-1)
    V = np.take_along_axis(V, order[:, None, :], axis=-1)
    big = np.argmax(np.abs(V), axis=1)  # (S, n): index of the largest component of each vector
    pivot = np.take_along_axis(V, big[:, None, :], axis=1)
    V = V / pivot
    sigma = w.real
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(np.abs(w) > 0, -sigma / np.abs(w), np.nan)
        double = np.where(sigma > 0, np.log(2.0) / sigma, np.nan)
        halve = np.where(sigma < 0, np.log(2.0) / -sigma, np.nan)
    names = None
    if model.mode_names is not None:
        S = np.asarray(speeds)
        names = np.array([list(model.mode_names(w[s], V[s], float(S[s]), control)) for s in range(len(S))],
                         dtype=object)  # fmt: skip
    return Modes(np.asarray(speeds), w, np.abs(w.imag) / (2 * np.pi), zeta, double, halve, V, names,
                 model.states[control], control)  # fmt: skip


def track_branches(eigenvalues) -> np.ndarray:
    """Reorder each row of ``eigenvalues`` (S, n) so that column ``i`` follows one branch across
    speeds: each speed's eigenvalues are matched to the previous speed's by the assignment of
    least total distance ``|lambda_i(U_s) - lambda_j(U_{s+1})|`` (scipy's linear_sum_assignment).
    Returns the (S, n) permutation indices (apply with ``np.take_along_axis``).

    Parameters
    ----------
    eigenvalues : (S, n) complex array
        Eigenvalues over increasing speeds.
    """
    from scipy.optimize import linear_sum_assignment

    w = np.asarray(eigenvalues)
    perm = np.empty(w.shape, dtype=int)
    perm[0] = np.arange(w.shape[1])
    for s in range(1, w.shape[0]):
        prev = w[s - 1, perm[s - 1]]
        cost = np.abs(prev[:, None] - w[s][None, :])
        rows, cols = linear_sum_assignment(cost)
        perm[s, rows] = cols
    return perm
