"""Models the survey engine can run, and their per-design survey kernels.

The engine (:mod:`jaxmoto.survey`) is generic over the model protocol,
:class:`jaxmoto.LinearModel`: a model supplies its parameters (with units, meanings and
domains), named parameter sets, its controls and states and its descriptor ``M x' = sum_k U^k
A_k x``; the engine derives the state matrices, the characteristic polynomial in lambda and U,
validity, classes, boundaries and critical speeds.  :func:`design_kernel` is a pure-jnp function
of one design and the speed grid; the engine vmaps it over the designs of a chunk and
jit-compiles it once.

Built in: ``"yeh_chen_1990"`` (fixed and free control, :mod:`jaxmoto.model`; extras: the closed
forms U_c and U_c', the strategy case, steady-state gains, consistent derived parameters) and
``"whipple_meijaard_2007"`` (the Whipple bicycle benchmark, :mod:`jaxmoto.whipple`, control
``"free"``: hands-off, steer free), the engine's outside check.  Any other model is named by
import path, ``"package.module:MODEL"`` (:func:`get_model`).

Per design and control the kernel computes, on the survey's speed grid: the class of each point
(:class:`jaxmoto.StabilityClass`, from Routh and Sturm counts of the characteristic polynomial),
optionally the state matrices (whose eigenvalues the engine computes on the host with NumPy) and
the steady-state gains; the stability boundaries (bracketed on a fine grid, refined by regula
falsi to far below 1e-6 m/s), the stable speed intervals, and the model's named critical speeds.  An invalid
design is replaced by the base design inside the kernel (so LAPACK never sees NaN) and its
outputs are masked: class ``-1``, NaN speeds, strategy ``-1``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import whipple
from .hurwitz import charpoly_at_speed, rhp_counts, routh_count
from .linear import CriticalSpeed, LinearModel
from .model import INPUTS, STATES, descriptor_kernel, validity_kernel
from .params import PARAMETERS, WEIR_125CC, Params, consistent, weir_125cc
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

__all__ = ["MODELS", "SurveyModel", "design_kernel", "get_model", "model_path"]

#: Most boundaries kept per design and control in a survey (the grid count of sign changes
#: is stored too, so truncation is visible).  Table 1 has 2 (fixed) and 3 (free) in 0.5-60 m/s.
MAX_BOUNDARIES = 4
#: Stable intervals kept per design and control.
MAX_INTERVALS = 4


#: What the survey engine runs: any :class:`jaxmoto.LinearModel` (the name is kept for the engine's readers).
SurveyModel = LinearModel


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


def _yeh_chen_design_speeds(p, controls, lo, hi):
    """U_c and U_c' in closed form (eqs (10), (20)) if within [lo, hi]; U_c'' from the boundaries."""
    Uc, Ucp = closed_form_critical_speeds_kernel(p)
    free = controls["free"]
    osc = free["boundary_kind"] == BoundaryKind.OSCILLATORY
    crit = {
        "fixed": jnp.where((Uc >= lo) & (Uc <= hi), Uc, jnp.nan),
        "free_divergence": jnp.where((Ucp >= lo) & (Ucp <= hi), Ucp, jnp.nan),
        "free_oscillatory": jnp.where(jnp.any(osc), jnp.min(jnp.where(osc, free["boundary_speed"], jnp.inf)), jnp.nan),
    }
    return {"critical_speed": crit, "strategy_case": strategy_kernel(Uc, Ucp)}


YEH_CHEN = LinearModel(
    name="yeh_chen_1990",
    reference=(
        "E. C. Yeh and Y.-L. Chen, Handling analysis of a motorcycle with added cambering of the "
        "front frame, Vehicle System Dynamics 19 (1990) 49-70"
    ),
    parameters={i.name: (WEIR_125CC[i.name], i.unit, i.meaning) for i in PARAMETERS},
    states=STATES,
    descriptor=descriptor_kernel,
    controls=("fixed", "free"),
    domains={i.name: i.constraint for i in PARAMETERS},
    parameter_sets={"weir_125cc": weir_125cc},
    to_params=lambda d: Params(**d),
    from_params=lambda p: p.to_dict(),
    extras={
        "parameter_info": PARAMETERS,
        "validity": validity_kernel,  # the generic rules with the paper's reason codes
        "design_speeds": _yeh_chen_design_speeds,
        "has_strategy": True,
        "critical_speed_docs": {
            "fixed": "U_c, eq (10): a real eigenvalue of fixed control crosses zero",
            "free_divergence": "U_c', eq (20): a real eigenvalue of free control crosses zero",
            "free_oscillatory": "U_c'': lowest speed where a complex pair of free control crosses the imaginary axis",
        },
        "steady_state": steady_state_kernel,
        "gains": {c: {i: OUTPUTS[c] for i in INPUTS[c]} for c in ("fixed", "free")},
        "make_consistent": consistent,
        "consistent_fields": ("H", "j", "Z1", "c1"),
    },
)

_WEAVE_DOC = "lowest speed where the weave pair becomes stable (oscillatory boundary)"
_CAPSIZE_DOC = "lowest speed where the capsize real eigenvalue becomes unstable"

WHIPPLE = LinearModel(
    name="whipple_meijaard_2007",
    reference=(
        "J. P. Meijaard, J. M. Papadopoulos, A. Ruina and A. L. Schwab, Linearized dynamics "
        "equations for the balance and steer of a bicycle: a benchmark and review, "
        "Proc. R. Soc. A 463 (2007) 1955-1982"
    ),
    parameters={i.name: (whipple.MEIJAARD_2007[i.name], i.unit, i.meaning) for i in whipple.PARAMETERS},
    states={"free": whipple.STATES},
    descriptor=whipple.descriptor_kernel,
    controls=("free",),
    domains={i.name: i.constraint for i in whipple.PARAMETERS},
    parameter_sets={"meijaard_2007": whipple.meijaard_2007},
    critical_speeds={
        "weave": CriticalSpeed("free", "oscillatory", -1, _WEAVE_DOC),
        "capsize": CriticalSpeed("free", "divergence", +1, _CAPSIZE_DOC),
    },
    min_speed="nonnegative",
    to_params=lambda d: whipple.WhippleParams(**d),
    from_params=lambda p: p.to_dict(),
    extras={"parameter_info": whipple.PARAMETERS, "validity": whipple.validity_kernel},
)

MODELS: dict[str, SurveyModel] = {m.name: m for m in (YEH_CHEN, WHIPPLE)}


def get_model(name) -> SurveyModel:
    """The model called ``name``: a built-in name (:data:`MODELS`), an import path
    ``"package.module:OBJECT"`` resolved on ``sys.path`` (as entry points are), or a
    :class:`jaxmoto.LinearModel` itself.  A clear error otherwise."""
    if isinstance(name, LinearModel):
        return name
    if not isinstance(name, str):
        raise ValueError(f"a model is a name or a jaxmoto.LinearModel, got {type(name).__name__}")
    if name in MODELS:
        return MODELS[name]
    if ":" not in name:
        raise ValueError(f"unknown model {name!r}; built-in models: {', '.join(MODELS)}, or give an import path "
                         "'package.module:MODEL' of a jaxmoto.LinearModel")  # fmt: skip
    return _import_model(name)


def model_path(model) -> str:
    """How a survey file names ``model``: its built-in name, or ``"module:ATTRIBUTE"`` where the
    module that defines its descriptor holds it (what :func:`get_model` resolves again, in
    worker processes and on ``--resume``)."""
    if isinstance(model, str):
        return model
    if MODELS.get(model.name) is model:
        return model.name
    import sys

    module = getattr(model.descriptor, "__module__", None)
    for attr, value in vars(sys.modules.get(module, object)).items():
        if value is model:
            return f"{module}:{attr}"
    raise ValueError(f"model {model.name!r}: cannot find it as a module attribute next to its descriptor "
                     f"(module {module!r}); define the LinearModel at module level")  # fmt: skip


def _import_model(path: str) -> LinearModel:
    import importlib

    module, _, attr = path.partition(":")
    try:
        obj = importlib.import_module(module)
    except ImportError as exc:
        raise ValueError(f"model {path!r}: cannot import {module!r} ({exc}); is it on sys.path?") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f"model {path!r}: {module!r} has no attribute {attr!r}") from None
    if not isinstance(obj, LinearModel):
        raise ValueError(f"model {path!r} is a {type(obj).__name__}, not a jaxmoto.LinearModel")
    return obj


def _state_matrix_sweep(p, speeds, model: LinearModel, control: str):
    return jax.vmap(lambda U: model.state_space(p, U, control)[0])(speeds)


_state_matrix_sweep_jit = jax.jit(_state_matrix_sweep, static_argnames=("model", "control"))


def state_matrix_sweep(p, speeds, model, control: str):
    """State matrices of one design over a 1-D array of speeds, ``(len(speeds), n, n)``, for any
    model (a name, an import path or the :class:`jaxmoto.LinearModel`); jitted once per model
    and control at module level, not per call."""
    return _state_matrix_sweep_jit(p, speeds, model=get_model(model), control=control)
