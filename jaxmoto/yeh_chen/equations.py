r"""Linear equations of motion of Yeh & Chen (1990), eqs (1)-(4).

Conventions (the paper's): axes OXYZ fixed in the rear frame, X forward, Y right, Z down; O on
the ground below the rear-frame mass centre.  v is the lateral velocity of O, r the yaw rate,
phi the roll angle (positive leaning right), delta the steer angle about the steering axis
and theta the twist (camber) of the front frame relative to the rear frame about a
horizontal axis at height hb; delta, theta and the steering torque tau are positive
clockwise (delta > 0 turns the front wheel to the right, theta > 0 leans the front frame to
the right).  Forward speed U is constant and theta is a prescribed constant.

Second-order form.  With generalised velocities ``w = (v, r, dphi/dt, ddelta/dt)`` and angles
``q = (phi, delta)``, the four equations (lateral, yaw, roll, steer) read

.. math::  \mathbf{M}\,\dot w + \mathbf{C}(U)\,w + \mathbf{K}\,q = \mathbf{F}\,(\tau, \theta)^T

with (S1 = iyy1 U/Rf and S2 = (iyy2 + xi iyy3) U/Rr the spin angular momenta, s = sin eps,
c = cos eps, M = m1 + m2, Y1 and Y2 the tyre side forces)

* lateral, eq (1): ``M (v' + U r) + m1 k r' + M H phi'' + m1 c1 delta'' - Y1 - Y2 = 0``
* roll, eq (2):  ``Ixx phi'' + M H (v' + U r) + Cxz r' + (Izz1 s + m1 c1 h1) delta''
  + (S1 + S2) r + S1 c delta' - M g H phi + (t Z1 - m1 g c1) delta + (m1 g j + hb Z1) theta = 0``
* yaw, eq (3):   ``Izz r' + m1 k (v' + U r) + Cxz phi'' + (Izz1 c + m1 k c1) delta''
  - (S1 + S2) phi' - S1 s delta' - a Y1 + b Y2 = 0``
* steer, eq (4): ``(Izz1 + m1 c1^2) delta'' + m1 c1 (v' + U r) + (Izz1 c + m1 k c1) r'
  + (Izz1 s + m1 c1 h1) phi'' + S1 s r - S1 c phi' + B delta' + t Y1
  + (t Z1 - m1 g c1)(s delta + phi + theta) - tau = 0``

where ``Ixx = Ix + Ixx1 c^2 + Izz1 s^2 + m1 h1^2 + m2 h2^2``,
``Izz = Iz + Ixx1 s^2 + Izz1 c^2 + m1 k^2``,
``Cxz = Ixz - Ixx1 s c + Izz1 s c + m1 k h1`` and the linear tyre forces (no relaxation) are

``Y1 = Ca1 (c delta - (v + a r - t delta')/U) + Cg1 (phi + theta + s delta)``,
``Y2 = -Ca2 (v - b r)/U + Cg2 phi``.

The front contact moves sideways by ``-t delta`` (its lateral velocity picks up
``-t delta'``) and by ``-hb theta``; the front mass centre by ``c1 delta - j theta``.  The
paper's H, j, Z1 and c1 are used as printed where the paper uses them (see
:func:`jaxmoto.yeh_chen.consistent`).  Fixed control is the lateral, yaw and roll equations with delta
a constant input; free control adds the steer equation.

The independent check of every coefficient is ``tests/test_symbolic_derivation.py`` (Kane's
method from the geometric description, sympy.physics.mechanics).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._checks import as_float64, check_choice, is_traced, require_one_design
from ..core.linalg import det_small, solve_small
from ..core.validity import Validity
from .params import Params, as_float64_params, describe_invalid, parameter_validity

__all__ = [
    "CONTROLS",
    "INPUTS",
    "STATES",
    "EquationsOfMotion",
    "SpeedTerms",
    "check_valid",
    "descriptor_kernel",
    "equations_of_motion",
    "input_matrix",
    "state_matrix",
    "state_space",
    "validity",
]


CONTROLS = ("fixed", "free")


#: State vector ordering of :func:`state_matrix` per control (fixed is a prefix of free).
STATES = {
    "fixed": ("v", "r", "phi", "phi_dot"),
    "free": ("v", "r", "phi", "phi_dot", "delta", "delta_dot"),
}


#: Input vector ordering of :func:`input_matrix` per control.
INPUTS = {"fixed": ("delta", "theta"), "free": ("tau", "theta")}


class EquationsOfMotion(NamedTuple):
    """``M w' + C w + K q = F u``: the second-order form of eqs (1)-(4) for one control.

    Rows are equations ("lateral", "yaw", "roll"[, "steer"]); ``w`` = (v, r, phi')[, delta'],
    ``q`` = (phi,)[, delta], ``u`` = :data:`INPUTS` [control].  Units: SI, angles in rad.
    """

    M: jax.Array  #: (n, n) mass matrix
    C: jax.Array  #: (n, n) velocity (damping, gyroscopic, centripetal) matrix
    K: jax.Array  #: (n, nq) stiffness matrix on the angles q
    F: jax.Array  #: (n, 2) input matrix


class SpeedTerms(NamedTuple):
    """Eqs (1)-(4) split by their dependence on speed: ``C(U) = Cm1/U + C0 + C1 U``.

    The tyre forces give the ``1/U`` terms, the steering damper the constant one, the
    centripetal and gyroscopic terms the ``U`` terms; M, K and F do not depend on U.
    """

    M: jax.Array
    Cm1: jax.Array
    C0: jax.Array
    C1: jax.Array
    K: jax.Array
    F: jax.Array


def _matrix(rows, xp):
    """Build a matrix from nested rows of scalars or of (N,) arrays; a batch axis goes first."""
    m = xp.array(rows)
    return xp.moveaxis(m, -1, 0) if m.ndim > 2 else m


def free_speed_terms(p: Params, xp=jnp) -> SpeedTerms:
    """Free-control coefficients of one design, split by speed dependence (pure jnp, vmap-able).

    ``xp=numpy`` evaluates the same formulas in NumPy on (N,)-array leaves, giving (N, ...)
    stacks: the benchmark's NumPy baseline assembles its matrices this way.
    """
    s, c = xp.sin(p.eps), xp.cos(p.eps)
    M = p.m1 + p.m2
    MH = M * p.H
    sg1 = p.iyy1 / p.Rf  # spin angular momentum per unit speed: S1 = sg1 U
    sg2 = (p.iyy2 + p.xi * p.iyy3) / p.Rr  # S2 = sg2 U (rear wheel and flywheel)
    Ixx = p.Ix + p.Ixx1 * c**2 + p.Izz1 * s**2 + p.m1 * p.h1**2 + p.m2 * p.h2**2
    Izz = p.Iz + p.Ixx1 * s**2 + p.Izz1 * c**2 + p.m1 * p.k**2
    Cxz = p.Ixz - p.Ixx1 * s * c + p.Izz1 * s * c + p.m1 * p.k * p.h1
    Mrd = p.Izz1 * s + p.m1 * p.c1 * p.h1  # roll-steer
    Myd = p.Izz1 * c + p.m1 * p.k * p.c1  # yaw-steer
    Ca1, Ca2, Cg1, Cg2 = p.Ca1, p.Ca2, p.Cg1, p.Cg2
    a, b, t = p.a, p.b, p.t
    gz = p.t * p.Z1 - p.m1 * p.g * p.c1  # normal-load and gravity moment about the steer axis
    Kd = Ca1 * c + Cg1 * s  # side force per unit steer angle at the front contact
    z = 0.0 * M  # a zero of the right dtype under vmap

    mass = _matrix(
        [
            [M, p.m1 * p.k, MH, p.m1 * p.c1],
            [p.m1 * p.k, Izz, Cxz, Myd],
            [MH, Cxz, Ixx, Mrd],
            [p.m1 * p.c1, Myd, Mrd, p.Izz1 + p.m1 * p.c1**2],
        ],
        xp,
    )
    # Tyre side forces through the contact velocities (v + a r - t delta')/U and (v - b r)/U.
    tyre = _matrix(
        [
            [Ca1 + Ca2, a * Ca1 - b * Ca2, z, -t * Ca1],
            [a * Ca1 - b * Ca2, a**2 * Ca1 + b**2 * Ca2, z, -a * t * Ca1],
            [z, z, z, z],
            [-t * Ca1, -a * t * Ca1, z, t**2 * Ca1],
        ],
        xp,
    )
    damper = _matrix([[z, z, z, z], [z, z, z, z], [z, z, z, z], [z, z, z, p.B + z]], xp)
    # Centripetal (U r) and gyroscopic terms.
    per_speed = _matrix(
        [
            [z, M, z, z],
            [z, p.m1 * p.k, -(sg1 + sg2), -sg1 * s],
            [z, MH + sg1 + sg2, z, sg1 * c],
            [z, p.m1 * p.c1 + sg1 * s, -sg1 * c, z],
        ],
        xp,
    )
    stiff = _matrix(
        [
            [-(Cg1 + Cg2), -Kd],
            [-(a * Cg1 - b * Cg2), -a * Kd],
            [-M * p.g * p.H, gz],
            [t * Cg1 + gz, t * Kd + gz * s],
        ],
        xp,
    )
    forcing = _matrix(  # columns (tau, theta)
        [
            [z, Cg1],
            [z, a * Cg1],
            [z, -(p.m1 * p.g * p.j + p.hb * p.Z1)],
            [1.0 + z, -(t * Cg1 + gz)],
        ],
        xp,
    )
    return SpeedTerms(mass, tyre, damper, per_speed, stiff, forcing)


def speed_terms_kernel(p: Params, control: str) -> SpeedTerms:
    """:class:`SpeedTerms` of one control (fixed: the first three equations, delta an input)."""
    t = free_speed_terms(p)
    if control == "free":
        return t
    F = jnp.stack([-t.K[:3, 1], t.F[:3, 1]], axis=1)
    return SpeedTerms(t.M[:3, :3], t.Cm1[:3, :3], t.C0[:3, :3], t.C1[:3, :3], t.K[:3, :1], F)


def descriptor_kernel(p: Params, control: str):
    """``(M, {-1: A_m1, 0: A_0, 1: A_1})`` of ``M x' = (A_m1 / U + A_0 + A_1 U) x`` on the states
    :data:`STATES` of ``control`` (the model protocol, :class:`jaxmoto.LinearModel`).

    The velocity rows are eqs (1)-(4) (:class:`SpeedTerms`: ``M w' = -(Cm1/U + C0 + C1 U) w - K q``),
    the angle rows ``phi' = phi_dot`` (and ``delta' = delta_dot``).
    """
    t = speed_terms_kernel(p, control)
    n, nq = t.M.shape[0], t.K.shape[1]
    wi = jnp.array([0, 1] + [3 + 2 * i for i in range(nq)])  # v, r, phi_dot[, delta_dot]
    qi = jnp.array([2 + 2 * i for i in range(nq)])  # phi[, delta]
    ns = n + nq
    zero = jnp.zeros((ns, ns), dtype=t.M.dtype)

    def velocity(C):
        return zero.at[wi[:, None], wi[None, :]].set(-C)

    M = zero.at[wi[:, None], wi[None, :]].set(t.M).at[qi, qi].set(1.0)
    A0 = velocity(t.C0).at[wi[:, None], qi[None, :]].set(-t.K).at[qi, wi[2:]].set(1.0)
    return M, {-1: velocity(t.Cm1), 0: A0, 1: velocity(t.C1)}


def _first_order(e: EquationsOfMotion):
    """State-space (A, B) from the second-order form.

    States interleave the generalised velocities and angles as in :data:`STATES`:
    (v, r, phi, phi') or (v, r, phi, phi', delta, delta').
    """
    n = e.M.shape[0]
    nq = e.K.shape[1]
    rhs = solve_small(e.M, jnp.concatenate([-e.C, -e.K, e.F], axis=1))
    Wv, Wq, Wu = rhs[:, :n], rhs[:, n : n + nq], rhs[:, n + nq :]
    # velocity rows: w index -> state index; angle i sits just before its rate.
    w_state = [0, 1] + [3 + 2 * i for i in range(nq)]  # v, r, phi', delta'
    q_state = [2 + 2 * i for i in range(nq)]  # phi, delta
    ns = 2 + 2 * nq
    A = jnp.zeros((ns, ns), dtype=rhs.dtype)
    B = jnp.zeros((ns, Wu.shape[1]), dtype=rhs.dtype)
    wi = jnp.array(w_state)
    qi = jnp.array(q_state)
    A = A.at[wi[:, None], wi[None, :]].set(Wv)
    A = A.at[wi[:, None], qi[None, :]].set(Wq)
    A = A.at[qi, wi[2:]].set(1.0)  # d(angle)/dt = its rate
    B = B.at[wi, :].set(Wu)
    return A, B


def eom_kernel(p: Params, U, control: str) -> EquationsOfMotion:
    """Unchecked second-order coefficients (for use inside jit/vmap): C = Cm1/U + C0 + C1 U."""
    t = speed_terms_kernel(p, control)
    return EquationsOfMotion(t.M, t.Cm1 / U + t.C0 + t.C1 * U, t.K, t.F)


def state_space_kernel(p: Params, U, control: str):
    """Unchecked (A, B) for one design and speed (for use inside jit/vmap)."""
    return _first_order(eom_kernel(p, U, control))


def mass_matrix_kernel(p: Params):
    """The free-control mass matrix of eqs (1)-(4) (speed independent)."""
    return free_speed_terms(p).M


def validity_kernel(p: Params, U=None):
    """Point :class:`Validity` code (int8) for a design and, optionally, a speed; vmap-able."""
    code = parameter_validity(p)
    # Sylvester's criterion on the 4x4 mass matrix: the leading minors must be positive,
    # otherwise eqs (1)-(4) cannot be solved for the accelerations.
    Mm = mass_matrix_kernel(p)
    minors_ok = jnp.ones(code.shape, bool)
    for k in range(1, 5):
        minors_ok = minors_ok & (det_small(Mm[..., :k, :k]) > 0)
    code = jnp.where((code == 0) & ~minors_ok, jnp.int8(Validity.INERTIA_NOT_POSITIVE_DEFINITE), code)
    return code if U is None else _speed_codes(code, U)


def _speed_codes(code, U):
    """Add the speed's reason codes (non-finite, U <= 0) to valid entries of ``code``."""
    code = jnp.broadcast_to(code, jnp.broadcast_shapes(code.shape, jnp.shape(U)))
    code = jnp.where((code == 0) & ~jnp.isfinite(U), jnp.int8(Validity.NONFINITE), code)
    return jnp.where((code == 0) & ~(jnp.asarray(U) > 0), jnp.int8(Validity.NONPOSITIVE_SPEED), code)


_validity_batch = jax.jit(jax.vmap(validity_kernel))


def validity(p: Params, U=None):
    """:class:`jaxmoto.Validity` code of each design (and speed): 0 valid, else the reason.

    Parameters
    ----------
    p : Params
        Design(s); leaves may be arrays (broadcast together).
    U : float or array, optional
        Forward speed(s) in m/s; ``U <= 0`` gives ``NONPOSITIVE_SPEED``.

    Returns
    -------
    int8 array of codes, broadcast over the parameter leaves (and ``U``).  Works under
    jit/vmap; use :func:`check_valid` to raise instead.
    """
    p = as_float64_params(p)
    U = None if U is None else as_float64(U, "U")
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in p.to_dict().values()))
    flat = jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, shape).reshape(-1), p)
    codes = _validity_batch(flat).reshape(shape)
    return codes if U is None else _speed_codes(codes, U)


def check_valid(p: Params, U=None) -> None:
    """Raise ``ValueError`` naming the offending value if ``p`` (or ``U``) is non-physical.

    Does nothing for traced values (inside jit/vmap); use :func:`validity` there.

    Parameters
    ----------
    p : Params
        Design(s) to check.
    U : float or array, optional
        Forward speed(s), m/s.
    """
    p = as_float64_params(p)
    if any(is_traced(v) for v in p.to_dict().values()) or is_traced(U):
        return
    codes = validity(p, U)
    if bool(jnp.any(codes != 0)):
        first = int(jnp.min(jnp.where(codes != 0, codes, 127)))
        raise ValueError(f"non-physical input: {describe_invalid(p, first, U)}")


def _checked(p, U, control):
    """Input checks of the single-point API: control name, float64, one design, physical values."""
    control = check_choice(control, "control", CONTROLS)
    p = as_float64_params(p)
    U = as_float64(U, "U")
    leaves = p.to_dict()
    if not any(is_traced(x) for x in leaves.values()):
        require_one_design(leaves)
    check_valid(p, U)
    return p, U, control


def _checked_speeds(p, speeds, control):
    """Like :func:`_checked` for a 1-D array of speeds (the sweeps)."""
    speeds = as_float64(speeds, "speeds")
    if speeds.ndim != 1:
        raise ValueError(f"speeds must be 1-D, got shape {speeds.shape}")
    p, _, control = _checked(p, jnp.min(speeds), control)
    return p, speeds, control


_eom_jit = jax.jit(eom_kernel, static_argnames="control")


_state_space_jit = jax.jit(state_space_kernel, static_argnames="control")


def equations_of_motion(p: Params, U, control: str) -> EquationsOfMotion:
    """Second-order coefficient matrices ``M, C, K, F`` of eqs (1)-(4).

    Parameters
    ----------
    p : Params
        One design (scalar leaves); use ``jax.vmap`` for batches.
    U : float
        Forward speed, m/s (> 0).
    control : {"fixed", "free"}
        Fixed control: eqs (1)-(3), inputs (delta, theta).  Free control: eqs (1)-(4),
        inputs (tau, theta).

    Returns
    -------
    EquationsOfMotion
        Rows: lateral (N), yaw (N m), roll (N m)[, steer (N m)].  See the module docstring
        for every coefficient.
    """
    p, U, control = _checked(p, U, control)
    return _eom_jit(p, U, control=control)


def state_space(p: Params, U, control: str):
    """``(A, B)`` with ``x' = A x + B u``; states :data:`STATES`, inputs :data:`INPUTS`.

    Parameters
    ----------
    p : Params
        One design (scalar leaves); use ``jax.vmap`` for batches.
    U : float
        Forward speed, m/s (> 0).
    control : {"fixed", "free"}
        Steering control (see :func:`equations_of_motion`).
    """
    p, U, control = _checked(p, U, control)
    return _state_space_jit(p, U, control=control)


def state_matrix(p: Params, U, control: str):
    """State matrix A of eqs (1)-(4): (4, 4) for fixed control, (6, 6) for free control.

    States (SI units, angles in rad): fixed ``(v, r, phi, phi')``; free
    ``(v, r, phi, phi', delta, delta')`` -- see :data:`STATES`.  Pure jnp: jit- and
    vmap-able over ``p`` and ``U``.

    Parameters
    ----------
    p : Params
        One design (scalar leaves); use ``jax.vmap`` for batches.
    U : float
        Forward speed, m/s (> 0).
    control : {"fixed", "free"}
        Steering control.
    """
    return state_space(p, U, control)[0]


def input_matrix(p: Params, U, control: str):
    """Input matrix B of eqs (1)-(4): columns ``(delta, theta)`` (fixed) or ``(tau, theta)`` (free).

    Parameters
    ----------
    p : Params
        One design (scalar leaves).
    U : float
        Forward speed, m/s (> 0).
    control : {"fixed", "free"}
        Steering control.
    """
    return state_space(p, U, control)[1]
