"""Single-point API for any model of the protocol: state matrix, eigenvalues, class, stability
boundaries, stable intervals and named critical speeds of one design.

Every function takes the :class:`jaxmoto.LinearModel` first, then one design ``p`` (the model's
parameter pytree, or a mapping ``name -> value``), checks it (float64, one design, physical:
a ``ValueError`` naming what is wrong) and calls a kernel jitted once here, at module level,
per model and control; :func:`critical_speeds` checks validity in the same program as the speeds,
whose compiled executable is kept across processes (:mod:`jaxmoto.core.programs`).
:func:`eigenvalues` takes a 1-D array of speeds as one compiled call.  The model-specific APIs
(:mod:`jaxmoto.yeh_chen`, :mod:`jaxmoto.whipple`)
are thin wrappers over these, so boundaries and critical speeds have one route for every model:
the characteristic polynomial in lambda and U (:meth:`LinearModel.charpoly_in_speed`), whose
boundary polynomials' roots are isolated in the whole speed range, refined by bracketed Newton
and checked by the Routh count (:func:`jaxmoto.core.boundaries.find_boundaries`).

Eigenvalues come from LAPACK (``jnp.linalg.eigvals``) in their own small jitted programs, never
inside a loop (see :mod:`jaxmoto.core.linalg`); classes follow the tolerances of
:mod:`jaxmoto.core.stability`.

Derivatives.  Everything that returns floats is differentiable in the parameters with JAX
(``jax.grad``, ``jax.jacfwd``, ``jax.vmap`` of either), for every model:

* :func:`state_matrix` directly, and :func:`eigenvalues` by ``jnp.linalg.eig``'s JVP
  (``d lambda_i = w_i^H dA v_i / (w_i^H v_i)``), which holds for *distinct* eigenvalues only: at
  a repeated eigenvalue (a real pair about to turn complex, say) there is no derivative and the
  result is inf or NaN.  LAPACK's eigenvalue routine has no GPU derivative either.
* :func:`stability_boundaries`, :func:`stable_intervals` and :func:`critical_speeds` by the
  implicit-function theorem at each boundary (:func:`jaxmoto.core.boundaries.find_boundaries`),
  never through the refinement iterations.  Under a transformation (any parameter is a tracer:
  :func:`jaxmoto._checks.is_traced`) these functions skip the host-side validity check and
  conversion to Python floats and return JAX arrays instead: ``stability_boundaries`` the
  ``(speed, kind, direction)`` arrays of :func:`~jaxmoto.core.boundaries.boundaries_from_poly`
  (length ``MAX_BOUNDARIES``, NaN speed in unused slots), ``stable_intervals`` a
  ``(MAX_INTERVALS, 2)`` array of ``(low, high)`` rows, stable ones first in increasing speed,
  NaN-padded (classified by the Routh count between boundaries, as surveys do), and
  ``critical_speeds`` a dict of scalar arrays.  Where a boundary does not exist the value is NaN
  and so is its derivative: for a critical speed in forward and reverse mode; for the slots of
  the arrays in forward mode (in reverse mode an empty slot contributes 0, so that the gradient
  of an existing boundary is never poisoned by the empty ones).  An interval end at an end of
  ``speed_range`` has derivative 0.  Check validity with ``model.validity`` under transformations.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import as_float64, is_traced, require_one_design
from .boundaries import boundaries_from_poly, find_boundaries
from .programs import call_compiled
from .protocol import LinearModel, model_of, speed_ok
from .stability import (
    Boundary,
    StabilityClass,
    boundaries_to_list,
    check_range,
    class_from_counts,
    counts_from_eigenvalues,
    intervals_between,
    sorted_eigenvalues,
)
from .validity import Validity

__all__ = ["check_valid", "checked", "classify", "critical_speeds", "eigenvalues", "model_first", "speed_limits",
           "stability_boundaries", "stable_intervals", "state_matrix", "validity"]  # fmt: skip


def _state(p, U, model, control):
    return model.state_space(p, U, control)[0]


def _eig(p, U, model, control):
    return sorted_eigenvalues(_state(p, U, model, control))


def _classify(p, U, model, control):
    return class_from_counts(*counts_from_eigenvalues(_eig(p, U, model, control)))


def _boundaries(p, lohi, model, control):
    Q = model.charpoly_in_speed(p, control)
    return boundaries_from_poly(Q, lohi[0], lohi[1], support=model.charpoly_support(control))


def _intervals(p, lohi, model, control):
    Q = model.charpoly_in_speed(p, control)
    return find_boundaries(Q, lohi[0], lohi[1], support=model.charpoly_support(control)).intervals


def _design_speeds(p, lohi, model):
    controls = {}
    for c in model.controls:
        speed, kind, direction = _boundaries(p, lohi, model, c)
        controls[c] = {"boundary_speed": speed, "boundary_kind": kind, "boundary_direction": direction}
    return model.design_speeds(p, controls, lohi[0], lohi[1])["critical_speed"]


def _eigs(p, speeds, model, control):
    return jax.vmap(lambda U: _eig(p, U, model, control))(speeds)


def _validity_batch(values, model):
    return jax.vmap(lambda v: model.validity(model.to_params(v)))(values)


_validity_batch_jit = jax.jit(_validity_batch, static_argnames="model")


def _checked_design_speeds(p, lohi, model):
    return model.validity(p), _design_speeds(p, lohi, model)


_eigs_jit = jax.jit(_eigs, static_argnames=("model", "control"))
_checked_design_speeds_jit = jax.jit(_checked_design_speeds, static_argnames="model")
_state_jit = jax.jit(_state, static_argnames=("model", "control"))
_eig_jit = jax.jit(_eig, static_argnames=("model", "control"))
_classify_jit = jax.jit(_classify, static_argnames=("model", "control"))
_boundaries_jit = jax.jit(_boundaries, static_argnames=("model", "control"))
_intervals_jit = jax.jit(_intervals, static_argnames=("model", "control"))
_design_speeds_jit = jax.jit(_design_speeds, static_argnames="model")


def _is_traced(model, p) -> bool:
    """Whether any parameter of ``p`` is a tracer (under grad, jvp, vmap or jit)."""
    return any(is_traced(x) for x in model.as_dict(p).values())


@jax.custom_jvp
def _nan_tangent_where_nan(x):
    """``x`` unchanged; its forward-mode tangent is NaN where ``x`` is NaN (an empty slot), by a
    select, so that in reverse mode those entries still contribute 0."""
    return x


@_nan_tangent_where_nan.defjvp
def _nan_tangent_where_nan_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return x, jnp.where(jnp.isnan(x), jnp.nan, dx)


def _nan_with_nan_derivative(model, p, x):
    """``x`` plus ``c * (sum of the parameters)`` with ``c = 0`` where ``x`` is finite (the value
    and derivative unchanged, bit for bit) and NaN where it is NaN: so the derivative of a
    quantity that does not exist is NaN in reverse mode too (a plain ``where(..., nan)`` has
    derivative 0).  A product, not a select: a select would send the zero cotangent of its
    unused branch through the NaN."""
    anchor = sum(jnp.sum(v) for v in model.as_dict(p).values())
    c = jnp.where(jnp.isnan(jax.lax.stop_gradient(x)), jnp.nan, 0.0)
    return x + c * anchor


def model_first(f):
    """Let ``f(model, p, ...)`` also be called ``f(p, ...)`` where ``p``'s type names its model
    (:func:`jaxmoto.core.protocol.model_of`), or ``f(p, ..., model=model)``: the model is the first
    argument, and may be left out."""

    @functools.wraps(f)
    def wrapper(*args, **kwargs):
        if args and isinstance(args[0], LinearModel):
            return f(*args, **kwargs)
        if "model" in kwargs:  # f(p, ..., model=M)
            return f(kwargs.pop("model"), *args, **kwargs)
        if not args and "p" not in kwargs:
            raise TypeError(f"{f.__name__}() needs a design p (and its model, unless p names it)")
        return f(model_of(args[0] if args else kwargs["p"]), *args, **kwargs)

    return wrapper


def speed_limits(model: LinearModel, speed_range) -> tuple[float, float]:
    """``(low, high)`` m/s of ``speed_range``, the model's own (:attr:`LinearModel.speed_range`)
    if None; a ``ValueError`` unless ``0 < low < high``.

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model.
    speed_range : (float, float) or None
        Speeds, m/s.
    """
    return check_range(model.speed_range if speed_range is None else speed_range)


def _control(model: LinearModel, control):
    if control is None:
        if len(model.controls) == 1:
            return model.controls[0]
        raise ValueError(f"{model.name} has the controls {', '.join(map(repr, model.controls))}: give one")
    if control not in model.controls:
        raise ValueError(f"unknown control {control!r} of {model.name}; expected one of "
                         f"{', '.join(map(repr, model.controls))}")  # fmt: skip
    return control


def checked(model: LinearModel, p, U=None, control=None, *, need_control: bool = True, validity: bool = True,
            speeds: bool = False):  # fmt: skip
    """``(p, U, control)`` after the checks of the single-point API (see the module docstring).

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model.
    p : pytree or mapping
        One design: the model's parameter pytree or ``{name: value}`` (SI units).
    U : float, optional
        Forward speed, m/s.
    control : str, optional
        A control of the model (may be left out if it has only one).
    need_control : bool
        Whether to resolve ``control`` (False for per-design functions).
    validity : bool
        Whether to run the validity program (False where the caller's own program returns the
        validity code, as :func:`critical_speeds`'s does).
    speeds : bool
        Whether ``U`` may be a 1-D array of speeds (every one checked).
    """
    if not isinstance(model, LinearModel):
        raise TypeError(f"model must be a jaxmoto.LinearModel, got {type(model).__name__}")
    try:
        values = model.as_dict(p)
    except (TypeError, AttributeError, ValueError):
        raise TypeError(f"p must be a {model.name} design (its parameter pytree or a mapping name -> value), "
                        f"got {type(p).__name__}") from None  # fmt: skip
    unknown = [k for k in values if k not in model.parameters]
    missing = [k for k in model.parameters if k not in values]
    if unknown or missing:
        raise TypeError(f"{model.name}: " + "; ".join(
            ([f"unknown parameter name(s) {', '.join(map(repr, unknown))}"] if unknown else [])
            + ([f"missing {', '.join(map(repr, missing))}"] if missing else [])))  # fmt: skip
    values = {k: as_float64(v, f"p.{k}") for k, v in values.items()}
    p = model.to_params(values)
    if not any(is_traced(x) for x in values.values()):
        require_one_design(values)
        code = int(_validity_batch_jit({k: v.reshape(1) for k, v in values.items()}, model=model)[0]) if validity else 0
        if code != 0:
            raise ValueError(f"non-physical input: {_describe(model, p, code)}")
    if U is not None:
        U = as_float64(U, "U")
        if not is_traced(U):
            if jnp.ndim(U) != 0 and not (speeds and jnp.ndim(U) == 1):
                what = "a scalar or a 1-D array of speeds" if speeds else "a scalar; use jax.vmap for batches"
                raise ValueError(f"one speed expected ({what}), got shape {U.shape}")
            if not bool(jnp.all(speed_ok(model, U))):
                raise _speed_error(model, float(U) if jnp.ndim(U) == 0 else np.asarray(U))
    return p, U, (_control(model, control) if need_control else None)


def _speed_error(model: LinearModel, shown) -> ValueError:
    """The error of a speed outside the model's (:func:`~jaxmoto.core.protocol.speed_ok`)."""
    rule = ">= 0" if model.min_speed == "nonnegative" else "> 0"
    return ValueError(f"non-physical input: forward speed U = {shown} m/s must be finite and {rule}")


def _describe(model, p, code) -> str:
    if code == Validity.EQUATIONS_UNDEFINED:
        return model.describe_undefined(p)
    if model.reason_codes is not None and model.reason_codes.describe is not None:
        return model.reason_codes.describe(p, code)
    from .protocol import check_values

    try:
        check_values(model, model.as_dict(p))
    except ValueError as exc:
        return str(exc)
    return f"{Validity(code).name.lower().replace('_', ' ')} (the mass matrix M is not positive definite)"


@model_first
def state_matrix(model: LinearModel, p, U, control=None):
    """State matrix ``A = M^-1 sum_k U^k A_k`` of one design at speed ``U`` (m/s), (n, n) float64.

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model; may be left out when ``p`` is a parameter pytree that names it
        (``f(p, ...)``: :func:`jaxmoto.core.protocol.model_of`).
    p : pytree or mapping
        One design.
    U : float
        Forward speed, m/s.
    control : str, optional
        A control of the model (may be left out if it has only one).
    """
    p, U, control = checked(model, p, U, control)
    return _state_jit(p, U, model=model, control=control)


@model_first
def eigenvalues(model: LinearModel, p, U, control=None):
    """Eigenvalues (1/s, complex128) of :func:`state_matrix`, sorted by decreasing real part.

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model; may be left out when ``p`` is a parameter pytree that names it
        (``f(p, ...)``: :func:`jaxmoto.core.protocol.model_of`).
    p : pytree or mapping
        One design.
    U : float or 1-D array
        Forward speed(s), m/s; an array is one compiled call for every speed.
    control : str, optional
        A control of the model.

    Returns
    -------
    (n,) complex128 array, or (len(U), n) for an array of speeds.
    """
    p, U, control = checked(model, p, U, control, speeds=True)
    if jnp.ndim(U) == 1:
        return _eigs_jit(p, U, model=model, control=control)
    return _eig_jit(p, U, model=model, control=control)


@model_first
def classify(model: LinearModel, p, U, control=None) -> StabilityClass:
    """:class:`jaxmoto.StabilityClass` of one (design, speed, control) point.

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model; may be left out when ``p`` is a parameter pytree that names it
        (``f(p, ...)``: :func:`jaxmoto.core.protocol.model_of`).
    p : pytree or mapping
        One design.
    U : float
        Forward speed, m/s.
    control : str, optional
        A control of the model.
    """
    p, U, control = checked(model, p, U, control)
    return StabilityClass(int(_classify_jit(p, U, model=model, control=control)))


@model_first
def stability_boundaries(model: LinearModel, p, control=None, speed_range=None) -> list[Boundary]:
    """Every stability boundary of one design and control within ``speed_range``.

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model; may be left out when ``p`` is a parameter pytree that names it
        (``f(p, ...)``: :func:`jaxmoto.core.protocol.model_of`).
    p : pytree or mapping
        One design.
    control : str, optional
        A control of the model.
    speed_range : (float, float), optional
        Speeds searched, m/s (default the model's :attr:`~LinearModel.speed_range`).

    Returns
    -------
    list of :class:`jaxmoto.Boundary`, in increasing speed; under a JAX transformation the
    arrays ``(speed, kind, direction)`` instead (module docstring: Derivatives).
    """
    p, _, control = checked(model, p, None, control)
    lohi = jnp.asarray(speed_limits(model, speed_range))
    if _is_traced(model, p):
        return _boundaries_jit(p, lohi, model=model, control=control)
    return boundaries_to_list(*_boundaries_jit(p, lohi, model=model, control=control))


@model_first
def stable_intervals(model: LinearModel, p, control=None, speed_range=None):
    """Speed intervals ``[(low, high), ...]`` (m/s) within ``speed_range`` where ``control`` is stable.

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model; may be left out when ``p`` is a parameter pytree that names it
        (``f(p, ...)``: :func:`jaxmoto.core.protocol.model_of`).
    p : pytree or mapping
        One design.
    control : str, optional
        A control of the model.
    speed_range : (float, float), optional
        Speeds searched, m/s (default the model's); an interval touching an end of the range is
        cut there.

    Returns
    -------
    list of (float, float); under a JAX transformation a ``(MAX_INTERVALS, 2)`` array, NaN-padded
    (module docstring: Derivatives).
    """
    p, _, control = checked(model, p, None, control)
    lo, hi = speed_limits(model, speed_range)
    lohi = jnp.asarray((lo, hi))
    if _is_traced(model, p):
        return _nan_tangent_where_nan(_intervals_jit(p, lohi, model=model, control=control))
    bounds = boundaries_to_list(*_boundaries_jit(p, lohi, model=model, control=control))

    def stable(U):
        return int(_classify_jit(p, jnp.float64(U), model=model, control=control)) == StabilityClass.STABLE

    return intervals_between(bounds, lo, hi, stable)


@model_first
def critical_speeds(model: LinearModel, p, speed_range=None) -> dict[str, float]:
    """The model's named critical speeds (m/s) of one design; NaN where none lies in ``speed_range``.

    What each name means is the model's (:attr:`LinearModel.critical_speed_docs`): the lowest
    boundary of a kind for a model of the protocol, or its own extras (Yeh & Chen's closed forms).

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model; may be left out when ``p`` is a parameter pytree that names it
        (``f(p, ...)``: :func:`jaxmoto.core.protocol.model_of`).
    p : pytree or mapping
        One design.
    speed_range : (float, float), optional
        Speeds searched, m/s (default the model's).

    Returns
    -------
    dict name -> float; under a JAX transformation name -> scalar array, whose derivative is NaN
    where the speed is (module docstring: Derivatives).
    """
    p, _, _ = checked(model, p, need_control=False, validity=False)
    lohi = jnp.asarray(speed_limits(model, speed_range))
    if _is_traced(model, p):
        out = _design_speeds_jit(p, lohi, model=model)
        return {k: _nan_with_nan_derivative(model, p, out[k]) for k in model.critical_speed_names}
    # One program for the validity check and the speeds, kept across processes (core.programs).
    code, out = jax.device_get(call_compiled("critical-speeds", _checked_design_speeds_jit, (p, lohi),
                                             {"model": model}, model=model))  # fmt: skip
    if int(code) != 0:
        raise ValueError(f"non-physical input: {_describe(model, p, int(code))}")
    return {k: (float(out[k]) if math.isfinite(float(out[k])) else math.nan) for k in model.critical_speed_names}


def _with_speed_codes(model: LinearModel, code, U):
    """Add the speed's reason codes (non-finite, outside the model's speeds) to valid entries of ``code``."""
    U = jnp.asarray(U)
    code = jnp.broadcast_to(code, jnp.broadcast_shapes(jnp.shape(code), U.shape))
    code = jnp.where((code == 0) & ~jnp.isfinite(U), jnp.int8(Validity.NONFINITE), code)
    return jnp.where((code == 0) & ~speed_ok(model, U), jnp.int8(Validity.NONPOSITIVE_SPEED), code)


@model_first
def validity(model: LinearModel, p, U=None):
    """:class:`jaxmoto.Validity` code of each design (and speed): 0 valid, else the reason.

    The model's rules (:meth:`LinearModel.validity`: finite values, parameter domains, a positive
    definite mass matrix, the model's own reason codes, and ``EQUATIONS_UNDEFINED`` where the
    descriptor is not finite), then the speed's: ``NONFINITE``, or ``NONPOSITIVE_SPEED`` below the
    model's lowest speed (U > 0, or U >= 0 for a model with ``min_speed="nonnegative"``).

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model (may be left out when ``p`` names it: ``validity(p)``).
    p : pytree or mapping
        Design(s); leaves may be arrays (broadcast together).
    U : float or array, optional
        Forward speed(s), m/s.

    Returns
    -------
    int8 array of codes broadcast over the parameter leaves (and ``U``); works under jit and vmap.
    Use :func:`check_valid` to raise instead.
    """
    values = {k: as_float64(v, f"p.{k}") for k, v in model.as_dict(p).items()}
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in values.values()))
    flat = {k: jnp.broadcast_to(v, shape).reshape(-1) for k, v in values.items()}
    codes = _validity_batch_jit(flat, model=model).reshape(shape)
    return codes if U is None else _with_speed_codes(model, codes, as_float64(U, "U"))


@model_first
def check_valid(model: LinearModel, p, U=None) -> None:
    """Raise ``ValueError`` naming what is wrong if a design of ``p`` (or a speed ``U``) is not
    valid (:func:`validity`); nothing for traced values (inside jit or vmap: use :func:`validity`).

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The model (may be left out when ``p`` names it).
    p : pytree or mapping
        Design(s) to check.
    U : float or array, optional
        Forward speed(s), m/s.
    """
    values = model.as_dict(p)
    if any(is_traced(v) for v in values.values()) or is_traced(U):
        return
    codes = np.asarray(validity(model, p)).reshape(-1)  # the designs first, then the speeds
    bad = np.flatnonzero(codes != 0)
    if bad.size:
        i = int(bad[0])
        shape = np.broadcast_shapes(*(np.shape(v) for v in values.values()))
        design = {k: np.float64(np.broadcast_to(np.asarray(v, np.float64), shape).reshape(-1)[i])
                  for k, v in values.items()}  # fmt: skip
        raise ValueError(f"non-physical input: {_describe(model, model.to_params(design), int(codes[i]))}")
    if U is not None:
        u = np.asarray(as_float64(U, "U")).reshape(-1)
        wrong = u[~np.asarray(speed_ok(model, u))]
        if wrong.size:
            raise _speed_error(model, float(wrong[0]))
