"""Parameters of the Whipple bicycle benchmark, Meijaard et al. (2007), Table 1 (see
:mod:`jaxmoto.whipple` for the conventions)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp

from .._checks import as_float64, check_names
from ..core.validity import ParamInfo, Validity, table_validity

__all__ = [
    "INPUTS",
    "MEIJAARD_2007",
    "PARAMETERS",
    "PARAMETER_NAMES",
    "SPEED_RANGE",
    "STATES",
    "WhippleParams",
    "meijaard_2007",
]


#: State vector ordering of :func:`state_matrix` and :func:`state_space_kernel`.
STATES = ("phi", "delta", "phi_dot", "delta_dot")


#: Input vector ordering of the B matrix of :func:`state_space_kernel`.
INPUTS = ("T_phi", "T_delta")


#: Default speed range (m/s) for critical speeds, boundaries and intervals (the paper's Fig. 3
#: spans 0-10 m/s; the low end is kept off zero like :data:`jaxmoto.core.stability.SPEED_RANGE`).
SPEED_RANGE = (0.5, 10.0)


_C = Validity


_POS, _NONNEG, _ANY, _TILT = "positive", "nonnegative", "any", "rake"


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
    ParamInfo("rR",   "m",      "rear wheel radius",                             _NONNEG,_LENGTH,  r"r_R"),
    ParamInfo("mR",   "kg",     "rear wheel mass",                               _NONNEG,_MASS,    r"m_R"),
    ParamInfo("IRxx", "kg m^2", "rear wheel inertia about a diameter (= IRzz)",  _NONNEG,_INERTIA, r"I_{Rxx}"),
    ParamInfo("IRyy", "kg m^2", "rear wheel inertia about its axle (spin)",      _NONNEG,_INERTIA, r"I_{Ryy}"),
    ParamInfo("xB",   "m",      "rear body (frame and rider) mass centre, x",    _ANY,  _C.VALID, r"x_B"),
    ParamInfo("zB",   "m",      "rear body mass centre, z (< 0 is above P)",     _ANY,  _C.VALID, r"z_B"),
    ParamInfo("mB",   "kg",     "rear body (frame and rider) mass",              _NONNEG,_MASS,    r"m_B"),
    ParamInfo("IBxx", "kg m^2", "rear body inertia about its mass centre, xx",   _NONNEG,_INERTIA, r"I_{Bxx}"),
    ParamInfo("IByy", "kg m^2", "rear body inertia about its mass centre, yy",   _NONNEG,_INERTIA, r"I_{Byy}"),
    ParamInfo("IBzz", "kg m^2", "rear body inertia about its mass centre, zz",   _NONNEG,_INERTIA, r"I_{Bzz}"),
    ParamInfo("IBxz", "kg m^2", "rear body inertia about its mass centre, xz",   _ANY,  _C.VALID, r"I_{Bxz}"),
    ParamInfo("xH",   "m",      "front frame (fork, handlebar) mass centre, x",  _ANY,  _C.VALID, r"x_H"),
    ParamInfo("zH",   "m",      "front frame mass centre, z (< 0 is above P)",   _ANY,  _C.VALID, r"z_H"),
    ParamInfo("mH",   "kg",     "front frame (fork and handlebar) mass",         _NONNEG,_MASS,    r"m_H"),
    ParamInfo("IHxx", "kg m^2", "front frame inertia about its mass centre, xx", _NONNEG,_INERTIA, r"I_{Hxx}"),
    ParamInfo("IHyy", "kg m^2", "front frame inertia about its mass centre, yy", _NONNEG,_INERTIA, r"I_{Hyy}"),
    ParamInfo("IHzz", "kg m^2", "front frame inertia about its mass centre, zz", _NONNEG,_INERTIA, r"I_{Hzz}"),
    ParamInfo("IHxz", "kg m^2", "front frame inertia about its mass centre, xz", _ANY,  _C.VALID, r"I_{Hxz}"),
    ParamInfo("rF",   "m",      "front wheel radius",                            _NONNEG,_LENGTH,  r"r_F"),
    ParamInfo("mF",   "kg",     "front wheel mass",                              _NONNEG,_MASS,    r"m_F"),
    ParamInfo("IFxx", "kg m^2", "front wheel inertia about a diameter (= IFzz)", _NONNEG,_INERTIA, r"I_{Fxx}"),
    ParamInfo("IFyy", "kg m^2", "front wheel inertia about its axle (spin)",     _NONNEG,_INERTIA, r"I_{Fyy}"),
)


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


def _parameter_validity(p: WhippleParams):
    """Validity code (int8) from the parameters alone: the table, finiteness, inertia tensors.

    Masses, inertias and wheel radii may be zero (a massless wheel, a point mass without
    inertia, a skate); what must hold is the physics: each body's inertia tensor positive
    semi-definite, no spin inertia on a wheel of zero radius, and (in
    :func:`jaxmoto.whipple.matrices.validity_kernel`) the mass matrix M positive definite.
    """
    values = p.to_dict()
    not_pd = False
    for _, xx, zz, xz in _INERTIA_TENSORS:
        # positive semi-definite: a point mass (all zero) is a body without inertia
        not_pd = not_pd | ~(jnp.asarray(values[xx] * values[zz] - values[xz] ** 2) >= 0)
    # A wheel of zero radius (a skate) cannot spin: its spin inertia must be zero too.
    spin = False
    for r, i in (("rR", "IRyy"), ("rF", "IFyy")):
        spin = spin | ((jnp.asarray(values[r]) == 0) & (jnp.asarray(values[i]) != 0))
    checks = [(_C.INERTIA_NOT_POSITIVE_DEFINITE, not_pd), (_C.NONPOSITIVE_LENGTH, spin)]
    return table_validity(values, PARAMETERS, checks)
