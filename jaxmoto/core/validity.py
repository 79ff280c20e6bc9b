"""Validity of parameter sets: reason codes, parameter metadata and the domain rules.

:class:`Validity` codes are the survey files' ``/designs/valid`` table; :class:`ParamInfo` is a
parameter's static metadata (units, meaning, domain), kept outside the traced arrays.  The
rules are written with operators only, so that one predicate checks traced arrays under
vmap and plain NumPy values on the host (survey definitions) alike.
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import jax.numpy as jnp

__all__ = ["RULES", "ParamInfo", "Validity", "table_validity", "violates"]


class ParamInfo(NamedTuple):
    """Static description of one parameter."""

    name: str  #: field name in :class:`Params` (the paper's symbol, ASCII)
    unit: str  #: SI unit
    meaning: str  #: what it is, in the paper's terms
    constraint: str  #: "positive", "nonnegative", "negative", "rake" or "any"
    code: int  #: :class:`Validity` code raised when the constraint fails
    latex: str  #: symbol for plot labels


class Validity(enum.IntEnum):
    """Why a parameter set or a (design, speed) point is not physical.

    0 is valid; otherwise the lowest failing code is reported.  Under vmap these are
    returned as ``int8`` arrays instead of raising (cf. diffrax's ``RESULTS``).
    """

    VALID = 0
    NONFINITE = 1  #: a parameter or the speed is NaN or infinite
    NONPOSITIVE_MASS = 2  #: a mass outside its domain (Yeh & Chen: m1 or m2 <= 0; Whipple: < 0)
    NONPOSITIVE_INERTIA = 3  #: an inertia outside its domain (Yeh & Chen: Ix, Iz, Ixx1, Izz1 <= 0, iyy* < 0)
    NONPOSITIVE_STIFFNESS = 4  #: cornering stiffness <= 0 or camber stiffness < 0
    NONPOSITIVE_LENGTH = 5  #: a length outside its domain (Yeh & Chen: a, b, H, hb, h1, h2, Rf, Rr <= 0)
    RAKE_OUT_OF_RANGE = 6  #: eps outside (-pi/2, pi/2)
    FRONT_LOAD_NOT_NEGATIVE = 7  #: Z1 >= 0: the front tyre is not pressed onto the road
    INERTIA_NOT_POSITIVE_DEFINITE = 8  #: Ix*Iz <= Ixz**2, or the system mass matrix is not PD
    NEGATIVE_DAMPING = 9  #: steering damper B < 0
    NONPOSITIVE_GRAVITY = 10  #: g <= 0
    NONPOSITIVE_SPEED = 11  #: forward speed U <= 0
    OUTSIDE_DOMAIN = 12  #: a parameter outside the domain its model declares (models of the protocol)
    EQUATIONS_UNDEFINED = 13  #: equations undefined (non-finite descriptor): an entry of M or an A_k is NaN or inf


#: Constraint of a :class:`ParamInfo` -> predicate "the value breaks it", and its wording.
#: Written with operators only, so that the same rule checks traced arrays and, without JAX
#: dispatch, NumPy values (survey definitions are checked on the host).
_BREAKS = {
    "positive": lambda v: ~(v > 0),
    "nonnegative": lambda v: ~(v >= 0),
    "negative": lambda v: ~(v < 0),
    "rake": lambda v: ~(abs(v) < math.pi / 2),
    "any": lambda v: (v > 0) & (v <= 0),  # never (NaN included: finiteness is its own check)
}


RULES = {"positive": "must be > 0", "nonnegative": "must be >= 0", "negative": "must be < 0",
         "rake": "must lie in (-pi/2, pi/2)"}  # fmt: skip


def violates(constraint: str, v, xp=jnp):
    """Boolean array: ``v`` breaks ``constraint`` (``xp.asarray`` first: ``~`` of a Python bool is an int).

    ``xp=numpy`` checks host values without JAX dispatch (survey definitions).
    """
    return _BREAKS[constraint](xp.asarray(v))


def table_validity(values: dict, table, extra_checks=()):
    """Lowest failing :class:`Validity` code (int8, vmap-able) of a model's parameters.

    ``values``: field -> value; ``table``: the model's :class:`ParamInfo` rows, each checked
    against its constraint; ``extra_checks``: ``(code, bad)`` pairs (e.g. inertia tensors);
    finiteness of every value is checked too.  Shared by every model's parameter set.
    """
    values = {k: jnp.asarray(v) for k, v in values.items()}
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in values.values()))
    checks = list(extra_checks)
    checks += [(info.code, violates(info.constraint, values[info.name])) for info in table]
    checks.append((Validity.NONFINITE, ~_all_finite(values.values())))
    code = jnp.zeros(shape, dtype=jnp.int8)
    # Walk from the highest code down so the lowest failing code wins.
    for c, bad in sorted(checks, key=lambda cb: -int(cb[0])):
        code = jnp.where(bad, jnp.int8(c), code)
    return code


def _all_finite(values):
    ok = True
    for v in values:
        ok = ok & jnp.isfinite(v)
    return jnp.asarray(ok)
