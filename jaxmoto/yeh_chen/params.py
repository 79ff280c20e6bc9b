"""Parameters of the Yeh & Chen (1990) motorcycle model.

:class:`Params` is an immutable JAX pytree whose field names are the paper's symbols
(ASCII spellings of Table 1; ``eps`` is the rake angle, written epsilon in Table 1 and
lambda in some OCR'd equations).  Every field may be a scalar or an array: a ``Params`` with
leaves of shape ``(n,)`` is a batch of ``n`` designs that :func:`jax.vmap` maps over.

Static metadata -- units, meanings, the physical constraint each value must satisfy -- lives
in :data:`PARAMETERS`, outside the traced arrays, and is used for documentation, plot labels,
HDF5 attributes and the validity check.

Axes are the paper's: OXYZ fixed in the rear frame, X forward, Y to the right, Z down, O on
the ground directly below the rear-frame mass centre.  Heights (H, hb, h1, h2) are measured
upwards from the ground.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import as_float64, check_names
from ..core.validity import RULES, ParamInfo, Validity, table_validity, violates

_C = Validity

__all__ = ["PARAMETERS", "PARAMETER_NAMES", "WEIR_125CC", "Params", "consistent", "parameter_validity", "weir_125cc"]


# fmt: off
PARAMETERS: tuple[ParamInfo, ...] = (
    ParamInfo("a",    "m",        "distance from O forward to the front tyre contact",             "positive",    _C.NONPOSITIVE_LENGTH, r"a"),
    ParamInfo("b",    "m",        "distance from O rearward to the rear tyre contact",             "positive",    _C.NONPOSITIVE_LENGTH, r"b"),
    ParamInfo("B",    "N m s/rad", "steering damper coefficient",                                  "nonnegative", _C.NEGATIVE_DAMPING, r"B"),
    ParamInfo("Ca1",  "N/rad",    "front tyre cornering stiffness",                                "positive",    _C.NONPOSITIVE_STIFFNESS, r"C_{\alpha 1}"),
    ParamInfo("Ca2",  "N/rad",    "rear tyre cornering stiffness",                                 "positive",    _C.NONPOSITIVE_STIFFNESS, r"C_{\alpha 2}"),
    ParamInfo("Cg1",  "N/rad",    "front tyre camber stiffness",                                   "nonnegative", _C.NONPOSITIVE_STIFFNESS, r"C_{\gamma 1}"),
    ParamInfo("Cg2",  "N/rad",    "rear tyre camber stiffness",                                    "nonnegative", _C.NONPOSITIVE_STIFFNESS, r"C_{\gamma 2}"),
    ParamInfo("c1",   "m",        "perpendicular offset of the front-frame mass centre ahead of the steering axis", "any", _C.VALID, r"c_1"),
    ParamInfo("H",    "m",        "height of the whole vehicle's mass centre",                     "positive",    _C.NONPOSITIVE_LENGTH, r"H"),
    ParamInfo("hb",   "m",        "height of the twist (front-frame camber) axis",                 "positive",    _C.NONPOSITIVE_LENGTH, r"h_b"),
    ParamInfo("h1",   "m",        "height of the front-frame mass centre",                         "positive",    _C.NONPOSITIVE_LENGTH, r"h_1"),
    ParamInfo("h2",   "m",        "height of the rear-frame mass centre",                          "positive",    _C.NONPOSITIVE_LENGTH, r"h_2"),
    ParamInfo("Ix",   "kg m^2",   "rear-frame roll inertia about its mass centre",                 "positive",    _C.NONPOSITIVE_INERTIA, r"I_x"),
    ParamInfo("Ixz",  "kg m^2",   "rear-frame xz inertia-tensor element about its mass centre (enters roll-yaw coupling as in eqs (2)-(3))", "any", _C.VALID, r"I_{xz}"),
    ParamInfo("Iz",   "kg m^2",   "rear-frame yaw inertia about its mass centre",                  "positive",    _C.NONPOSITIVE_INERTIA, r"I_z"),
    ParamInfo("Ixx1", "kg m^2",   "front-frame principal inertia perpendicular to the steering axis (in the plane of symmetry)", "positive", _C.NONPOSITIVE_INERTIA, r"I_{xx1}"),
    ParamInfo("Izz1", "kg m^2",   "front-frame principal inertia about the axis parallel to the steering axis", "positive", _C.NONPOSITIVE_INERTIA, r"I_{zz1}"),
    ParamInfo("iyy1", "kg m^2",   "spin inertia of the front wheel",                               "nonnegative", _C.NONPOSITIVE_INERTIA, r"i_{yy1}"),
    ParamInfo("iyy2", "kg m^2",   "spin inertia of the rear wheel",                                "nonnegative", _C.NONPOSITIVE_INERTIA, r"i_{yy2}"),
    ParamInfo("iyy3", "kg m^2",   "spin inertia of the transverse engine flywheel",                "nonnegative", _C.NONPOSITIVE_INERTIA, r"i_{yy3}"),
    ParamInfo("j",    "m",        "distance of the front-frame mass centre below the twist axis (hb - h1)", "any", _C.VALID, r"j"),
    ParamInfo("k",    "m",        "distance of the front-frame mass centre ahead of O",            "any",         _C.VALID, r"k"),
    ParamInfo("m1",   "kg",       "front-frame mass",                                              "positive",    _C.NONPOSITIVE_MASS, r"m_1"),
    ParamInfo("m2",   "kg",       "rear-frame mass (rear wheel, engine, structure and rider)",     "positive",    _C.NONPOSITIVE_MASS, r"m_2"),
    ParamInfo("Rf",   "m",        "front wheel radius",                                            "positive",    _C.NONPOSITIVE_LENGTH, r"R_f"),
    ParamInfo("Rr",   "m",        "rear wheel radius",                                             "positive",    _C.NONPOSITIVE_LENGTH, r"R_r"),
    ParamInfo("t",    "m",        "trail: perpendicular distance of the front contact behind the steering axis", "any", _C.VALID, r"t"),
    ParamInfo("Z1",   "N",        "normal force on the front tyre from the road (Z down, so negative)", "negative", _C.FRONT_LOAD_NOT_NEGATIVE, r"Z_1"),
    ParamInfo("xi",   "1",        "gear ratio, engine flywheel to rear wheel speed (sign: same sense as the rear wheel)", "any", _C.VALID, r"\xi"),
    ParamInfo("eps",  "rad",      "rake angle of the steering head (steering axis behind the vertical)", "rake", _C.RAKE_OUT_OF_RANGE, r"\epsilon"),
    ParamInfo("g",    "m/s^2",    "gravitational acceleration (not in Table 1)",                   "positive",    _C.NONPOSITIVE_GRAVITY, r"g"),
)


PARAMETER_NAMES: tuple[str, ...] = tuple(info.name for info in PARAMETERS)


#: Weir & Zellner's 125 cc street motorcycle as printed in Yeh & Chen (1990), Table 1,
#: with g = 9.81 m/s^2.  The table is rounded (H, Z1 and c1 are not exactly consistent with
#: the masses and geometry; see :func:`consistent`); reproducing the paper uses it as printed.
WEIR_125CC: dict[str, float] = {
    "a": 0.908, "b": 0.311, "B": 0.0, "Ca1": 11031.0, "Ca2": 12410.0, "Cg1": 636.0,
    "Cg2": 1036.0, "c1": 0.0213, "H": 0.68, "hb": 0.748, "h1": 0.567, "h2": 0.695,
    "Ix": 19.8, "Ixz": -6.92, "Iz": 15.36, "Ixx1": 2.22, "Izz1": 0.4067, "iyy1": 0.31,
    "iyy2": 0.38, "iyy3": 0.0054, "j": 0.181, "k": 0.732, "m1": 21.9, "m2": 160.5,
    "Rf": 0.3078, "Rr": 0.3018, "t": 0.0793, "Z1": -582.7, "xi": 9.9, "eps": 0.4745,
    "g": 9.81,
}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Params:
    """Parameters of the Yeh & Chen (1990) model, eqs (1)-(4); units in :data:`PARAMETERS`.

    Immutable pytree: every field is a leaf (scalar or array), so ``jax.vmap`` maps over
    batches of designs.  Build one with :func:`weir_125cc`; change fields with
    :meth:`replace`, which rejects unknown names.
    """

    a: Any
    b: Any
    B: Any
    Ca1: Any
    Ca2: Any
    Cg1: Any
    Cg2: Any
    c1: Any
    H: Any
    hb: Any
    h1: Any
    h2: Any
    Ix: Any
    Ixz: Any
    Iz: Any
    Ixx1: Any
    Izz1: Any
    iyy1: Any
    iyy2: Any
    iyy3: Any
    j: Any
    k: Any
    m1: Any
    m2: Any
    Rf: Any
    Rr: Any
    t: Any
    Z1: Any
    xi: Any
    eps: Any
    g: Any

    def replace(self, **changes) -> Params:
        """A copy with some fields changed; an unknown name is a ``TypeError`` naming it."""
        _check_names(changes, "Params.replace")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Fields as a plain ``{symbol: value}`` dict, in Table 1 order."""
        return {name: getattr(self, name) for name in PARAMETER_NAMES}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> Params:
        """Build from a complete ``{symbol: value}`` mapping; unknown or missing names are errors."""
        _check_names(values, "Params.from_dict")
        missing = [n for n in PARAMETER_NAMES if n not in values]
        if missing:
            raise TypeError(f"Params.from_dict: missing parameter(s) {', '.join(missing)}")
        return cls(**values)

    @property
    def M(self):
        """Total mass m1 + m2 (kg)."""
        return self.m1 + self.m2

    @property
    def wheelbase(self):
        """Wheelbase l = a + b (m)."""
        return self.a + self.b



jax.tree_util.register_dataclass(Params, data_fields=list(PARAMETER_NAMES), meta_fields=[])

def _check_names(names, where: str) -> None:
    check_names(names, PARAMETER_NAMES, where, "Yeh & Chen")


def weir_125cc(**overrides) -> Params:
    """Table 1 of Yeh & Chen (1990): Weir & Zellner's 125 cc street motorcycle.

    Source: D. H. Weir and J. W. Zellner, "Moped directional dynamics and handling
    qualities", SAE 790260 (1979), as tabulated by E. C. Yeh and Y.-L. Chen, Vehicle System
    Dynamics 19 (1990) 49-70, Table 1; g = 9.81 m/s^2 added.

    Parameters
    ----------
    **overrides
        Replacement values (scalars or arrays) for any field, by its symbol, e.g.
        ``weir_125cc(B=1.5, t=np.linspace(0.04, 0.12, 9))``.  An unknown name is a
        ``TypeError`` naming it.
    """
    _check_names(overrides, "weir_125cc")
    values = {**WEIR_125CC, **overrides}
    return Params(**values)


#: Fields :func:`consistent` can recompute.
DERIVED = ("H", "j", "Z1", "c1")


def consistent(p: Params, fields=("H", "j", "Z1")) -> Params:
    """Recompute derived parameters from the masses and geometry.

    ``H = (m1 h1 + m2 h2) / (m1 + m2)``; ``j = hb - h1``;
    ``Z1 = -g (M b + m1 k) / (a + b)`` (statics in straight running, O below the rear-frame
    mass centre); ``c1 = (k - a) cos(eps) + h1 sin(eps) - t`` (the front-frame mass centre's
    perpendicular offset from the steering axis when t is the normal trail).

    Table 1 is rounded: it gives H = 0.68 (0.6797 here), Z1 = -582.7 N (-585.5 N) and
    c1 = 0.0213 m (0.0233 m).  A survey that varies masses or geometry should keep these
    consistent; reproducing the paper uses the table as printed.

    Parameters
    ----------
    p : Params
        Parameter set (leaves may be arrays).
    fields : sequence of str
        Which of "H", "j", "Z1", "c1" to recompute (default ``("H", "j", "Z1")``).
    """
    fields = tuple(fields)
    bad = [f for f in fields if f not in DERIVED]
    if bad:
        raise ValueError(f"consistent: cannot recompute {', '.join(map(repr, bad))}; choose from {DERIVED}")
    new = {}
    M = p.m1 + p.m2
    if "H" in fields:
        new["H"] = (p.m1 * p.h1 + p.m2 * p.h2) / M
    if "j" in fields:
        new["j"] = p.hb - p.h1
    if "Z1" in fields:
        new["Z1"] = -p.g * (M * p.b + p.m1 * p.k) / (p.a + p.b)
    if "c1" in fields:
        cos, sin = (np.cos, np.sin) if _all_numpy(p) else (jnp.cos, jnp.sin)
        new["c1"] = (p.k - p.a) * cos(p.eps) + p.h1 * sin(p.eps) - p.t
    return dataclasses.replace(p, **new)


def _all_numpy(p: Params) -> bool:
    return all(isinstance(v, (int, float, np.ndarray, np.generic)) for v in p.to_dict().values())


def as_float64_params(p: Params, name: str = "p") -> Params:
    """Convert every leaf to a float64 JAX array, refusing float32 (see :mod:`jaxmoto._checks`)."""
    if not isinstance(p, Params):
        raise TypeError(f"{name} must be a jaxmoto Params (e.g. jaxmoto.weir_125cc()), got {type(p).__name__}")
    return Params(**{k: as_float64(v, f"{name}.{k}") for k, v in p.to_dict().items()})


def parameter_validity(p: Params):
    """Per-design :class:`Validity` code from the parameters alone (int8, vmap-able).

    Checks every field's constraint in :data:`PARAMETERS`, finiteness and the rear-frame
    inertia tensor (Ix Iz > Ixz^2).  The system mass matrix is checked in
    :func:`jaxmoto.validity`, which builds on this.
    """
    return table_validity(p.to_dict(), PARAMETERS, [(_C.INERTIA_NOT_POSITIVE_DEFINITE, ~jnp.asarray(p.Ix * p.Iz - p.Ixz**2 > 0))])


def describe_invalid(p: Params, code: int, U=None) -> str:
    """Human-readable reason for a :class:`Validity` code, naming the offending values."""
    code = Validity(int(code))
    values = {k: np.asarray(v) for k, v in p.to_dict().items()}
    if code == Validity.NONPOSITIVE_SPEED:
        return f"forward speed U = {U!r} must be > 0 m/s"
    if code == Validity.NONFINITE:
        bad = [k for k, v in values.items() if not np.all(np.isfinite(v))]
        if U is not None and not np.all(np.isfinite(np.asarray(U))):
            bad.append("U")
        return f"non-finite value(s): {', '.join(f'{k} = {values.get(k, U)}' for k in bad)}"
    if code == Validity.INERTIA_NOT_POSITIVE_DEFINITE:
        return (
            f"inertia not positive definite: Ix = {values['Ix']}, Iz = {values['Iz']}, "
            f"Ixz = {values['Ixz']} (need Ix*Iz > Ixz^2), or the system mass matrix of eqs (1)-(4) "
            "is singular (check H and c1 against the masses and geometry; see jaxmoto.yeh_chen.consistent)"
        )
    offenders = []
    for info in PARAMETERS:
        if info.code != code or info.constraint == "any":
            continue
        v = values[info.name]
        if np.any(np.asarray(violates(info.constraint, v))):
            offenders.append(f"{info.name} = {v} {info.unit} ({info.meaning}) {RULES[info.constraint]}")
    return f"{code.name.lower().replace('_', ' ')}: " + "; ".join(offenders)
