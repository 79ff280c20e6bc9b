r"""The linearised Whipple bicycle benchmark of Meijaard, Papadopoulos, Ruina & Schwab (2007).

J. P. Meijaard, J. M. Papadopoulos, A. Ruina and A. L. Schwab, "Linearized dynamics equations
for the balance and steer of a bicycle: a benchmark and review", Proc. R. Soc. A 463 (2007)
1955-1982.  jaxmoto's survey engine uses this model as an outside check of the engine: its
coefficients, eigenvalues and critical speeds are published to 14 digits.

Conventions (the paper's, section 2 and Fig. 1): axes fixed at the rear-wheel contact P in
the upright reference configuration, x forward, y to the right, z down (so heights are
negative z).  Four rigid bodies: rear wheel R, rear body B (frame and rider), front frame H
(fork and handlebar) and front wheel F; the wheels are axisymmetric (``IRzz = IRxx``,
``IFzz = IFxx``) and the bodies symmetric about the x-z plane.  The degrees of freedom of the
linearised model are ``q = (phi, delta)``: the lean angle phi of the rear frame (positive
leaning right) and the steer angle delta (positive turning right, about the steer axis, which
is tilted back from the vertical by lam).  ``f = (T_phi, T_delta)`` are the action-reaction
lean and steer torques (N m).  Forward speed v (m/s) is constant.

Equations of motion (eq. (A 1) and section 4):

.. math::  \mathbf{M}\,\ddot q + v\,\mathbf{C}_1\,\dot q + (g\,\mathbf{K}_0 + v^2 \mathbf{K}_2)\,q = f

with ``M``, ``C1``, ``K0``, ``K2`` computed from the parameters of Table 1 by the formulas
of Appendix A, eqs (A 1)-(A 23), written out in :func:`canonical_matrices_kernel`:
total mass and mass centre of the whole bicycle (T), the front assembly A = H + F, the
perpendicular distance uA of the front assembly's mass centre ahead of the steer axis, the
front assembly's inertias about the steer axis, the trail ratio ``mu = c cos(lam)/w`` and the
gyrostatic coefficients ``S_R = IRyy/rR``, ``S_F = IFyy/rF``, ``S_T = S_R + S_F`` and
``S_A = mA uA + mu mT xT``.

First-order form: states ``x = (phi, delta, phi_dot, delta_dot)`` (rad, rad, rad/s, rad/s),
inputs ``u = (T_phi, T_delta)`` (N m), ``x' = A x + B u`` with

``A = [[0, I], [-M^-1 (g K0 + v^2 K2), -v M^-1 C1]]``, ``B = [[0], [M^-1]]``.

Unlike the Yeh & Chen model there are no tyres, so v = 0 is a valid speed (Table 2 lists its
eigenvalues); negative speeds are refused as ``NONPOSITIVE_SPEED`` to keep the engine's
"forward speed" convention.  Stability classes, tolerances and boundary refinement are those
of :mod:`jaxmoto.stability`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._checks import as_float64, check_names, is_traced, require_one_design
from .hurwitz import poly_det
from .model import solve_small
from .params import RULES, ParamInfo, Validity, table_validity, violates
from .stability import (
    GRID_STEP,
    Boundary,
    StabilityClass,
    boundaries_from_poly,
    boundaries_to_list,
    class_from_counts,
    counts_from_eigenvalues,
    intervals_between,
    sorted_eigenvalues,
    speed_grid,
)

__all__ = [
    "INPUTS",
    "PARAMETERS",
    "PARAMETER_NAMES",
    "SPEED_RANGE",
    "STATES",
    "CanonicalMatrices",
    "WhippleParams",
    "canonical_matrices",
    "classify",
    "critical_speeds",
    "eigenvalues",
    "meijaard_2007",
    "stability_boundaries",
    "stable_intervals",
    "state_matrix",
]

#: State vector ordering of :func:`state_matrix` and :func:`state_space_kernel`.
STATES = ("phi", "delta", "phi_dot", "delta_dot")
#: Input vector ordering of the B matrix of :func:`state_space_kernel`.
INPUTS = ("T_phi", "T_delta")
#: Default speed range (m/s) for critical speeds, boundaries and intervals (the paper's Fig. 3
#: spans 0-10 m/s; the low end is kept off zero like :data:`jaxmoto.stability.SPEED_RANGE`).
SPEED_RANGE = (0.5, 10.0)

_C = Validity
_POS, _ANY, _TILT = "positive", "any", "rake"
_LENGTH, _MASS, _INERTIA = _C.NONPOSITIVE_LENGTH, _C.NONPOSITIVE_MASS, _C.NONPOSITIVE_INERTIA
_RAKE, _GRAVITY = _C.RAKE_OUT_OF_RANGE, _C.NONPOSITIVE_GRAVITY
# Coordinates: x forward, z down, from the rear contact P (module docstring); inertias in the
# x-y-z directions about each body's mass centre (xz: the product of inertia).
# fmt: off
PARAMETERS: tuple[ParamInfo, ...] = (
    ParamInfo("w",    "m",      "wheel base",                                    _POS,  _LENGTH,  r"w"),
    ParamInfo("c",    "m",      "trail",                                         _ANY,  _C.VALID, r"c"),
    ParamInfo("lam",  "rad",    "steer axis tilt (pi/2 - head angle)",           _TILT, _RAKE,    r"\lambda"),
    ParamInfo("g",    "m/s^2",  "gravitational acceleration",                    _POS,  _GRAVITY, r"g"),
    ParamInfo("rR",   "m",      "rear wheel radius",                             _POS,  _LENGTH,  r"r_R"),
    ParamInfo("mR",   "kg",     "rear wheel mass",                               _POS,  _MASS,    r"m_R"),
    ParamInfo("IRxx", "kg m^2", "rear wheel inertia about a diameter (= IRzz)",  _POS,  _INERTIA, r"I_{Rxx}"),
    ParamInfo("IRyy", "kg m^2", "rear wheel inertia about its axle (spin)",      _POS,  _INERTIA, r"I_{Ryy}"),
    ParamInfo("xB",   "m",      "rear body (frame and rider) mass centre, x",    _ANY,  _C.VALID, r"x_B"),
    ParamInfo("zB",   "m",      "rear body mass centre, z (< 0 is above P)",     _ANY,  _C.VALID, r"z_B"),
    ParamInfo("mB",   "kg",     "rear body (frame and rider) mass",              _POS,  _MASS,    r"m_B"),
    ParamInfo("IBxx", "kg m^2", "rear body inertia about its mass centre, xx",   _POS,  _INERTIA, r"I_{Bxx}"),
    ParamInfo("IByy", "kg m^2", "rear body inertia about its mass centre, yy",   _POS,  _INERTIA, r"I_{Byy}"),
    ParamInfo("IBzz", "kg m^2", "rear body inertia about its mass centre, zz",   _POS,  _INERTIA, r"I_{Bzz}"),
    ParamInfo("IBxz", "kg m^2", "rear body inertia about its mass centre, xz",   _ANY,  _C.VALID, r"I_{Bxz}"),
    ParamInfo("xH",   "m",      "front frame (fork, handlebar) mass centre, x",  _ANY,  _C.VALID, r"x_H"),
    ParamInfo("zH",   "m",      "front frame mass centre, z (< 0 is above P)",   _ANY,  _C.VALID, r"z_H"),
    ParamInfo("mH",   "kg",     "front frame (fork and handlebar) mass",         _POS,  _MASS,    r"m_H"),
    ParamInfo("IHxx", "kg m^2", "front frame inertia about its mass centre, xx", _POS,  _INERTIA, r"I_{Hxx}"),
    ParamInfo("IHyy", "kg m^2", "front frame inertia about its mass centre, yy", _POS,  _INERTIA, r"I_{Hyy}"),
    ParamInfo("IHzz", "kg m^2", "front frame inertia about its mass centre, zz", _POS,  _INERTIA, r"I_{Hzz}"),
    ParamInfo("IHxz", "kg m^2", "front frame inertia about its mass centre, xz", _ANY,  _C.VALID, r"I_{Hxz}"),
    ParamInfo("rF",   "m",      "front wheel radius",                            _POS,  _LENGTH,  r"r_F"),
    ParamInfo("mF",   "kg",     "front wheel mass",                              _POS,  _MASS,    r"m_F"),
    ParamInfo("IFxx", "kg m^2", "front wheel inertia about a diameter (= IFzz)", _POS,  _INERTIA, r"I_{Fxx}"),
    ParamInfo("IFyy", "kg m^2", "front wheel inertia about its axle (spin)",     _POS,  _INERTIA, r"I_{Fyy}"),
)
# fmt: on

PARAMETER_NAMES: tuple[str, ...] = tuple(info.name for info in PARAMETERS)

#: The benchmark bicycle, Meijaard et al. (2007), Table 1.
MEIJAARD_2007: dict[str, float] = {
    "w": 1.02, "c": 0.08, "lam": math.pi / 10, "g": 9.81,
    "rR": 0.3, "mR": 2.0, "IRxx": 0.0603, "IRyy": 0.12,
    "xB": 0.3, "zB": -0.9, "mB": 85.0, "IBxx": 9.2, "IByy": 11.0, "IBzz": 2.8, "IBxz": 2.4,
    "xH": 0.9, "zH": -0.7, "mH": 4.0, "IHxx": 0.05892, "IHyy": 0.06, "IHzz": 0.00708,
    "IHxz": -0.00756,
    "rF": 0.35, "mF": 3.0, "IFxx": 0.1405, "IFyy": 0.28,
}  # fmt: skip

#: (body, Ixx, Izz, Ixz) of the inertia tensors that are not diagonal.  With the bodies
#: symmetric about the x-z plane the tensor is positive definite iff Ixx > 0, Iyy > 0 and
#: Ixx Izz > Ixz^2 (the diagonal entries are checked by the parameter table).
_INERTIA_TENSORS = (("rear body", "IBxx", "IBzz", "IBxz"), ("front frame", "IHxx", "IHzz", "IHxz"))


@dataclasses.dataclass(frozen=True)
class WhippleParams:
    """The 26 parameters of the Whipple bicycle (gravity included), Meijaard et al. (2007), Table 1.

    Field names are the paper's symbols (``lam`` is the steer axis tilt lambda); units and
    meanings are in :data:`PARAMETERS`.  Immutable pytree: every field is a leaf (scalar or
    array), so ``jax.vmap`` maps over batches of designs.  Build one with
    :func:`meijaard_2007`; change fields with :meth:`replace`, which rejects unknown names.
    """

    w: Any
    c: Any
    lam: Any
    g: Any
    rR: Any
    mR: Any
    IRxx: Any
    IRyy: Any
    xB: Any
    zB: Any
    mB: Any
    IBxx: Any
    IByy: Any
    IBzz: Any
    IBxz: Any
    xH: Any
    zH: Any
    mH: Any
    IHxx: Any
    IHyy: Any
    IHzz: Any
    IHxz: Any
    rF: Any
    mF: Any
    IFxx: Any
    IFyy: Any

    def replace(self, **changes) -> WhippleParams:
        """A copy with some fields changed; an unknown name is a ``TypeError`` naming it."""
        _check_names(changes, "WhippleParams.replace")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Fields as a plain ``{symbol: value}`` dict, in Table 1 order."""
        return {name: getattr(self, name) for name in PARAMETER_NAMES}


jax.tree_util.register_dataclass(WhippleParams, data_fields=list(PARAMETER_NAMES), meta_fields=[])


def _check_names(names, where: str) -> None:
    check_names(names, PARAMETER_NAMES, where, "Whipple bicycle")


def meijaard_2007(**overrides) -> WhippleParams:
    """The benchmark bicycle of Meijaard et al. (2007), Table 1.

    Source: J. P. Meijaard, J. M. Papadopoulos, A. Ruina and A. L. Schwab, "Linearized
    dynamics equations for the balance and steer of a bicycle: a benchmark and review",
    Proc. R. Soc. A 463 (2007) 1955-1982, Table 1 (lam = pi/10 exactly, g = 9.81 m/s^2).

    Parameters
    ----------
    **overrides
        Replacement values (scalars or arrays, SI units as in :data:`PARAMETERS`) for any
        field, by its symbol, e.g. ``meijaard_2007(c=np.linspace(0.0, 0.12, 7))``.  An
        unknown name is a ``TypeError`` naming it.

    Returns
    -------
    WhippleParams
    """
    _check_names(overrides, "meijaard_2007")
    return WhippleParams(**{**MEIJAARD_2007, **overrides})


def _as_float64_params(p: WhippleParams, name: str = "p") -> WhippleParams:
    """Every leaf as a float64 JAX array, refusing float32 (see :mod:`jaxmoto._checks`)."""
    if not isinstance(p, WhippleParams):
        raise TypeError(
            f"{name} must be a jaxmoto.whipple.WhippleParams (e.g. jaxmoto.whipple.meijaard_2007()), "
            f"got {type(p).__name__}"
        )
    return WhippleParams(**{k: as_float64(v, f"{name}.{k}") for k, v in p.to_dict().items()})


class CanonicalMatrices(NamedTuple):
    """``M q'' + v C1 q' + (g K0 + v^2 K2) q = f`` with ``q = (phi, delta)``, eq. (A 1).

    Rows are the lean and steer equations (N m), columns phi and delta.
    """

    M: jax.Array  #: (2, 2) mass matrix, kg m^2
    C1: jax.Array  #: (2, 2) velocity coefficients, kg m (times v)
    K0: jax.Array  #: (2, 2) gravity stiffness, kg m (times g)
    K2: jax.Array  #: (2, 2) velocity-squared stiffness, kg (times v^2)


# ---------------------------------------------------------------------------------------
# Kernels (pure jnp; one design and speed; vmapped at the boundaries below)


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
    SR = p.IRyy / p.rR
    SF = p.IFyy / p.rF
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


def poly_matrix_kernel(p: WhippleParams):
    """``E[i][j]``: entry (i, j) of ``M s^2 + v C1 s + g K0 + v^2 K2`` as ``{(a, b): coefficient of s^a v^b}``.

    Its determinant is ``det(M)`` times the characteristic polynomial of the state matrix (see
    :func:`jaxmoto.hurwitz.poly_det`; s-degree 4, v-degree 4).
    """
    m = canonical_matrices_kernel(p)
    return [
        [{(2, 0): m.M[i, j], (1, 1): m.C1[i, j], (0, 0): p.g * m.K0[i, j], (0, 2): m.K2[i, j]} for j in range(2)]
        for i in range(2)
    ]


def eigenvalues_kernel(p: WhippleParams, v):
    """Eigenvalues of the state matrix, sorted by decreasing real part (then imaginary part)."""
    return sorted_eigenvalues(state_space_kernel(p, v)[0])


def classify_kernel(p: WhippleParams, v):
    """:class:`~jaxmoto.stability.StabilityClass` code (int8) with jaxmoto.stability's tolerances."""
    return class_from_counts(*counts_from_eigenvalues(eigenvalues_kernel(p, v)))


def boundaries_kernel(p: WhippleParams, grid):
    """Stability boundaries of one design on a speed grid: ``(speed, kind, direction)`` arrays.

    See :func:`jaxmoto.stability.boundaries_from_poly`.
    """
    return boundaries_from_poly(poly_det(poly_matrix_kernel(p), 4, 4), grid)


def _parameter_validity(p: WhippleParams):
    """Validity code (int8) from the parameters alone: the table, finiteness, inertia tensors."""
    values = p.to_dict()
    not_pd = False
    for _, xx, zz, xz in _INERTIA_TENSORS:
        not_pd = not_pd | ~(jnp.asarray(values[xx] * values[zz] - values[xz] ** 2) > 0)
    return table_validity(values, PARAMETERS, [(_C.INERTIA_NOT_POSITIVE_DEFINITE, not_pd)])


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


# ---------------------------------------------------------------------------------------
# Jitted entry points, defined once.

_canonical_jit = jax.jit(canonical_matrices_kernel)
_state_space_jit = jax.jit(state_space_kernel)
_eig_jit = jax.jit(eigenvalues_kernel)
_classify_jit = jax.jit(classify_kernel)
_boundaries_jit = jax.jit(boundaries_kernel)
_validity_jit = jax.jit(validity_kernel)


# ---------------------------------------------------------------------------------------
# Checks of the public functions


def _describe_invalid(p: WhippleParams, code: int) -> str:
    """Human-readable reason for a parameter :class:`Validity` code, naming the offending values."""
    code = Validity(int(code))
    values = {k: float(v) for k, v in p.to_dict().items()}
    if code == _C.NONFINITE:
        bad = [f"{k} = {v}" for k, v in values.items() if not math.isfinite(v)]
        return f"non-finite value(s): {', '.join(bad)}"
    if code == _C.INERTIA_NOT_POSITIVE_DEFINITE:
        for body, xx, zz, xz in _INERTIA_TENSORS:
            if not values[xx] * values[zz] - values[xz] ** 2 > 0:
                return (
                    f"{body} inertia tensor not positive definite: {xx} = {values[xx]}, "
                    f"{zz} = {values[zz]}, {xz} = {values[xz]} kg m^2 (need {xx}*{zz} > {xz}^2)"
                )
        M = np.asarray(_canonical_jit(p).M)
        return f"mass matrix M not positive definite: M = {M.tolist()} kg m^2"
    offenders = []
    for info in PARAMETERS:
        if info.code != code or info.constraint == "any":
            continue
        v = values[info.name]
        if bool(violates(info.constraint, v)):
            offenders.append(f"{info.name} = {v} {info.unit} ({info.meaning}) {RULES[info.constraint]}")
    return f"{code.name.lower().replace('_', ' ')}: " + "; ".join(offenders)


def _checked(p: WhippleParams, v=None):
    """Convert to float64 and raise ``ValueError`` for a non-physical design or speed.

    Value checks are skipped for traced inputs (inside jit/vmap): there the kernels return
    NaN or meaningless numbers, and :func:`validity_kernel` gives the reason.
    """
    p = _as_float64_params(p)
    v = None if v is None else as_float64(v, "v")
    leaves = p.to_dict()
    if not any(is_traced(x) for x in leaves.values()):
        require_one_design(leaves)
        code = int(_validity_jit(p))
        if code != 0:
            raise ValueError(f"non-physical input: {_describe_invalid(p, code)}")
    if v is not None and not is_traced(v):
        if jnp.ndim(v) != 0:
            raise ValueError(f"one speed expected (a scalar; use jax.vmap for batches), got shape {v.shape}")
        if not math.isfinite(float(v)):
            raise ValueError(f"non-physical input: forward speed v = {float(v)} is not finite")
        if not float(v) >= 0:
            raise ValueError(f"non-physical input: forward speed v = {float(v)} m/s must be >= 0")
    return p, v


def _design(p, speed_range, step):
    p, _ = _checked(p)
    return p, speed_grid(speed_range, step)


# ---------------------------------------------------------------------------------------
# Public API


def canonical_matrices(p: WhippleParams) -> CanonicalMatrices:
    """``(M, C1, K0, K2)`` of ``M q'' + v C1 q' + (g K0 + v^2 K2) q = f``, Appendix A.

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units; see :data:`PARAMETERS`); use ``jax.vmap`` over
        :func:`canonical_matrices_kernel` for batches.

    Returns
    -------
    CanonicalMatrices
        Four (2, 2) float64 arrays; rows are the lean and steer equations, columns
        ``q = (phi, delta)``: M in kg m^2, C1 in kg m, K0 in kg m, K2 in kg (so that
        every term is N m).  For :func:`meijaard_2007` they are the published values of
        section 4 / eq. (A 23).
    """
    p, _ = _checked(p)
    return _canonical_jit(p)


def state_matrix(p: WhippleParams, v):
    """State matrix A (4, 4) of the linearised Whipple bicycle at forward speed v.

    States ``(phi, delta, phi_dot, delta_dot)`` (rad, rad, rad/s, rad/s; :data:`STATES`):
    lean angle (positive leaning right), steer angle (positive turning right) and their
    rates.  Pure jnp: jit- and vmap-able over ``p`` and ``v``.

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    v : float
        Forward speed, m/s (>= 0; v = 0 is valid for this model).

    Returns
    -------
    (4, 4) float64 array, 1/s and 1/s^2 entries.
    """
    p, v = _checked(p, v)
    return _state_space_jit(p, v)[0]


def eigenvalues(p: WhippleParams, v):
    """Eigenvalues (1/s, complex128) of :func:`state_matrix`, sorted by decreasing real part.

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    v : float
        Forward speed, m/s (>= 0).

    Returns
    -------
    (4,) complex128 array: for the benchmark, the weave pair, capsize and castering modes.
    """
    p, v = _checked(p, v)
    return _eig_jit(p, v)


def classify(p: WhippleParams, v) -> StabilityClass:
    """:class:`jaxmoto.StabilityClass` of one (design, speed) point.

    Same tolerance rules as :mod:`jaxmoto.stability` (a point exactly on a boundary is
    ``STABLE``).

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    v : float
        Forward speed, m/s (>= 0).
    """
    p, v = _checked(p, v)
    return StabilityClass(int(_classify_jit(p, v)))


def stability_boundaries(p: WhippleParams, speed_range=SPEED_RANGE, *, step: float = GRID_STEP) -> list[Boundary]:
    """Every stability boundary of one design within ``speed_range``.

    Bracketed on a grid where the Routh count of right-half-plane eigenvalues changes and
    refined by regula falsi on det A or the Hurwitz determinant
    (:func:`jaxmoto.stability.boundaries_from_poly`).

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    speed_range : (float, float)
        Speeds searched, m/s (default 0.5-10); ``0 < low < high``.
    step : float
        Bracketing grid spacing, m/s; crossings closer than this are not separated.

    Returns
    -------
    list of :class:`jaxmoto.Boundary`, in increasing speed.  For the benchmark: the weave
    speed (``"oscillatory"``, stabilising) and the capsize speed (``"divergence"``,
    destabilising).
    """
    p, grid = _design(p, speed_range, step)
    return boundaries_to_list(*_boundaries_jit(p, jnp.asarray(grid)))


def stable_intervals(p: WhippleParams, speed_range=SPEED_RANGE, *, step: float = GRID_STEP):
    """Speed intervals ``[(low, high), ...]`` (m/s) within ``speed_range`` where the bicycle is stable.

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    speed_range : (float, float)
        Speeds searched, m/s (default 0.5-10); an interval touching an end of the range is
        cut there.
    step : float
        Bracketing grid spacing, m/s.

    Returns
    -------
    list of (float, float).  For the benchmark: ``[(weave speed, capsize speed)]``.
    """
    p, grid = _design(p, speed_range, step)
    bounds = stability_boundaries(p, speed_range, step=step)
    return intervals_between(
        bounds, grid[0], grid[-1], lambda v: int(_classify_jit(p, jnp.float64(v))) == StabilityClass.STABLE
    )


def critical_speeds(p: WhippleParams, speed_range=SPEED_RANGE, *, step: float = GRID_STEP) -> dict[str, float]:
    """Weave and capsize speeds (m/s) of one design; NaN where none lies in ``speed_range``.

    * ``"weave"``: the lowest speed where a complex pair crosses into the left half-plane as
      speed increases (lowest stabilising ``"oscillatory"`` boundary); 4.29238253634111 m/s
      for the benchmark;
    * ``"capsize"``: the lowest speed where a real eigenvalue crosses into the right
      half-plane as speed increases (lowest destabilising ``"divergence"`` boundary);
      6.02426201538837 m/s for the benchmark.

    Both are refined by regula falsi (:func:`jaxmoto.stability.boundaries_from_poly`) to well
    below 1e-8 m/s.

    Parameters
    ----------
    p : WhippleParams
        One design (scalar leaves, SI units).
    speed_range : (float, float)
        Speeds searched, m/s (default 0.5-10).
    step : float
        Bracketing grid spacing, m/s.

    Returns
    -------
    dict with float values for keys ``"weave"`` and ``"capsize"``.
    """
    bounds = stability_boundaries(p, speed_range, step=step)
    weave = [b.speed for b in bounds if b.kind == "oscillatory" and not b.destabilising]
    capsize = [b.speed for b in bounds if b.kind == "divergence" and b.destabilising]
    return {"weave": weave[0] if weave else math.nan, "capsize": capsize[0] if capsize else math.nan}
