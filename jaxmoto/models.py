"""Models the survey engine can run, and their per-design survey kernels.

The engine (:mod:`jaxmoto.survey`) is generic: a :class:`SurveyModel` supplies its parameter
pytree and metadata, named base parameter sets, its controls, state matrices, validity check,
steady state and how its named critical speeds follow from the stability boundaries.  The
kernels here (:func:`point_kernel`, :func:`summary_kernel`) are pure-jnp functions of one
design and the speed grid; the engine vmaps them over the designs of a chunk and jit-compiles
them once.

Shipped: ``"yeh_chen_1990"`` (fixed and free control, :mod:`jaxmoto.model`) and
``"whipple_meijaard_2007"`` (the Whipple bicycle benchmark, :mod:`jaxmoto.whipple`, control
``"free"``: hands-off, steer free), the engine's outside check.

Per design and control the kernel computes, on the survey's speed grid: the eigenvalues, the
class of each point (:class:`jaxmoto.StabilityClass`), optionally the largest real part and the
steady-state gains; the stability boundaries (bracketed on the grid, bisected to far below
1e-6 m/s), the stable speed intervals, and the model's named critical speeds.  An invalid
design is replaced by the base design inside the kernel (so LAPACK never sees NaN) and its
outputs are masked: class ``-1``, NaN speeds, strategy ``-1``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp

from . import whipple
from .model import INPUTS, STATES, state_space_kernel, validity_kernel
from .params import PARAMETERS, ParamInfo, Params, consistent, weir_125cc
from .stability import (
    BoundaryKind,
    StabilityClass,
    boundaries_from_count,
    class_from_counts,
    closed_form_critical_speeds_kernel,
    counts_from_eigenvalues,
    intervals_from_grid,
    rhp_count_of_matrix,
    sorted_eigenvalues,
    strategy_kernel,
)
from .steady import OUTPUTS, steady_state_kernel

__all__ = ["MODELS", "SurveyModel", "get_model", "point_kernel", "summary_kernel"]

#: Most boundaries kept per design and control in a survey (the grid count of sign changes
#: is stored too, so truncation is visible).
MAX_BOUNDARIES = 6
#: Stable intervals kept per design and control.
MAX_INTERVALS = 4


@dataclasses.dataclass(frozen=True)
class SurveyModel:
    """What the survey engine needs to know about a model."""

    name: str
    reference: str  #: citation of the model
    params_type: type
    parameters: tuple[ParamInfo, ...]  #: metadata, in field order
    base_sets: dict[str, Callable]  #: name -> factory(**overrides) of a cited parameter set
    default_base: str
    controls: tuple[str, ...]
    states: dict[str, tuple[str, ...]]
    critical_speed_names: tuple[str, ...]  #: per-design speeds stored under /designs/critical_speed
    critical_speed_docs: dict[str, str]
    has_strategy: bool  #: whether /designs/strategy_case applies
    gains: dict[str, dict[str, tuple[str, ...]]] | None  #: control -> input -> outputs, or None
    consistent_fields: tuple[str, ...]  #: fields ``consistent`` may recompute
    state_space: Callable  #: (p, U, control) -> (A, B), unchecked kernel
    design_speeds: Callable  #: (p, boundaries per control, lo, hi) -> {"critical_speed": {...}[, "strategy_case"]}
    validity: Callable  #: (p) -> int8 code, unchecked kernel
    steady_state: Callable | None  #: (p, U, control) -> {input: {output: gain}}
    make_consistent: Callable | None  #: (p, fields) -> p

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(info.name for info in self.parameters)

    def n_states(self, control: str) -> int:
        return len(self.states[control])


def _point_outputs(model: SurveyModel, p, speeds, control: str, opts: dict):
    """Per-point arrays of one (valid or substituted) design and control on the stored grid."""
    lam = jax.vmap(lambda U: sorted_eigenvalues(model.state_space(p, U, control)[0]))(speeds)
    out = {"class": class_from_counts(*jax.vmap(counts_from_eigenvalues)(lam))}
    if opts.get("max_real") or opts.get("eigenvalues"):
        out["max_real"] = lam[:, 0].real
    if opts.get("eigenvalues"):
        out["eigenvalues"] = lam
    if opts.get("gains") and model.steady_state is not None:
        out["gains"] = jax.vmap(lambda U: model.steady_state(p, U, control))(speeds)
    return out


def _summary_outputs(model: SurveyModel, p, bracket, control: str):
    """Boundaries and stable intervals of one design and control (Routh counts only, no LAPACK)."""

    def count(U):
        return rhp_count_of_matrix(model.state_space(p, U, control)[0])

    strict = jax.vmap(count)(bracket)
    speed, kind, direction = boundaries_from_count(count, bracket, n_grid=strict, max_boundaries=MAX_BOUNDARIES)
    return {
        "boundary_speed": speed,
        "boundary_kind": kind,
        "boundary_direction": direction,
        "boundary_count": jnp.sum(strict[1:] != strict[:-1]).astype(jnp.int16),
        "stable_intervals": intervals_from_grid(bracket, strict, speed, MAX_INTERVALS),
    }


def _mask_invalid(tree, valid):
    """Outputs of an invalid design: class -1, NaN floating values, zero integer codes."""

    def one(path, x):
        if getattr(path[-1], "key", None) in ("class", "strategy_case"):
            return jnp.where(valid, x, jnp.int8(StabilityClass.INVALID))
        if jnp.issubdtype(x.dtype, jnp.inexact):
            return jnp.where(valid, x, jnp.nan)
        return jnp.where(valid, x, jnp.zeros((), x.dtype))

    return jax.tree_util.tree_map_with_path(one, tree)


def _substitute_invalid(model: SurveyModel, p, base):
    code = model.validity(p)
    # Never hand the solvers a non-physical design: substitute the (valid) base design.
    return code, jax.tree_util.tree_map(lambda x, b: jnp.where(code == 0, x, b), p, base)


def point_kernel(model: SurveyModel, p, base, speeds, opts: dict):
    """Per-point outputs of one design (vmapped by the engine): validity, classes, optionally
    the largest real parts, eigenvalues and gains.  ``opts`` is static:
    ``{"max_real": bool, "eigenvalues": bool, "gains": bool}``.

    Kept apart from :func:`summary_kernel`: XLA's CPU runtime has hung (all threads idle)
    when LAPACK ``geev`` runs in the same program as a ``while_loop``.
    """
    code, safe = _substitute_invalid(model, p, base)
    controls = {c: _point_outputs(model, safe, speeds, c, opts) for c in model.controls}
    out = _mask_invalid({"controls": controls}, code == 0)
    out["valid"] = code
    return out


def summary_kernel(model: SurveyModel, p, base, speeds, bracket):
    """Per-design outputs of one design (vmapped by the engine): stability boundaries bracketed on
    ``bracket`` and bisected, stable intervals, the model's critical speeds and strategy case."""
    code, safe = _substitute_invalid(model, p, base)
    controls = {c: _summary_outputs(model, safe, bracket, c) for c in model.controls}
    design = model.design_speeds(safe, controls, speeds[0], speeds[-1])
    return _mask_invalid({"design": design, "controls": controls}, code == 0)


def _first(ctrl, kind, direction):
    """Lowest boundary speed of a kind (and direction, if given), NaN if none."""
    ok = ctrl["boundary_kind"] == kind
    if direction is not None:
        ok = ok & (ctrl["boundary_direction"] == direction)
    return jnp.where(jnp.any(ok), jnp.min(jnp.where(ok, ctrl["boundary_speed"], jnp.inf)), jnp.nan)


def _yeh_chen_design_speeds(p, controls, lo, hi):
    """U_c and U_c' in closed form (eqs (10), (20)) if within [lo, hi]; U_c'' from the boundaries."""
    Uc, Ucp = closed_form_critical_speeds_kernel(p)
    crit = {
        "fixed": jnp.where((Uc >= lo) & (Uc <= hi), Uc, jnp.nan),
        "free_divergence": jnp.where((Ucp >= lo) & (Ucp <= hi), Ucp, jnp.nan),
        "free_oscillatory": _first(controls["free"], BoundaryKind.OSCILLATORY, None),
    }
    return {"critical_speed": crit, "strategy_case": strategy_kernel(Uc, Ucp)}


def _whipple_design_speeds(p, controls, lo, hi):
    """Weave: the lowest stabilising oscillatory boundary; capsize: the lowest destabilising divergence."""
    del p, lo, hi
    free = controls["free"]
    crit = {"weave": _first(free, BoundaryKind.OSCILLATORY, -1), "capsize": _first(free, BoundaryKind.DIVERGENCE, +1)}
    return {"critical_speed": crit}


def _yeh_chen_validity(p):
    return validity_kernel(p)


def _yeh_chen_consistent(p, fields):
    return consistent(p, fields)


YEH_CHEN = SurveyModel(
    name="yeh_chen_1990",
    reference=(
        "E. C. Yeh and Y.-L. Chen, Handling analysis of a motorcycle with added cambering of the "
        "front frame, Vehicle System Dynamics 19 (1990) 49-70"
    ),
    params_type=Params,
    parameters=PARAMETERS,
    base_sets={"weir_125cc": weir_125cc},
    default_base="weir_125cc",
    controls=("fixed", "free"),
    states=STATES,
    critical_speed_names=("fixed", "free_divergence", "free_oscillatory"),
    critical_speed_docs={
        "fixed": "U_c, eq (10): a real eigenvalue of fixed control crosses zero",
        "free_divergence": "U_c', eq (20): a real eigenvalue of free control crosses zero",
        "free_oscillatory": "U_c'': lowest speed where a complex pair of free control crosses the imaginary axis",
    },
    has_strategy=True,
    gains={c: {i: OUTPUTS[c] for i in INPUTS[c]} for c in ("fixed", "free")},
    consistent_fields=("H", "j", "Z1", "c1"),
    state_space=state_space_kernel,
    design_speeds=_yeh_chen_design_speeds,
    validity=_yeh_chen_validity,
    steady_state=steady_state_kernel,
    make_consistent=_yeh_chen_consistent,
)


def _whipple_state_space(p, U, control):
    del control
    return whipple.state_space_kernel(p, U)


WHIPPLE = SurveyModel(
    name="whipple_meijaard_2007",
    reference=(
        "J. P. Meijaard, J. M. Papadopoulos, A. Ruina and A. L. Schwab, Linearized dynamics "
        "equations for the balance and steer of a bicycle: a benchmark and review, "
        "Proc. R. Soc. A 463 (2007) 1955-1982"
    ),
    params_type=whipple.WhippleParams,
    parameters=whipple.PARAMETERS,
    base_sets={"meijaard_2007": whipple.meijaard_2007},
    default_base="meijaard_2007",
    controls=("free",),
    states={"free": whipple.STATES},
    critical_speed_names=("weave", "capsize"),
    critical_speed_docs={
        "weave": "lowest speed where the weave pair becomes stable (oscillatory boundary)",
        "capsize": "lowest speed where the capsize real eigenvalue becomes unstable",
    },
    has_strategy=False,
    gains=None,
    consistent_fields=(),
    state_space=_whipple_state_space,
    design_speeds=_whipple_design_speeds,
    validity=whipple.validity_kernel,
    steady_state=None,
    make_consistent=None,
)

MODELS: dict[str, SurveyModel] = {m.name: m for m in (YEH_CHEN, WHIPPLE)}


def get_model(name: str) -> SurveyModel:
    """The :class:`SurveyModel` called ``name``; a clear error listing the known ones otherwise."""
    try:
        return MODELS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; known models: {', '.join(MODELS)}") from None
