r"""Frequency response and time simulation of one design of any model with declared inputs.

A model of the protocol (:class:`jaxmoto.LinearModel`) with ``inputs`` and (optionally)
``outputs`` is, at a constant forward speed U (m/s),

.. math::  M \dot x = A(U)\,x + B(U)\,u, \qquad y = C x, \qquad
           A(U) = \textstyle\sum_k U^k A_k, \quad B(U) = \sum_k U^k B_k,

with M the descriptor's mass matrix (positive definite: a validity rule).

* :func:`frequency_response`: the complex gain from input ``j`` to output ``i`` at the angular
  frequency omega (rad/s), :math:`G(i\omega) = C\,(i\omega M - A)^{-1} B`, which equals
  ``C (i omega I - M^-1 A)^-1 M^-1 B``.  The steady response to ``u_j = cos(omega t)`` is
  ``|G_ij| cos(omega t + arg G_ij)``: a positive phase leads.  Units: output unit per input unit
  (rad per N m for a steer angle per steer torque).
* :func:`simulate`: the response to inputs held constant between the samples of a time grid
  (zero-order hold), integrated exactly: over a step h, ``x(t + h) = Phi x(t) + Gamma u(t)``
  with ``[[Phi, Gamma], [0, I]] = exp(h [[M^-1 A, M^-1 B], [0, 0]])`` (Van Loan's augmented
  matrix exponential).  The exponential is evaluated in-graph without LAPACK or loops
  (:func:`expm_unrolled`), so simulations are differentiable and safe in any program.

Both are vectorised: every speed and frequency (or every time step) in one compiled call per
(model, control) and array shape.  The complex solve of the frequency response uses LAPACK's LU
(``jnp.linalg.solve``) in its own small program, never inside a loop (see :mod:`jaxmoto.core.linalg`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import as_float64, is_traced
from .analysis import checked, model_first
from .linalg import solve_no_pivot
from .protocol import LinearModel, speed_ok

__all__ = ["FrequencyResponse", "Simulation", "expm_unrolled", "frequency_response", "io_names", "simulate", "system"]


class FrequencyResponse(NamedTuple):
    """Complex gains ``response[s, f, i, j]`` from ``inputs[j]`` to ``outputs[i]`` at ``speeds[s]``
    (m/s) and ``omega[f]`` (rad/s); see the module docstring for the sign convention."""

    speeds: np.ndarray
    omega: np.ndarray
    response: jax.Array
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    @property
    def magnitude(self):
        """``|G|`` (output unit per input unit)."""
        return np.abs(np.asarray(self.response))

    @property
    def phase_deg(self):
        """``arg G`` in degrees, unwrapped along the frequency axis."""
        return np.degrees(np.unwrap(np.angle(np.asarray(self.response)), axis=1))


class Simulation(NamedTuple):
    """States ``x[..., i, :]`` and outputs ``y[..., i, :]`` at ``t[i]`` (s); a leading speed axis
    when :func:`simulate` is given several speeds."""

    t: np.ndarray
    x: jax.Array
    y: jax.Array
    states: tuple[str, ...]
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]


def system(model: LinearModel, p, U, control: str):
    """``(M, A(U), B(U), C)`` of one design at one speed (unchecked kernel; jit/vmap/grad-able).

    Parameters
    ----------
    model : jaxmoto.LinearModel
        A model with declared ``inputs``.
    p : pytree
        One design (the model's parameter pytree).
    U : scalar
        Forward speed, m/s.
    control : str
        A control of the model.
    """
    M, A = model.terms(p, control)
    _, B = model.input_terms(p, control)
    _, C = model.output_terms(p, control)
    if not B:
        raise ValueError(f"{model.name} declares no inputs (LinearModel(inputs=...))")
    return M, sum(U**k * a for k, a in A.items()), sum(U**k * b for k, b in B.items()), C


def _gains(p, speeds, omega, model, control):
    def one_speed(U):
        M, A, B, C = system(model, p, U, control)

        def one_frequency(w):
            Z = jax.lax.complex(-A, w * M)  # i omega M - A
            return C.astype(Z.dtype) @ jnp.linalg.solve(Z, B.astype(Z.dtype))

        return jax.vmap(one_frequency)(omega)

    return jax.vmap(one_speed)(speeds)


_gains_jit = jax.jit(_gains, static_argnames=("model", "control"))


#: Taylor degree and the norm bound after scaling of :func:`expm_unrolled`: the remainder of a
#: degree-18 Taylor polynomial at ``||X||_1 <= 1/2`` is below ``0.5**19 / 19! ~ 2e-23``, far under
#: float64's epsilon, so the only error is the squarings' rounding (as for Pade methods).
_TAYLOR_DEGREE, _SCALED_NORM, _MAX_SQUARINGS = 18, 0.5, 32


def expm_unrolled(X):
    """``exp(X)`` of a small square matrix by scaling and squaring of a Taylor polynomial, all
    unrolled in jnp (no LAPACK, no while loop: safe in any compiled program, differentiable).

    ``X / 2^s`` with ``s = ceil(log2(||X||_1 / 0.5))`` (0 to 32) is exponentiated by Horner's rule to
    degree 18, then squared ``s`` times (each squaring selected by ``s``, so the program has a fixed
    length).  Matrices with ``||X||_1 > 0.5 * 2^32`` give a wrong result; the steps used here are
    far below that.

    Parameters
    ----------
    X : (n, n) array
        A real or complex square matrix (dimensionless: a state matrix times a time step).
    """
    norm = jnp.max(jnp.sum(jnp.abs(X), axis=0))
    s = jnp.clip(jnp.ceil(jnp.log2(jnp.maximum(norm, 1e-300) / _SCALED_NORM)), 0, _MAX_SQUARINGS)
    Y = X / (2.0**s)
    eye = jnp.eye(X.shape[0], dtype=X.dtype)
    E = eye
    for k in range(_TAYLOR_DEGREE, 0, -1):
        E = eye + (Y @ E) / k
    for i in range(_MAX_SQUARINGS):
        E = jnp.where(i < s, E @ E, E)
    return E


def _simulate(p, U, dt, u, x0, model, control):
    M, A, B, C = system(model, p, U, control)
    n, m = B.shape
    Minv = solve_no_pivot(M, jnp.concatenate([A, B], axis=1))  # M^-1 [A, B]
    top = jnp.concatenate([Minv, jnp.zeros((m, n + m), dtype=Minv.dtype)], axis=0)
    E = jax.vmap(lambda h: expm_unrolled(h * top))(dt)  # one exponential per step
    Phi, Gamma = E[:, :n, :n], E[:, :n, n:]

    def step(x, k):
        Ph, Ga, uk = k
        x1 = Ph @ x + Ga @ uk
        return x1, x1

    _, xs = jax.lax.scan(step, x0, (Phi, Gamma, u[:-1]))
    xs = jnp.concatenate([x0[None], xs], axis=0)
    return xs, xs @ C.T


def _simulate_speeds(p, speeds, dt, u, x0, model, control):
    return jax.vmap(lambda U: _simulate(p, U, dt, u, x0, model, control))(speeds)


_simulate_jit = jax.jit(_simulate_speeds, static_argnames=("model", "control"))


@functools.lru_cache(maxsize=64)
def io_names(model: LinearModel, control: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(input names, output names)`` of a control, read from an abstract trace (no computation).

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model.
    control : str
        A control of the model.
    """
    box = {}

    def names(values):
        p = model.to_params(values)
        box["io"] = (model.input_terms(p, control)[0], model.output_terms(p, control)[0])
        return jnp.zeros(())

    jax.eval_shape(names, model.reference_values)
    return box["io"]


def _speeds(model, U):
    U = as_float64(U, "U")
    if U.ndim > 1:
        raise ValueError(f"U must be a speed or a 1-D array of speeds (m/s), got shape {U.shape}")
    if not is_traced(U) and not bool(jnp.all(speed_ok(model, U))):
        rule = ">= 0" if model.min_speed == "nonnegative" else "> 0"
        raise ValueError(f"non-physical input: every forward speed U must be finite and {rule} m/s, "
                         f"got {np.asarray(U)}")  # fmt: skip
    return U


@model_first
def frequency_response(model: LinearModel, p, U, omega, *, control=None) -> FrequencyResponse:
    """Complex gains ``C (i omega M - A(U))^-1 B(U)`` of every input -> output pair (module docstring).

    Parameters
    ----------
    model : jaxmoto.LinearModel
        A model with declared ``inputs``.
    p : pytree or mapping
        One design (float64, physical: checked as by :func:`jaxmoto.core.analysis.checked`).
    U : float or 1-D array
        Forward speed(s), m/s.
    omega : float or 1-D array
        Angular frequencies, rad/s (real; 0 gives the steady-state gain where A(U) is invertible).
    control : str, optional
        A control of the model (may be left out if it has only one).

    Returns
    -------
    FrequencyResponse
        ``response`` of shape (len(U), len(omega), n_outputs, n_inputs), complex128: one compiled
        call for all speeds and frequencies.
    """
    p, _, control = checked(model, p, None, control)
    U = jnp.atleast_1d(_speeds(model, U))
    omega = jnp.atleast_1d(as_float64(omega, "omega"))
    if omega.ndim != 1:
        raise ValueError(f"omega must be a frequency or a 1-D array (rad/s), got shape {omega.shape}")
    inputs, outputs = io_names(model, control)
    if not inputs:
        raise ValueError(f"{model.name} declares no inputs (LinearModel(inputs=...)): no frequency response")
    G = _gains_jit(p, U, omega, model=model, control=control)
    return FrequencyResponse(np.asarray(U), np.asarray(omega), G, inputs, outputs)


@model_first
def simulate(model: LinearModel, p, U, t, inputs, *, x0=None, control=None) -> Simulation:
    """Response of one design to inputs held between samples (zero-order hold), exact (module docstring).

    Parameters
    ----------
    model : jaxmoto.LinearModel
        A model with declared ``inputs``.
    p : pytree or mapping
        One design.
    U : float or 1-D array
        Forward speed(s), m/s; several speeds give a leading speed axis.
    t : 1-D array
        Increasing sample times, s (at least two); the step may vary.
    inputs : mapping name -> 1-D array, or array of shape (len(t), n_inputs)
        Input values ``u(t[i])``, held on ``[t[i], t[i+1])``; inputs left out of a mapping are zero.
        The last sample's value is not used.  Units: the model's (N m, rad).
    x0 : 1-D array, optional
        Initial state (default zero), in the order of ``model.states[control]``.
    control : str, optional
        A control of the model.

    Returns
    -------
    Simulation
        ``x`` (len(t), n) and ``y`` (len(t), n_outputs), with a leading speed axis for an array U.
    """
    p, _, control = checked(model, p, None, control)
    U = _speeds(model, U)
    scalar = U.ndim == 0
    t = np.asarray(as_float64(t, "t"))
    if t.ndim != 1 or t.size < 2 or not np.all(np.diff(t) > 0):
        raise ValueError("t must be a 1-D array of at least two increasing times (s)")
    names, outputs = io_names(model, control)
    if not names:
        raise ValueError(f"{model.name} declares no inputs (LinearModel(inputs=...)): nothing to simulate")
    if isinstance(inputs, Mapping):
        unknown = [k for k in inputs if k not in names]
        if unknown:
            raise ValueError(f"unknown input(s) {', '.join(map(repr, unknown))} of {model.name} ({control}); "
                             f"its inputs are {', '.join(names)}")  # fmt: skip
        u = np.zeros((t.size, len(names)))
        for j, k in enumerate(names):
            if k in inputs:
                u[:, j] = np.broadcast_to(np.asarray(as_float64(inputs[k], f"inputs[{k!r}]")), t.shape)
    else:
        u = np.asarray(as_float64(inputs, "inputs"))
        if u.shape != (t.size, len(names)):
            raise ValueError(f"inputs must have shape ({t.size}, {len(names)}) for the inputs {', '.join(names)}, "
                             f"got {u.shape}")  # fmt: skip
    n = model.n_states(control)
    x0 = np.zeros(n) if x0 is None else np.asarray(as_float64(x0, "x0"))
    if x0.shape != (n,):
        raise ValueError(f"x0 must have shape ({n},) for the states {', '.join(model.states[control])}")
    xs, ys = _simulate_jit(p, jnp.atleast_1d(U), jnp.asarray(np.diff(t)), jnp.asarray(u), jnp.asarray(x0),
                           model=model, control=control)  # fmt: skip
    if scalar:
        xs, ys = xs[0], ys[0]
    return Simulation(t, xs, ys, model.states[control], outputs, names)
