"""The survey kernel: per-design outputs of any model of the protocol, vmapped over a chunk.

The engine (:mod:`jaxmoto.survey`) is generic over the model protocol,
:class:`jaxmoto.LinearModel`: a model supplies its parameters (with units, meanings and
domains), named parameter sets, its controls and states and its descriptor ``M x' = sum_k U^k
A_k x``; the engine derives the state matrices, the characteristic polynomial in lambda and U,
validity, classes, boundaries and critical speeds.  :func:`design_kernel` is a pure-jnp function
of one design and the speed grid; the engine vmaps it over the designs of a chunk and
jit-compiles it once.

Built in: ``"yeh_chen_1990"`` (fixed and free control, :mod:`jaxmoto.yeh_chen.equations`; extension points: the closed
forms U_c and U_c', the strategy case, steady-state gains, consistent derived parameters) and
``"whipple_meijaard_2007"`` (the Whipple bicycle benchmark, :mod:`jaxmoto.whipple`, control
``"free"``: hands-off, steer free), the engine's outside check.  Any other model is named by
import path, ``"package.module:MODEL"`` (:func:`get_model`).

Per design and control the kernel computes, on the survey's speed grid: the class of each point
(:class:`jaxmoto.StabilityClass`, from Routh and Sturm counts of the characteristic polynomial),
optionally the eigenvalues (the roots of the same characteristic polynomial, found in XLA by a
warm-started Aberth-Ehrlich iteration along speed, :mod:`jaxmoto.core.roots`) and
the steady-state gains; the stability boundaries (every crossing in the speed range, whatever the
grid, to ~1e-13 m/s), the stable speed intervals and the width of the widest
(:func:`jaxmoto.core.stability.widest_stable_width`), and the model's named critical speeds; on
request (``[store] gradients``) the derivatives of these per-design quantities with respect to
the varied parameters, by forward mode (:func:`_chunk_kernel`).  An invalid
design is replaced by the base design inside the kernel (so the solvers never see NaN) and its
outputs are masked: class ``-1``, NaN speeds, a model's categorical outputs their fill code (-1).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .spec import SurveySpec

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import require_x64
from ..core.boundaries import find_boundaries
from ..core.polynomial import charpoly_at_speed, routh_count, sturm_positive_roots
from ..core.protocol import LinearModel
from ..core.roots import roots_along_speed
from ..core.stability import MAX_BOUNDARIES, StabilityClass, class_from_counts, widest_stable_width
from ..outputs.schema import BOUNDARY_KEYS, paths
from .exported import call_exported
from .quantities import quantity_names
from .sampling import design_values

__all__ = [
    "DispatchedChunk",
    "base_design_results",
    "collect_chunk",
    "compute_chunk",
    "design_kernel",
    "design_quantities",
    "dispatch_chunk",
    "kernel_quantity",
]


def _control_outputs(model: LinearModel, p, speeds, control: str, opts: dict):
    """Every output of one (valid or substituted) design and control -- LAPACK-free.

    The characteristic polynomial is built once as a polynomial in lambda and U
    (:meth:`LinearModel.charpoly_in_speed`); at each speed its coefficients are a Horner
    evaluation, classified by a Routh count (right-half-plane roots) and a Sturm count
    (positive real roots).  Boundaries are every crossing in the speed range
    (:func:`jaxmoto.core.boundaries.find_boundaries`: isolated in the Bernstein basis, so no
    grid decides what is found).
    """
    Q = model.charpoly_in_speed(p, control)
    # Counts, eigenvalues and gains carry no derivative into the stored gradients (counts are
    # piecewise constant; eigenvalues and gains are not differentiated): stop_gradient keeps
    # forward mode from pushing tangents through them.  A no-op when nothing is differentiated.
    Q0 = jax.lax.stop_gradient(Q)
    c = jax.vmap(lambda U: charpoly_at_speed(Q0, U))(speeds)
    n_rhp = jax.vmap(routh_count)(c)
    n_real = jnp.minimum(jax.vmap(sturm_positive_roots)(c).astype(n_rhp.dtype), n_rhp)
    out = {"class": class_from_counts(n_real, n_rhp - n_real)}
    support = model.charpoly_support(control)
    b = find_boundaries(Q, speeds[0], speeds[-1], support=support, max_boundaries=MAX_BOUNDARIES)
    out.update(
        boundary_speed=b.speed,
        boundary_kind=b.kind,
        boundary_direction=b.direction,
        boundary_count=b.count,
        stable_intervals=b.intervals,
        stable_width=widest_stable_width(b.intervals),  # m/s, 0 where none; NaN once masked if invalid
    )
    if opts.get("eigenvalues"):  # roots of the same polynomial, in XLA (no LAPACK; warm-started along speed)
        out["eigenvalues"] = roots_along_speed(Q0, speeds)
    if opts.get("gains") and model.steady_state is not None:
        p0 = jax.lax.stop_gradient(p)
        out["gains"] = jax.vmap(lambda U: model.steady_state.kernel(p0, U, control))(speeds)
    return out


def _mask_invalid(tree, valid, fills: dict):
    """Outputs of an invalid design: class -1, a model's categorical output its fill code (``fills``:
    name -> code, at ``tree["design"][name]``), NaN floating values, zero integer codes."""

    def one(path, x):
        keys = tuple(getattr(k, "key", None) for k in path)
        if keys[-1] == "class":
            return jnp.where(valid, x, jnp.int8(StabilityClass.INVALID))
        if len(keys) == 2 and keys[0] == "design" and keys[1] in fills:
            return jnp.where(valid, x, jnp.int8(fills[keys[1]]))
        if jnp.issubdtype(x.dtype, jnp.inexact):
            return jnp.where(valid, x, jnp.nan)
        return jnp.where(valid, x, jnp.zeros((), x.dtype))

    return jax.tree_util.tree_map_with_path(one, tree)


def design_kernel(model: LinearModel, p, base, speeds, opts: dict):
    """All survey outputs of one design on the speed grid (pure jnp, no LAPACK; vmapped by the engine).

    ``speeds``: the stored grid (its ends are the boundaries' range: no grid decides what they
    are); ``opts`` is static: ``{"eigenvalues": bool, "gains": bool}`` (eigenvalues at every speed, steady-state
    gains).  No LAPACK custom call: XLA's CPU runtime has hung when ``geev`` shared
    a program with a ``while_loop``, and the same program runs on a GPU.
    """
    code = model.validity(p)
    valid = code == 0
    # Never hand the solvers a non-physical design: substitute the (valid) base design.
    safe = jax.tree_util.tree_map(lambda x, b: jnp.where(valid, x, b), p, base)
    controls = {c: _control_outputs(model, safe, speeds, c, opts) for c in model.controls}
    design = model.design_speeds(safe, controls, speeds[0], speeds[-1])
    fills = {o.name: o.fill for o in model.design_outputs}
    out = _mask_invalid({"design": design, "controls": controls}, valid, fills)
    out["valid"] = code
    return out


def kernel_quantity(out, name: str):
    """The per-design quantity ``name`` (``"critical_speed/<name>"`` or ``"stable_width/<control>"``,
    m/s) from :func:`design_kernel`'s outputs ``out``; NaN for an invalid design.  The one place
    the kernel's outputs are read as quantities (:mod:`jaxmoto.survey.quantities` names and checks
    them)."""
    group, key = name.split("/", 1)
    if group == "critical_speed":
        return out["design"]["critical_speed"][key]
    return out["controls"][key]["stable_width"]


def design_quantities(model: LinearModel, p, base, speeds) -> dict:
    """``{quantity name: scalar}`` of one design ``p`` on the speed grid ``speeds`` (m/s).

    ``base``: a valid design substituted for an invalid ``p`` inside the kernel (whose outputs are
    then NaN), as in :func:`jaxmoto.survey.kernel.design_kernel`.
    """
    out = design_kernel(model, p, base, speeds, {})
    return {n: kernel_quantity(out, n) for n in quantity_names(model)}


def _chunk_kernel(varied, base, speeds, *, model, consistent_fields, opts):
    """Every output of a chunk: ``vmap`` of :func:`design_kernel` over the varied values.

    With ``("gradients", (quantity, ...))`` in ``opts`` (static) each design also gets
    ``out["gradient"][quantity][parameter]``: the derivative (m/s per unit of the parameter) of the
    quantity with respect to every varied parameter, by forward mode (``jax.jacfwd``, one tangent
    per varied parameter, boundaries by the implicit-function theorem) through
    ``model.replace`` and, with ``consistent_fields``, the consistency map: the total derivative.
    NaN where the quantity is NaN (none in the range, or an invalid design).  Without it the
    program is the plain kernel's.
    """
    opts = dict(opts)
    gradients = opts.pop("gradients", ())

    def one(values):
        p = model.replace(base, values, consistent_fields)
        return p, design_kernel(model, p, base, speeds, opts)

    if not gradients:
        return jax.vmap(one)(varied)

    def quantities(values):
        p, out = one(values)
        return {q: kernel_quantity(out, q) for q in gradients}, (p, out)

    def with_gradients(values):
        # has_aux: the outputs are the primal of the same evaluation, computed once (not per tangent).
        jac, (p, out) = jax.jacfwd(quantities, has_aux=True)(values)
        out["gradient"] = {}
        for q in gradients:
            missing = jnp.isnan(kernel_quantity(out, q))
            out["gradient"][q] = {k: jnp.where(missing, jnp.nan, d) for k, d in jac[q].items()}
        return p, out

    return jax.vmap(with_gradients)(varied)


_chunk_jit = jax.jit(_chunk_kernel, static_argnames=("model", "consistent_fields", "opts"))


def _dict_kernel(varied, base, speeds, *, model, consistent_fields, opts):
    """:func:`_chunk_kernel` on plain dicts (no custom pytree nodes, so that
    the exported module needs no pytree registrations to be deserialised)."""
    p, out = _chunk_kernel(varied, model.to_params(base), speeds, model=model,
                           consistent_fields=consistent_fields, opts=opts)  # fmt: skip
    return model.as_dict(p), out


_dict_kernel_jit = jax.jit(_dict_kernel, static_argnames=("model", "consistent_fields", "opts"))


def _opts(spec: SurveySpec):
    eigenvalues = spec.store.eigenvalues or spec.store.max_real
    opts = (("eigenvalues", eigenvalues), ("gains", spec.store.gains))
    if spec.store.gradients:  # only then: the plain kernel (and its cache keys) stays as it was
        opts += (("gradients", tuple(spec.store.gradients)),)
    return opts


class DispatchedChunk(NamedTuple):
    """A chunk whose computation has been dispatched to XLA (:func:`dispatch_chunk`) and runs while
    the host does other work; :func:`collect_chunk` waits for it and returns its rows."""

    spec: SurveySpec
    k: int
    n: int  #: real designs in the chunk (the rest is padding)
    started: float  #: ``time.perf_counter()`` at dispatch
    outputs: tuple  #: ``(parameters, kernel outputs)``, device arrays still being computed


def dispatch_chunk(spec: SurveySpec, k: int) -> DispatchedChunk:
    """Sample chunk ``k``'s designs and dispatch its kernel; returns at once (JAX's asynchronous
    dispatch), so that the host can write the previous chunk while XLA computes this one."""
    require_x64()
    t0 = time.perf_counter()
    lo = k * spec.chunk
    hi = min(spec.n_designs, lo + spec.chunk)
    return DispatchedChunk(spec, k, hi - lo, t0, _launch(spec, design_values(spec, lo, hi), hi - lo))


def collect_chunk(chunk: DispatchedChunk) -> tuple[dict[str, np.ndarray], float]:
    """``({dataset path: rows}, seconds)`` of a dispatched chunk, rows trimmed to the real designs
    (waits for XLA to finish it); ``seconds``: wall time from its dispatch until its rows are on
    the host."""
    rows = _collect(chunk.spec, *chunk.outputs, chunk.n, eigenvalues=True)
    return rows, time.perf_counter() - chunk.started


def compute_chunk(spec: SurveySpec, k: int) -> tuple[dict[str, np.ndarray], float]:
    """Compute chunk ``k``: ``({dataset path: rows}, seconds)``, rows trimmed to the real designs."""
    return collect_chunk(dispatch_chunk(spec, k))


def base_design_results(spec: SurveySpec) -> dict:
    """The base design (overrides and ``consistent`` applied) and its outputs on the survey's own
    speed grid: what a design of the survey equal to it gets, the baseline to compare against.

    Computed by the survey's own kernel (a chunk of copies of the base design: same shapes, so no
    second compilation).  Returns ``{"design": {parameter: value}, "valid": code,
    "critical_speed": {name: m/s or None}, "stable_intervals": {control: [[low, high], ...]},
    "stable_width": {control: m/s}}`` plus each of the model's categorical outputs by name (the
    name of its code: Yeh & Chen's ``"strategy_case"``).
    """
    require_x64()
    base = spec.base_params()
    values = spec.model_info.as_dict(base)
    one = {n: np.array([float(values[n])]) for n in spec.varied}
    rows = _collect(spec, *_launch(spec, one, 1), 1, eigenvalues=False)  # its eigenvalues are not kept

    def num(x):
        return None if not np.isfinite(x) else float(x)

    model = spec.model_info
    out = {
        "design": {n: float(rows[paths.parameter(n)][0]) for n in model.parameter_names},
        "valid": int(rows[paths.valid][0]),
        "critical_speed": {n: num(rows[paths.critical_speed(n)][0]) for n in model.critical_speed_names},
        "stable_intervals": {
            c: [[float(a), float(b)] for a, b in rows[paths.stable_intervals(c)][0] if np.isfinite(a)]
            for c in model.controls
        },
        "stable_width": {c: num(rows[paths.stable_width(c)][0]) for c in model.controls},
    }
    for o in model.design_outputs:  # the model's categorical outputs, by name (Yeh & Chen: strategy_case)
        out[o.name] = o.codes[int(rows[paths.design_output(o.name)][0])]
    return out


def _launch(spec: SurveySpec, values: dict[str, np.ndarray], n: int):
    """Dispatch the chunk kernel on ``n`` designs padded to a chunk: ``(parameters, outputs)`` as
    device arrays, returned before XLA has finished computing them."""
    model = spec.model_info
    pad = spec.chunk - n
    # NumPy arrays, not jnp: every eager jnp call is a dispatch (~40 per chunk, 3.5 s of a
    # 512-chunk survey); the compiled kernel takes NumPy inputs as they are.
    varied = {name: np.pad(np.asarray(v, np.float64), (0, pad), mode="edge") for name, v in values.items()}
    base = {k: np.asarray(v, np.float64) for k, v in model.as_dict(spec.base_params()).items()}
    speeds = np.asarray(spec.speed_grid(), np.float64)
    if not varied:  # a survey of the base design alone: vmap needs one mapped leaf
        first = model.parameter_names[0]
        varied = {first: np.full(spec.chunk, base[first])}
    return call_exported(_dict_kernel_jit, varied, base, speeds, model=model,
                         consistent_fields=tuple(spec.consistent), opts=_opts(spec))  # fmt: skip


def _collect(spec: SurveySpec, p, out, n: int, *, eigenvalues: bool) -> dict[str, np.ndarray]:
    """``{dataset path: rows}`` of the first ``n`` designs of a launched chunk (waits for XLA to
    finish it); ``eigenvalues=False`` drops the eigenvalues even if the spec stores them."""
    model = spec.model_info
    valid = np.asarray(out["valid"])[:n]
    rows = {paths.parameter(name): np.asarray(p[name])[:n] for name in model.parameter_names}
    rows[paths.valid] = valid
    for name, v in out["design"]["critical_speed"].items():
        rows[paths.critical_speed(name)] = np.asarray(v)[:n]
    for o in model.design_outputs:
        rows[paths.design_output(o.name)] = np.asarray(out["design"][o.name])[:n]
    for q, by_param in out.get("gradient", {}).items():
        for name in spec.varied:  # only the varied parameters are differentiated (and stored)
            rows[paths.gradient(q, name)] = np.asarray(by_param[name])[:n]
    # Per-control copies: the chunk's own outputs are left as they are (collect twice, same rows).
    out = {**out, "controls": {c: dict(o) for c, o in out["controls"].items()}}
    for o in out["controls"].values():
        if "eigenvalues" in o:
            lam = np.array(o.pop("eigenvalues"))[:n]
            if eigenvalues:
                lam[valid != 0] = complex(np.nan, np.nan)
                o["max_real"] = lam[..., 0].real
                if spec.store.eigenvalues:
                    o["eigenvalues"] = lam
    for c, o in out["controls"].items():
        rows[paths.stable_intervals(c)] = np.asarray(o["stable_intervals"])[:n]
        rows[paths.stable_width(c)] = np.asarray(o["stable_width"])[:n]
        for key in BOUNDARY_KEYS:
            rows[paths.boundaries(c, key)] = np.asarray(o[f"boundary_{key}"])[:n]
        rows[paths.point_class(c)] = np.asarray(o["class"])[:n]
        if "max_real" in o:
            rows[paths.max_real(c)] = np.asarray(o["max_real"])[:n]
        if "eigenvalues" in o:
            rows[paths.eigenvalues(c)] = np.asarray(o["eigenvalues"])[:n]
        for inp, outs in o.get("gains", {}).items():
            for name, v in outs.items():
                rows[paths.gain(c, inp, name)] = np.asarray(v)[:n]
    return rows
