"""The Whipple benchmark's canonical matrices (Appendix A), its state space and its descriptor
``M x' = (A_0 + v A_1 + v^2 A_2) x`` for the model protocol; validity (a positive-definite mass matrix)."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..core.linalg import solve_small
from ..core.validity import RULES, Validity, violates
from .params import _INERTIA_TENSORS, PARAMETERS, WhippleParams, _parameter_validity

_C = Validity

__all__ = [
    "CanonicalMatrices",
    "canonical_matrices_kernel",
    "descriptor_kernel",
    "state_space_kernel",
    "validity_kernel",
]


class CanonicalMatrices(NamedTuple):
    """``M q'' + v C1 q' + (g K0 + v^2 K2) q = f`` with ``q = (phi, delta)``, eq. (A 1).

    Rows are the lean and steer equations (N m), columns phi and delta.
    """

    M: jax.Array  #: (2, 2) mass matrix, kg m^2
    C1: jax.Array  #: (2, 2) velocity coefficients, kg m (times v)
    K0: jax.Array  #: (2, 2) gravity stiffness, kg m (times g)
    K2: jax.Array  #: (2, 2) velocity-squared stiffness, kg (times v^2)


def _entries(p: WhippleParams) -> dict[str, Any]:
    """The entries of M, C1, K0, K2 by Appendix A, eqs (A 1)-(A 23), as scalar expressions.

    Works element-wise on broadcastable leaves (used by the validity check on batches).
    """
    sl, cl = jnp.sin(p.lam), jnp.cos(p.lam)
    # Whole bicycle T, eqs (A 1)-(A 7); the wheels are axisymmetric.
    mT = p.mR + p.mB + p.mH + p.mF
    xT = (p.xB * p.mB + p.xH * p.mH + p.w * p.mF) / mT
    zT = (-p.rR * p.mR + p.zB * p.mB + p.zH * p.mH - p.rF * p.mF) / mT
    IRzz, IFzz = p.IRxx, p.IFxx
    ITxx = (
        p.IRxx + p.IBxx + p.IHxx + p.IFxx
        + p.mR * p.rR**2 + p.mB * p.zB**2 + p.mH * p.zH**2 + p.mF * p.rF**2
    )  # fmt: skip
    ITxz = p.IBxz + p.IHxz - p.mB * p.xB * p.zB - p.mH * p.xH * p.zH + p.mF * p.w * p.rF
    ITzz = IRzz + p.IBzz + p.IHzz + IFzz + p.mB * p.xB**2 + p.mH * p.xH**2 + p.mF * p.w**2
    # Front assembly A = H + F, eqs (A 8)-(A 12).
    mA = p.mH + p.mF
    xA = (p.xH * p.mH + p.w * p.mF) / mA
    zA = (p.zH * p.mH - p.rF * p.mF) / mA
    IAxx = p.IHxx + p.IFxx + p.mH * (p.zH - zA) ** 2 + p.mF * (p.rF + zA) ** 2
    IAxz = p.IHxz - p.mH * (p.xH - xA) * (p.zH - zA) + p.mF * (p.w - xA) * (p.rF + zA)
    IAzz = p.IHzz + IFzz + p.mH * (p.xH - xA) ** 2 + p.mF * (p.w - xA) ** 2
    # Distance of A's mass centre ahead of the steer axis, eq. (A 13), and A's inertias about
    # the steer axis (lambda) and the products with x and z, eqs (A 14)-(A 16).
    uA = (xA - p.w - p.c) * cl - zA * sl
    IAll = mA * uA**2 + IAxx * sl**2 + 2 * IAxz * sl * cl + IAzz * cl**2
    IAlx = -mA * uA * zA + IAxx * sl + IAxz * cl
    IAlz = mA * uA * xA + IAxz * sl + IAzz * cl
    # Trail ratio, eq. (A 17), and gyrostatic coefficients, eqs (A 18)-(A 19).
    mu = p.c / p.w * cl
    # A wheel of zero radius (a skate) has no spin inertia (validity): its gyrostatic term is zero.
    SR = jnp.where(p.rR > 0, p.IRyy / jnp.where(p.rR > 0, p.rR, 1.0), 0.0)
    SF = jnp.where(p.rF > 0, p.IFyy / jnp.where(p.rF > 0, p.rF, 1.0), 0.0)
    ST = SR + SF
    SA = mA * uA + mu * mT * xT
    zero = jnp.zeros_like(mT)
    return {
        # eq. (A 20)
        "M": ((ITxx, IAlx + mu * ITxz), (IAlx + mu * ITxz, IAll + 2 * mu * IAlz + mu**2 * ITzz)),
        # eq. (A 21)
        "K0": ((mT * zT, -SA), (-SA, -SA * sl)),
        # eq. (A 22)
        "K2": ((zero, (ST - mT * zT) / p.w * cl), (zero, (SA + SF * sl) / p.w * cl)),
        # eq. (A 23)
        "C1": (
            (zero, mu * ST + SF * cl + ITxz / p.w * cl - mu * mT * zT),
            (-(mu * ST + SF * cl), IAlz / p.w * cl + mu * (SA + ITzz / p.w * cl)),
        ),
    }


def _matrix(rows):
    return jnp.stack([jnp.stack(row, axis=-1) for row in rows], axis=-2)


def canonical_matrices_kernel(p: WhippleParams) -> CanonicalMatrices:
    """Unchecked ``(M, C1, K0, K2)`` for one design (for use inside jit/vmap)."""
    e = _entries(p)
    return CanonicalMatrices(_matrix(e["M"]), _matrix(e["C1"]), _matrix(e["K0"]), _matrix(e["K2"]))


def state_space_kernel(p: WhippleParams, v):
    """Unchecked ``(A, B)`` for one design and speed (for use inside jit/vmap).

    ``A`` is (4, 4) on the states :data:`STATES` = (phi, delta, phi_dot, delta_dot); ``B`` is
    (4, 2) on the inputs :data:`INPUTS` = (T_phi, T_delta).  See the module docstring.
    """
    m = canonical_matrices_kernel(p)
    K = p.g * m.K0 + v**2 * m.K2
    rhs = solve_small(m.M, jnp.concatenate([-K, -v * m.C1, jnp.eye(2, dtype=m.M.dtype)], axis=1))
    zeros, eye = jnp.zeros((2, 2), dtype=rhs.dtype), jnp.eye(2, dtype=rhs.dtype)
    A = jnp.block([[zeros, eye], [rhs[:, :2], rhs[:, 2:4]]])
    B = jnp.concatenate([zeros, rhs[:, 4:]], axis=0)
    return A, B


def descriptor_kernel(p: WhippleParams, control: str = "free"):
    """``(M, {0: A_0, 1: A_1, 2: A_2})`` of ``M x' = (A_0 + v A_1 + v^2 A_2) x`` on :data:`STATES`
    (the model protocol, :class:`jaxmoto.LinearModel`): ``blockdiag(I, M) x' =
    [[0, I], [-g K0, 0]] x + v [[0, 0], [0, -C1]] x + v^2 [[0, 0], [-K2, 0]] x``."""
    del control
    m = canonical_matrices_kernel(p)
    z, eye = jnp.zeros((2, 2), dtype=m.M.dtype), jnp.eye(2, dtype=m.M.dtype)
    M = jnp.block([[eye, z], [z, m.M]])
    return M, {0: jnp.block([[z, eye], [-p.g * m.K0, z]]), 1: jnp.block([[z, z], [z, -m.C1]]),
               2: jnp.block([[z, z], [-m.K2, z]])}  # fmt: skip


def _mass_matrix_ok(p: WhippleParams):
    (m11, m12), (_, m22) = _entries(p)["M"]
    return (m11 > 0) & (m11 * m22 - m12**2 > 0)


def validity_kernel(p: WhippleParams, v=None):
    """:class:`jaxmoto.Validity` code (int8) of a design and, optionally, a speed; vmap-able.

    0 is valid; otherwise the lowest failing code: ``NONFINITE`` (a parameter or v),
    ``NONPOSITIVE_MASS`` (mR, mB, mH, mF), ``NONPOSITIVE_INERTIA`` (a moment of inertia),
    ``NONPOSITIVE_LENGTH`` (w, rR, rF), ``RAKE_OUT_OF_RANGE`` (lam outside (-pi/2, pi/2)),
    ``INERTIA_NOT_POSITIVE_DEFINITE`` (IBxx IBzz <= IBxz^2, IHxx IHzz <= IHxz^2, or the mass
    matrix M is not positive definite), ``NONPOSITIVE_GRAVITY`` (g) and ``NONPOSITIVE_SPEED``
    (v < 0; v = 0 is valid for this model).
    """
    p = jax.tree_util.tree_map(jnp.asarray, p)
    code = _parameter_validity(p)
    code = jnp.where((code == 0) & ~_mass_matrix_ok(p), jnp.int8(_C.INERTIA_NOT_POSITIVE_DEFINITE), code)
    if v is not None:
        v = jnp.asarray(v)
        code = jnp.broadcast_to(code, jnp.broadcast_shapes(code.shape, jnp.shape(v)))
        code = jnp.where((code == 0) & ~jnp.isfinite(v), jnp.int8(_C.NONFINITE), code)
        code = jnp.where((code == 0) & ~(v >= 0), jnp.int8(_C.NONPOSITIVE_SPEED), code)
    return code


_canonical_jit = jax.jit(canonical_matrices_kernel)


def _describe_invalid(p: WhippleParams, code: int) -> str:
    """Human-readable reason for a parameter :class:`Validity` code, naming the offending values."""
    code = Validity(int(code))
    values = {k: float(v) for k, v in p.to_dict().items()}
    if code == _C.NONFINITE:
        bad = [f"{k} = {v}" for k, v in values.items() if not math.isfinite(v)]
        return f"non-finite value(s): {', '.join(bad)}"
    if code == _C.INERTIA_NOT_POSITIVE_DEFINITE:
        for body, xx, zz, xz in _INERTIA_TENSORS:
            if not values[xx] * values[zz] - values[xz] ** 2 >= 0:
                return (
                    f"{body} inertia tensor not positive semi-definite: {xx} = {values[xx]}, "
                    f"{zz} = {values[zz]}, {xz} = {values[xz]} kg m^2 (need {xx}*{zz} >= {xz}^2)"
                )
        M = np.asarray(_canonical_jit(p).M)
        return f"mass matrix M not positive definite: M = {M.tolist()} kg m^2"
    offenders = []
    for info in PARAMETERS:
        if info.code != code or info.constraint == "any":
            continue
        v = values[info.name]
        if bool(violates(info.constraint, v, xp=np)):
            offenders.append(f"{info.name} = {v} {info.unit} ({info.meaning}) {RULES[info.constraint]}")
    if code == _C.NONPOSITIVE_LENGTH and not offenders:
        offenders = [f"{i} = {values[i]} kg m^2 on a wheel of radius {r} = 0 (a skate cannot spin)"
                     for r, i in (("rR", "IRyy"), ("rF", "IFyy")) if values[r] == 0 and values[i] != 0]  # fmt: skip
    return f"{code.name.lower().replace('_', ' ')}: " + "; ".join(offenders)
