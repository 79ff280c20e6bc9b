"""Models the survey engine can run, and their per-design survey kernels.

The engine (:mod:`jaxmoto.survey`) is generic: a :class:`SurveyModel` supplies its parameter
pytree and metadata, named base parameter sets, its controls and state matrices, and a
*design kernel* -- a pure-jnp function of one design and the speed grid returning every
per-point and per-design output.  The engine vmaps that kernel over the designs of a chunk
and jit-compiles it once.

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
    rhp_count_of_matrix,
    sorted_eigenvalues,
    strategy_kernel,
)
from .steady import OUTPUTS, steady_state_kernel

__all__ = ["MODELS", "SurveyModel", "get_model"]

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
    validity: Callable  #: (p) -> int8 code, unchecked kernel
    steady_state: Callable | None  #: (p, U, control) -> {input: {output: gain}}
    make_consistent: Callable | None  #: (p, fields) -> p

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(info.name for info in self.parameters)

    def n_states(self, control: str) -> int:
        return len(self.states[control])


def _control_outputs(model: SurveyModel, p, base, speeds, control: str, opts: dict):
    """Per-point arrays and boundaries of one valid-or-replaced design for one control."""
    lam = jax.vmap(lambda U: sorted_eigenvalues(model.state_space(p, U, control)[0]))(speeds)
    n_real, n_cplx = jax.vmap(counts_from_eigenvalues)(lam)
    cls = class_from_counts(n_real, n_cplx)
    strict = jnp.sum(lam.real > 0, axis=-1)

    def count(U):
        return rhp_count_of_matrix(model.state_space(p, U, control)[0])

    speed, kind, direction = boundaries_from_count(count, speeds, n_grid=strict, max_boundaries=MAX_BOUNDARIES)
    n_changes = jnp.sum(strict[1:] != strict[:-1])
    # Stable intervals: the pieces between consecutive edges whose midpoint has no
    # right-half-plane eigenvalue (boundaries are sign changes of the count, so two stable
    # pieces are never adjacent).
    finite = jnp.isfinite(speed)
    inner = jnp.sort(jnp.where(finite, speed, jnp.inf))
    edges = jnp.concatenate([speeds[:1], inner, jnp.full((1,), jnp.inf)])
    n_edges = 2 + jnp.sum(finite)
    edges = jnp.where(jnp.arange(edges.size) == n_edges - 1, speeds[-1], edges)
    lo, hi = edges[:-1], edges[1:]
    piece = jnp.arange(lo.size) < n_edges - 1
    mid = jnp.where(piece, 0.5 * (lo + jnp.where(jnp.isfinite(hi), hi, lo)), speeds[0])
    stable_piece = piece & (jax.vmap(count)(mid) == 0)
    order = jnp.argsort(~stable_piece, stable=True)[:MAX_INTERVALS]
    keep = stable_piece[order]
    intervals = jnp.where(keep[:, None], jnp.stack([lo[order], hi[order]], axis=1), jnp.nan)
    out = {
        "class": cls,
        "boundary_speed": speed,
        "boundary_kind": kind,
        "boundary_direction": direction,
        "boundary_count": n_changes.astype(jnp.int16),
        "stable_intervals": intervals,
    }
    if opts.get("max_real") or opts.get("eigenvalues"):
        out["max_real"] = lam[:, 0].real
    if opts.get("eigenvalues"):
        out["eigenvalues"] = lam
    if opts.get("gains") and model.steady_state is not None:
        gains = jax.vmap(lambda U: model.steady_state(p, U, control))(speeds)
        out["gains"] = gains
    return out


def _mask_invalid(tree, valid):
    """Outputs of an invalid design: class -1, NaN floating values, zero integer codes."""

    def one(path, x):
        if getattr(path[-1], "key", None) == "class":
            return jnp.where(valid, x, jnp.int8(StabilityClass.INVALID))
        if jnp.issubdtype(x.dtype, jnp.inexact):
            return jnp.where(valid, x, jnp.nan)
        return jnp.where(valid, x, jnp.zeros((), x.dtype))

    return jax.tree_util.tree_map_with_path(one, tree)


def design_kernel(model: SurveyModel, p, base, speeds, opts: dict):
    """All survey outputs of one design on the speed grid (pure jnp; vmapped by the engine).

    ``opts`` is static: ``{"max_real": bool, "eigenvalues": bool, "gains": bool}``.
    """
    code = model.validity(p)
    valid = code == 0
    # Never hand LAPACK a non-physical matrix: substitute the (valid) base design.
    safe = jax.tree_util.tree_map(lambda x, b: jnp.where(valid, x, b), p, base)
    controls = {c: _control_outputs(model, safe, base, speeds, c, opts) for c in model.controls}
    lo, hi = speeds[0], speeds[-1]
    crit = {}
    if model.name == "yeh_chen_1990":
        Uc, Ucp = closed_form_critical_speeds_kernel(safe)
        crit["fixed"] = jnp.where((Uc >= lo) & (Uc <= hi), Uc, jnp.nan)
        crit["free_divergence"] = jnp.where((Ucp >= lo) & (Ucp <= hi), Ucp, jnp.nan)
        free = controls["free"]
        crit["free_oscillatory"] = _first(free, BoundaryKind.OSCILLATORY, None)
        strategy = strategy_kernel(Uc, Ucp)
    else:  # whipple_meijaard_2007
        free = controls["free"]
        crit["weave"] = _first(free, BoundaryKind.OSCILLATORY, -1)
        crit["capsize"] = _first(free, BoundaryKind.DIVERGENCE, +1)
        strategy = None
    out = _mask_invalid({"design": {"critical_speed": crit}, "controls": controls}, valid)
    out["valid"] = code
    if strategy is not None:
        out["design"]["strategy_case"] = jnp.where(valid, strategy, jnp.int8(StabilityClass.INVALID))
    return out


def _first(ctrl, kind, direction):
    """Lowest boundary speed of a kind (and direction, if given), NaN if none."""
    ok = ctrl["boundary_kind"] == kind
    if direction is not None:
        ok = ok & (ctrl["boundary_direction"] == direction)
    return jnp.where(jnp.any(ok), jnp.min(jnp.where(ok, ctrl["boundary_speed"], jnp.inf)), jnp.nan)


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
