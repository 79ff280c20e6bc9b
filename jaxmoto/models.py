"""Models the survey engine can run, and their per-design survey kernels.

The engine (:mod:`jaxmoto.survey`) is generic: a :class:`SurveyModel` supplies its parameter
pytree and metadata, named base parameter sets, its controls, state matrices, a polynomial
matrix whose determinant is (a positive multiple of) its characteristic polynomial, validity
check, steady state and how its named critical speeds follow from the stability boundaries.
:func:`design_kernel` is a pure-jnp function of one design and the speed grid; the engine vmaps
it over the designs of a chunk and jit-compiles it once.

Shipped: ``"yeh_chen_1990"`` (fixed and free control, :mod:`jaxmoto.model`) and
``"whipple_meijaard_2007"`` (the Whipple bicycle benchmark, :mod:`jaxmoto.whipple`, control
``"free"``: hands-off, steer free), the engine's outside check.

Per design and control the kernel computes, on the survey's speed grid: the class of each point
(:class:`jaxmoto.StabilityClass`, from Routh and Sturm counts of the characteristic polynomial),
optionally the state matrices (whose eigenvalues the engine computes on the host with NumPy) and
the steady-state gains; the stability boundaries (bracketed on a fine grid, refined by regula
falsi to far below 1e-6 m/s), the stable speed intervals, and the model's named critical speeds.  An invalid
design is replaced by the base design inside the kernel (so LAPACK never sees NaN) and its
outputs are masked: class ``-1``, NaN speeds, strategy ``-1``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp

from . import whipple
from .hurwitz import charpoly_at_speed, poly_det, rhp_counts, routh_count
from .model import INPUTS, STATES, poly_matrix_kernel, state_space_kernel, validity_kernel
from .params import PARAMETERS, ParamInfo, Params, consistent, weir_125cc
from .stability import (
    BoundaryKind,
    StabilityClass,
    boundaries_from_poly,
    class_from_counts,
    closed_form_critical_speeds_kernel,
    intervals_from_grid,
    strategy_kernel,
)
from .steady import OUTPUTS, steady_state_kernel

__all__ = ["MODELS", "SurveyModel", "design_kernel", "get_model"]

#: Most boundaries kept per design and control in a survey (the grid count of sign changes
#: is stored too, so truncation is visible).  Table 1 has 2 (fixed) and 3 (free) in 0.5-60 m/s.
MAX_BOUNDARIES = 4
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
    poly_matrix: Callable  #: (p, control) -> E[i, j, a, b] with det E a positive multiple of det(lambda I - A)
    design_speeds: Callable  #: (p, boundaries per control, lo, hi) -> {"critical_speed": {...}[, "strategy_case"]}
    validity: Callable  #: (p) -> int8 code, unchecked kernel
    steady_state: Callable | None  #: (p, U, control) -> {input: {output: gain}}
    make_consistent: Callable | None  #: (p, fields) -> p

    def charpoly_in_speed(self, p, control: str):
        """``Q[a, b]``: the characteristic polynomial as a polynomial in lambda and U (one design)."""
        E = self.poly_matrix(p, control)
        return poly_det(E, self.n_states(control), 2 * len(E))  # U-degree <= 2 per row

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(info.name for info in self.parameters)

    def n_states(self, control: str) -> int:
        return len(self.states[control])


def _control_outputs(model: SurveyModel, p, speeds, bracket, control: str, opts: dict):
    """Every output of one (valid or substituted) design and control -- LAPACK-free.

    The characteristic polynomial is built once as a polynomial in lambda and U
    (:meth:`SurveyModel.charpoly_in_speed`); at each speed its coefficients are a Horner
    evaluation, classified by a Routh count (right-half-plane roots) and a Sturm count
    (positive real roots).  Boundaries are bracketed where the Routh count changes between
    neighbouring speeds of ``bracket`` (``None``: the stored grid itself, reusing its counts)
    and refined by :func:`jaxmoto.stability.boundaries_from_poly`.
    """
    Q = model.charpoly_in_speed(p, control)
    n_rhp, n_real = jax.vmap(lambda U: rhp_counts(charpoly_at_speed(Q, U)))(speeds)
    out = {"class": class_from_counts(n_real, n_rhp - n_real)}
    if bracket is None:
        bracket, strict = speeds, n_rhp
    else:
        strict = jax.vmap(lambda U: routh_count(charpoly_at_speed(Q, U)))(bracket)
    speed, kind, direction = boundaries_from_poly(Q, bracket, n_grid=strict, max_boundaries=MAX_BOUNDARIES)
    out.update(
        boundary_speed=speed,
        boundary_kind=kind,
        boundary_direction=direction,
        boundary_count=jnp.sum(strict[1:] != strict[:-1]).astype(jnp.int16),
        stable_intervals=intervals_from_grid(bracket, strict, speed, MAX_INTERVALS),
    )
    if opts.get("matrices"):  # for eigenvalues computed on the host (NumPy/LAPACK)
        out["state_matrix"] = jax.vmap(lambda U: model.state_space(p, U, control)[0])(speeds)
    if opts.get("gains") and model.steady_state is not None:
        out["gains"] = jax.vmap(lambda U: model.steady_state(p, U, control))(speeds)
    return out


def _mask_invalid(tree, valid):
    """Outputs of an invalid design: class -1, NaN floating values, zero integer codes."""

    def one(path, x):
        key = getattr(path[-1], "key", None)
        if key == "state_matrix":  # of the substituted design: the host masks its eigenvalues
            return x
        if key in ("class", "strategy_case"):
            return jnp.where(valid, x, jnp.int8(StabilityClass.INVALID))
        if jnp.issubdtype(x.dtype, jnp.inexact):
            return jnp.where(valid, x, jnp.nan)
        return jnp.where(valid, x, jnp.zeros((), x.dtype))

    return jax.tree_util.tree_map_with_path(one, tree)


def design_kernel(model: SurveyModel, p, base, speeds, bracket, opts: dict):
    """All survey outputs of one design on the speed grid (pure jnp, no LAPACK; vmapped by the engine).

    ``speeds``: the stored grid; ``bracket``: the grid boundaries are bracketed on; ``opts`` is
    static: ``{"matrices": bool, "gains": bool}`` (state matrices for host-side eigenvalues,
    steady-state gains).  No LAPACK custom call: XLA's CPU runtime has hung when ``geev`` shared
    a program with a ``while_loop``, and the same program runs on a GPU.
    """
    code = model.validity(p)
    valid = code == 0
    # Never hand the solvers a non-physical design: substitute the (valid) base design.
    safe = jax.tree_util.tree_map(lambda x, b: jnp.where(valid, x, b), p, base)
    controls = {c: _control_outputs(model, safe, speeds, bracket, c, opts) for c in model.controls}
    design = model.design_speeds(safe, controls, speeds[0], speeds[-1])
    out = _mask_invalid({"design": design, "controls": controls}, valid)
    out["valid"] = code
    return out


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
    poly_matrix=poly_matrix_kernel,
    design_speeds=_yeh_chen_design_speeds,
    validity=_yeh_chen_validity,
    steady_state=steady_state_kernel,
    make_consistent=_yeh_chen_consistent,
)


def _whipple_poly_matrix(p, control):
    del control
    return whipple.poly_matrix_kernel(p)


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
    poly_matrix=_whipple_poly_matrix,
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


def _state_matrix_sweep(p, speeds, model: str, control: str):
    return jax.vmap(lambda U: get_model(model).state_space(p, U, control)[0])(speeds)


#: State matrices of one design over a 1-D array of speeds, ``(len(speeds), n, n)``, for any
#: model (``model`` and ``control`` static); jitted once here, not per call.
state_matrix_sweep = jax.jit(_state_matrix_sweep, static_argnames=("model", "control"))
