"""Plug-in models whose stability boundaries are known in closed form, for the boundary tests.

``CROSSINGS``: three states, ``x' = T (A_0 + U A_1 + U^2 A_2) T^-1 x`` with a fixed, dense mixing
``T`` (so that no entry is structurally zero and the characteristic polynomial is not block
diagonal), whose eigenvalues are, exactly,

* one real eigenvalue ``q (U - Ur)`` -- a divergence boundary at ``U = Ur`` (destabilising if
  ``q > 0``);
* a complex pair ``s (U - Ua)(U - Ub) +- i w`` -- oscillatory boundaries at ``Ua`` and ``Ub``
  (``s > 0``: unstable outside ``[Ua, Ub]``), a tangency where ``Ua = Ub``.

``UNDEFINED``: a two-state model whose descriptor is NaN for masses below 1000 kg, and
``ALL_NAN``: one that is NaN everywhere (equations undefined).
"""

import jax.numpy as jnp
import numpy as np

import jaxmoto

_T = np.array([[1.0, 0.3, -0.2], [0.1, 1.0, 0.4], [-0.3, 0.2, 1.0]])
_TI = np.linalg.inv(_T)


def _mix(a):
    return _T @ a @ _TI


def _crossings(p, control):
    del control
    q, Ur, s, Ua, Ub, w = (p[k] for k in ("q", "Ur", "s", "Ua", "Ub", "w"))
    zero = 0.0 * q
    # Real eigenvalue q (U - Ur); pair sigma +- i w with sigma = s (U^2 - (Ua + Ub) U + Ua Ub).
    A0 = jnp.array([[-q * Ur, zero, zero], [zero, s * Ua * Ub, w], [zero, -w, s * Ua * Ub]])
    A1 = jnp.array([[q, zero, zero], [zero, -s * (Ua + Ub), zero], [zero, zero, -s * (Ua + Ub)]])
    A2 = jnp.array([[zero, zero, zero], [zero, s, zero], [zero, zero, s]])
    return jnp.eye(3) + zero, {0: _mix(A0), 1: _mix(A1), 2: _mix(A2)}


CROSSINGS = jaxmoto.LinearModel(
    name="toy_crossings",
    parameters={
        "q": (1.0, "1/m", "slope of the real eigenvalue in speed"),
        "Ur": (5.0, "m/s", "speed where the real eigenvalue crosses zero"),
        "s": (1.0, "s/m^2", "curvature of the complex pair's real part in speed"),
        "Ua": (4.0, "m/s", "first crossing of the complex pair"),
        "Ub": (100.0, "m/s", "second crossing of the complex pair"),
        "w": (3.0, "1/s", "imaginary part of the complex pair"),
    },
    states=("x1", "x2", "x3"),
    descriptor=_crossings,
    domains={"w": "positive"},
    min_speed="nonnegative",
    reference="closed-form test model (tests/toy_models.py)",
)


def crossings(**values):
    """A ``CROSSINGS`` design: the reference values with ``values`` changed."""
    return {**CROSSINGS.reference_values, **{k: float(v) for k, v in values.items()}}


def _undefined(p, control):
    del control
    m, k = p["m"], p["k"]
    nan_below = jnp.where(m < 1000.0, jnp.nan, 1.0)
    return jnp.array([[m, 0.0 * m], [0.0 * m, m]]) * nan_below, {0: jnp.array([[0.0 * k, k], [-k, -k]]) * nan_below}


UNDEFINED = jaxmoto.LinearModel(
    name="toy_undefined",
    parameters={"m": (1500.0, "kg", "mass"), "k": (1.0e4, "N/m", "stiffness")},
    states=("x", "v"),
    descriptor=_undefined,
    domains={"m": "positive", "k": "positive"},
    reference="test model whose equations are undefined (NaN) below m = 1000 kg",
)


def _all_nan(p, control):
    del control
    nan = jnp.nan * p["m"]
    return jnp.full((2, 2), nan), {0: jnp.full((2, 2), nan)}


ALL_NAN = jaxmoto.LinearModel(
    name="toy_all_nan",
    parameters={"m": (1500.0, "kg", "mass")},
    states=("x", "v"),
    descriptor=_all_nan,
    domains={"m": "positive"},
    reference="test model whose descriptor is NaN everywhere",
)


def _listed(p, control):
    del control
    return jnp.eye(2) * p["m"], [jnp.eye(2)]


LISTED = jaxmoto.LinearModel(
    name="toy_listed",
    parameters={"m": (1.0, "kg", "mass")},
    states=("x", "v"),
    descriptor=_listed,
    reference="test model whose descriptor returns a list instead of {power: A_k}",
)
