"""Steady-state cornering, eqs (5)-(8) and (15)-(19).

Steady turning drops the time-varying terms of eqs (1)-(4) (v' = r' = phi' = delta' = 0) and
uses ``1/R = r/U`` (curvature, 1/m, > 0 turning right) and ``beta = v/U`` (sideslip, rad).

Closed forms (our derivation; the paper's Appendix is only partly legible).  With
``M = m1 + m2``, ``l = a + b``, ``s, c = sin eps, cos eps``, the axle shares of the mass
``m_f = (M b + m1 k)/l`` and ``m_r = (M a - m1 k)/l``, the tyre-camber mismatch
``kappa = Cg2/Ca2 - Cg1/Ca1``, the spin momentum per unit speed
``sg = iyy1/Rf + (iyy2 + xi iyy3)/Rr`` (kg m), ``e = t Z1 - m1 g c1`` (N m) and
``w = m1 g j + hb Z1`` (N m):

* fixed control, eq (5): ``1/R = (r1 delta + r2 theta) / (1 + P1 U^2)`` with
  ``r1 = [c + s Cg1/Ca1 - kappa e/(M g H)] / l``,
  ``r2 = [Cg1/Ca1 - kappa w/(M g H)] / l`` and, eq (8),
  ``P1 = [m_f/Ca1 - m_r/Ca2 + kappa (M H + sg)/(M g H)] / l``;
  roll, eq (6) ``phi = (phi1 delta + phi2 theta)/(1 + P1 U^2)`` and sideslip, eq (7)
  ``beta = (beta1 delta + beta2 theta)/(1 + P1 U^2)`` (see :func:`fixed_control_terms`);
* free control, eq (15): ``1/R = (r3 tau + r4 theta) / (1 + P2 U^2)`` with, for
  ``D = M g H s + e`` and ``Q = m1 c1 + s iyy1/Rf + t m_f + e (M H + sg)/(M g H)``,
  ``r3 = r1 M g H / (e D)``, ``r4 = r2 - r1 (M g H + hb Z1 + m1 g j)/D`` and, eq (19),
  ``P2 = P1 + r3 Q``; roll, sideslip and steer likewise (:func:`free_control_terms`).

P1 < 0 is oversteer (eq (9c)); the critical speeds are ``U_c = sqrt(-1/P1)`` (eq (10)) and
``U_c' = sqrt(-1/P2)`` (eq (20)).  :func:`steady_state` solves the steady equations
numerically from the model matrices instead; the tests check one against the other.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..core.linalg import solve_small
from .equations import INPUTS, _checked, _checked_speeds, eom_kernel
from .params import Params

__all__ = [
    "INPUT_UNITS",
    "OUTPUTS",
    "OUTPUT_UNITS",
    "CurvatureCoefficients",
    "curvature_coefficients",
    "fixed_control_terms",
    "free_control_terms",
    "response_sweep",
    "roll_ratio_zero_speed",
    "sideslip_zero_speed",
    "steady_state",
]


#: Outputs of :func:`steady_state` per control, with units per unit input.
OUTPUTS = {
    "fixed": ("curvature", "roll", "sideslip"),
    "free": ("curvature", "roll", "sideslip", "steer"),
}


OUTPUT_UNITS = {"curvature": "1/m", "roll": "rad", "sideslip": "rad", "steer": "rad"}


INPUT_UNITS = {"delta": "rad", "theta": "rad", "tau": "N m"}


class CurvatureCoefficients(NamedTuple):
    """Curvature-gain coefficients of eqs (5) and (15) (see the module docstring)."""

    r1: jax.Array  #: 1/m per rad of steer (fixed control)
    r2: jax.Array  #: 1/m per rad of twist (fixed control)
    P1: jax.Array  #: s^2/m^2; < 0 is oversteer, eq (8)
    r3: jax.Array  #: 1/m per N m of steering torque (free control)
    r4: jax.Array  #: 1/m per rad of twist (free control)
    P2: jax.Array  #: s^2/m^2, eq (19)


class _Aux(NamedTuple):
    l: jax.Array
    MgH: jax.Array
    MHsg: jax.Array
    m_f: jax.Array
    m_r: jax.Array
    e: jax.Array
    w: jax.Array
    D: jax.Array
    Q: jax.Array


def _aux(p: Params) -> _Aux:
    s = jnp.sin(p.eps)
    M = p.m1 + p.m2
    l = p.a + p.b
    MgH = M * p.g * p.H
    sg = p.iyy1 / p.Rf + (p.iyy2 + p.xi * p.iyy3) / p.Rr
    MHsg = M * p.H + sg
    m_f = (M * p.b + p.m1 * p.k) / l
    m_r = (M * p.a - p.m1 * p.k) / l
    e = p.t * p.Z1 - p.m1 * p.g * p.c1
    w = p.m1 * p.g * p.j + p.hb * p.Z1
    D = MgH * s + e
    Q = p.m1 * p.c1 + s * p.iyy1 / p.Rf + p.t * m_f + e * MHsg / MgH
    return _Aux(l, MgH, MHsg, m_f, m_r, e, w, D, Q)


def curvature_coefficients_kernel(p: Params) -> CurvatureCoefficients:
    """r1, r2, P1, r3, r4, P2 for one design (pure jnp, vmap-able)."""
    s, c = jnp.sin(p.eps), jnp.cos(p.eps)
    x = _aux(p)
    kappa = p.Cg2 / p.Ca2 - p.Cg1 / p.Ca1
    r1 = (c + s * p.Cg1 / p.Ca1 - kappa * x.e / x.MgH) / x.l
    r2 = (p.Cg1 / p.Ca1 - kappa * x.w / x.MgH) / x.l
    P1 = (x.m_f / p.Ca1 - x.m_r / p.Ca2 + kappa * x.MHsg / x.MgH) / x.l
    r3 = r1 * x.MgH / (x.e * x.D)
    r4 = r2 - r1 * (x.MgH + x.w) / x.D
    P2 = P1 + r3 * x.Q
    return CurvatureCoefficients(r1, r2, P1, r3, r4, P2)


def fixed_terms_kernel(p: Params, U):
    cc = curvature_coefficients_kernel(p)
    x = _aux(p)
    den = 1.0 + cc.P1 * U**2
    phi1 = (x.MHsg * U**2 * cc.r1 + x.e * den) / x.MgH
    phi2 = (x.MHsg * U**2 * cc.r2 + x.w * den) / x.MgH
    lat = p.b - x.m_r * U**2 / p.Ca2
    beta1 = lat * cc.r1 + p.Cg2 / p.Ca2 * phi1
    beta2 = lat * cc.r2 + p.Cg2 / p.Ca2 * phi2
    return {"r1": cc.r1, "r2": cc.r2, "phi1": phi1, "phi2": phi2, "beta1": beta1, "beta2": beta2,
            "denominator": den}  # fmt: skip


def free_terms_kernel(p: Params, U):
    cc = curvature_coefficients_kernel(p)
    x = _aux(p)
    den = 1.0 + cc.P2 * U**2
    delta3 = cc.r3 / cc.r1 * (1.0 + cc.P1 * U**2)
    delta4 = -x.MgH / (x.e * x.D) * x.Q * U**2 * cc.r4 - (x.MgH + x.w) * den / x.D
    phi3 = (x.MHsg * U**2 * cc.r3 + x.e * delta3) / x.MgH
    phi4 = (x.MHsg * U**2 * cc.r4 + x.e * delta4 + x.w * den) / x.MgH
    lat = p.b - x.m_r * U**2 / p.Ca2
    beta3 = lat * cc.r3 + p.Cg2 / p.Ca2 * phi3
    beta4 = lat * cc.r4 + p.Cg2 / p.Ca2 * phi4
    return {"r3": cc.r3, "r4": cc.r4, "phi3": phi3, "phi4": phi4, "beta3": beta3, "beta4": beta4,
            "delta3": delta3, "delta4": delta4, "denominator": den}  # fmt: skip


def steady_state_kernel(p: Params, U, control: str):
    """Gains per unit input from the model matrices: ``{input: {output: gain}}``."""
    e = eom_kernel(p, U, control)
    # Unknowns: v, r (velocity columns 0, 1 of C) and the angles (phi[, delta]).
    lhs = jnp.concatenate([e.C[:, :2], e.K], axis=1)
    sol = solve_small(lhs, e.F)  # rows: v, r, phi[, delta]; columns: inputs (LAPACK-free)
    out = {}
    for i, name in enumerate(INPUTS[control]):
        g = {"curvature": sol[1, i] / U, "roll": sol[2, i], "sideslip": sol[0, i] / U}
        if control == "free":
            g["steer"] = sol[3, i]
        out[name] = g
    return out


def _positive_root(a, b):
    """Positive U with ``a + b U^2 = 0``, NaN if there is none."""
    U2 = -a / jnp.where(b == 0, jnp.nan, b)
    return jnp.where(U2 > 0, jnp.sqrt(jnp.where(U2 > 0, U2, 1.0)), jnp.nan)


def roll_ratio_zero_speed_kernel(p: Params):
    """Speed where the fixed-control roll response to theta vanishes: phi2(U) = 0."""
    cc = curvature_coefficients_kernel(p)
    x = _aux(p)
    # phi2 * MgH = w + (MHsg r2 + w P1) U^2
    return _positive_root(x.w, x.MHsg * cc.r2 + x.w * cc.P1)


def sideslip_zero_speed_kernel(p: Params):
    """Speed where the fixed-control sideslip response to delta vanishes: beta1(U) = 0.

    There the lateral-response ratio (theta over delta) is extreme (Fig. 7).  With
    ``phi1 MgH = e + (MHsg r1 + e P1) U^2`` and ``beta1 = (b - m_r U^2/Ca2) r1 + (Cg2/Ca2) phi1``,
    beta1 is linear in U^2.
    """
    cc = curvature_coefficients_kernel(p)
    x = _aux(p)
    k2 = p.Cg2 / p.Ca2
    A0 = p.b * cc.r1 + k2 * x.e / x.MgH
    A1 = -x.m_r / p.Ca2 * cc.r1 + k2 * (x.MHsg * cc.r1 + x.e * cc.P1) / x.MgH
    return _positive_root(A0, A1)


_curv_jit = jax.jit(curvature_coefficients_kernel)


_fixed_terms_jit = jax.jit(fixed_terms_kernel)


_free_terms_jit = jax.jit(free_terms_kernel)


_steady_jit = jax.jit(steady_state_kernel, static_argnames="control")


def _sweep(p, speeds, control):
    return jax.vmap(lambda U: steady_state_kernel(p, U, control))(speeds)


_sweep_jit = jax.jit(_sweep, static_argnames="control")


_roll_zero_jit = jax.jit(roll_ratio_zero_speed_kernel)


_sideslip_zero_jit = jax.jit(sideslip_zero_speed_kernel)


def roll_ratio_zero_speed(p: Params) -> float:
    """Speed (m/s) where the fixed-control roll response to theta, and so the roll-response
    ratio of Fig. 6, is zero (the paper: about 7.5 m/s for Table 1); NaN if none.

    Parameters
    ----------
    p : Params
        One design.
    """
    p, _, _ = _checked(p, 1.0, "fixed")
    return float(_roll_zero_jit(p))


def sideslip_zero_speed(p: Params) -> float:
    """Speed (m/s) where the fixed-control sideslip response to steer is zero, so that the
    lateral-response ratio of Fig. 7 is extreme (the paper: about 16 m/s); NaN if none.

    Parameters
    ----------
    p : Params
        One design.
    """
    p, _, _ = _checked(p, 1.0, "fixed")
    return float(_sideslip_zero_jit(p))


def response_sweep(p: Params, speeds, control: str) -> dict:
    """:func:`steady_state` over many speeds at once (vmapped): ``{input: {output: (n,) array}}``.

    Parameters
    ----------
    p : Params
        One design.
    speeds : array
        Forward speeds, m/s (> 0).
    control : {"fixed", "free"}
        Steering control.
    """
    p, speeds, control = _checked_speeds(p, speeds, control)
    return _sweep_jit(p, speeds, control=control)


def curvature_coefficients(p: Params) -> CurvatureCoefficients:
    """r1, r2, P1 (eqs (5), (8)) and r3, r4, P2 (eqs (15), (19)) of one design.

    Parameters
    ----------
    p : Params
        One design.
    """
    p, _, _ = _checked(p, 1.0, "free")
    return _curv_jit(p)


def fixed_control_terms(p: Params, U) -> dict:
    """Closed-form numerators of eqs (5)-(7) at speed ``U``; every response is over ``denominator``.

    Keys: ``r1, r2`` (curvature, 1/m per rad), ``phi1, phi2`` (roll, rad per rad),
    ``beta1, beta2`` (sideslip, rad per rad) and ``denominator = 1 + P1 U^2``; the 1-terms
    multiply delta and the 2-terms theta.

    Parameters
    ----------
    p : Params
        One design.
    U : float
        Forward speed, m/s.
    """
    p, U, _ = _checked(p, U, "fixed")
    return _fixed_terms_jit(p, U)


def free_control_terms(p: Params, U) -> dict:
    """Closed-form numerators of eqs (15)-(18) at speed ``U``; responses are over ``denominator``.

    Keys: ``r3, r4`` (curvature), ``phi3, phi4`` (roll), ``beta3, beta4`` (sideslip),
    ``delta3, delta4`` (steer) and ``denominator = 1 + P2 U^2``; the 3-terms multiply tau
    (per N m) and the 4-terms theta (per rad).

    Parameters
    ----------
    p : Params
        One design.
    U : float
        Forward speed, m/s.
    """
    p, U, _ = _checked(p, U, "free")
    return _free_terms_jit(p, U)


def steady_state(p: Params, U, control: str) -> dict:
    """Steady-turning gains per unit input, solved from eqs (1)-(4) with the rates set to zero.

    Parameters
    ----------
    p : Params
        One design (use ``jax.vmap`` over :func:`steady_state_kernel` for batches).
    U : float
        Forward speed, m/s (> 0).
    control : {"fixed", "free"}
        Fixed control: inputs "delta" and "theta" (per rad), outputs "curvature" (1/m),
        "roll" and "sideslip" (beta = v/U, rad).  Free control: inputs "tau" (per N m) and
        "theta", outputs also "steer" (rad).

    Returns
    -------
    dict
        ``gains[input][output]``, e.g. ``steady_state(p, 10.0, "fixed")["delta"]["curvature"]``.
        Positive curvature is a right turn.  The gains are infinite at the critical speed.
    """
    p, U, control = _checked(p, U, control)
    return _steady_jit(p, U, control=control)
