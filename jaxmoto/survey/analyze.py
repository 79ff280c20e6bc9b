r"""One design analysed completely: validity, critical speeds with their uncertainty, stable speed
intervals per control and mode tables (the computation behind ``python -m jaxmoto analyze``).

Designs (:func:`load_design`) come from a BicycleParameters file (benchmark ``.txt`` or YAML,
:func:`jaxmoto.whipple.read_bicycleparameters`, with its ``+/-`` standard uncertainties), a
TOML design, a survey TOML (its base design) or a built-in parameter set by name.  A TOML design::

    name = "my_bike"                  # optional (default: the file's stem)
    model = "whipple_meijaard_2007"   # a built-in model or an import path "package.module:MODEL"
    base = "meijaard_2007"            # optional: a parameter set of the model
    consistent = []                   # optional: derived parameters to recompute (Yeh & Chen)
    [overrides]
    c = 0.09
    [std]                             # optional: standard uncertainties, same units
    c = 0.005

Critical speeds and stable intervals come from the same engine as surveys
(:func:`jaxmoto.core.analysis.critical_speeds`, :func:`~jaxmoto.core.analysis.stable_intervals`).

Uncertainty, first order.  With independent parameters :math:`p_i` of standard uncertainty
:math:`\sigma_i`, a critical speed :math:`U_c(p)` has

.. math::  \sigma_{U_c}^2 \approx \textstyle\sum_i (\partial U_c / \partial p_i)^2 \sigma_i^2,

the exact gradient by ``jax.jacfwd`` of the critical speed (implicit-function theorem at the
boundary, :mod:`jaxmoto.core.analysis`).  First order means: ``U_c`` is replaced by its tangent
plane at the nominal design, so the result is right when ``U_c`` is close to linear over a few
sigma, i.e. ``sigma_Uc`` small against the distance to anything that changes the boundary's
nature.  It fails near a boundary that appears or disappears within the uncertainty: two
crossings that merge (the weave and capsize speeds meeting), a crossing leaving the speed range,
or a design near validity limits; there the gradient is large or undefined while the true
spread is bounded or bimodal, and some sampled designs have no critical speed at all.
``--monte-carlo N`` checks this: it samples N Gaussian designs, evaluates their critical speeds in
one vmapped call and reports the sample standard deviation and how many had no critical speed.
Parameters recomputed by ``consistent`` follow the others, in the gradients and in the samples: an
uncertainty given for one of them has no effect.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..core import analysis
from ..core.boundaries import find_boundaries
from ..core.modes import modes_of_matrices
from ..core.protocol import LinearModel
from ..whipple import WHIPPLE, read_bicycleparameters
from .exported import call_exported_program
from .registry import MODELS, get_model

__all__ = ["Design", "analyze_design", "builtin_sets", "default_speeds", "load_design", "monte_carlo_check"]

_DESIGN_KEYS = ("name", "model", "base", "consistent", "overrides", "std")


@dataclasses.dataclass(frozen=True)
class Design:
    """One design to analyse: its model, parameters ``p`` and standard uncertainties ``std``
    (``{name: sigma}``, SI units, only the nonzero ones)."""

    name: str
    source: str
    model: LinearModel
    p: Any
    std: dict[str, float] = dataclasses.field(default_factory=dict)
    consistent: tuple[str, ...] = ()


def builtin_sets() -> dict[str, LinearModel]:
    """Cited parameter sets of the built-in models by name (``weir_125cc``, ``meijaard_2007``)."""
    return {name: m for m in MODELS.values() for name in m.parameter_sets}


def _check_std(model: LinearModel, std: dict, where: str) -> dict[str, float]:
    out = {}
    for k, v in dict(std).items():
        if k not in model.parameters:
            raise ValueError(f"{where}: std.{k}: unknown parameter of {model.name}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{where}: std.{k} = {v!r} must be a finite number >= 0")
        if v > 0:
            out[k] = float(v)
    return out


def _from_toml(path: Path) -> Design:
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    std = data.pop("std", {})
    if "speeds" in data:  # a survey definition: its base design
        from .spec import SurveySpec

        spec = SurveySpec.from_dict(data)
        model = spec.model_info
        return Design(spec.name, str(path), model, spec.base_params(), _check_std(model, std, str(path)),
                      spec.consistent)  # fmt: skip
    unknown = [k for k in data if k not in _DESIGN_KEYS]
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {', '.join(unknown)}; a design TOML has {', '.join(_DESIGN_KEYS)} "
                         "(or is a survey definition with [speeds])")  # fmt: skip
    if "model" not in data:
        raise ValueError(f"{path}: missing key 'model' (a built-in model name or an import path)")
    model = get_model(data["model"])
    base = data.get("base", model.default_base)
    if base not in model.base_sets:
        raise ValueError(f"{path}: base: unknown parameter set {base!r} of {model.name}; "
                         f"known: {', '.join(model.base_sets)}")  # fmt: skip
    overrides = dict(data.get("overrides", {}))
    bad = [k for k in overrides if k not in model.parameters]
    if bad:
        raise ValueError(f"{path}: overrides: unknown parameter(s) {', '.join(bad)} of {model.name}")
    consistent = tuple(data.get("consistent", ()))
    p = model.base_sets[base](**{k: float(v) for k, v in overrides.items()})
    p = model.replace(p, {}, consistent)
    return Design(str(data.get("name", path.stem)), str(path), model, p, _check_std(model, std, str(path)), consistent)


def load_design(text: str) -> Design:
    """The design named by a command-line INPUT (module docstring): a file, else a built-in set.

    Parameters
    ----------
    text : str
        A path (``.toml``; a BicycleParameters ``.txt``/``.yml``/``.yaml`` or any other file) or
        the name of a built-in parameter set.
    """
    path = Path(text)
    if path.is_file():
        if path.suffix.lower() == ".toml":
            return _from_toml(path)
        p, unc = read_bicycleparameters(path, with_uncertainties=True)
        name = path.stem.removesuffix("Benchmark") or path.stem
        return Design(name, str(path), WHIPPLE, p, {k: v for k, v in unc.items() if v > 0})
    sets = builtin_sets()
    if text in sets:
        model = sets[text]
        return Design(text, "built-in", model, model.base_sets[text]())
    raise ValueError(f"no such file or built-in parameter set: {text} (built-in: {', '.join(sets)})")


def default_speeds(model: LinearModel) -> tuple[float, float, int]:
    """``(start, stop, count)`` searched when none is given: 0.5-10 m/s for the Whipple bicycle
    (BicycleParameters' range), 0.5-60 m/s otherwise, 200 speeds.

    Parameters
    ----------
    model : jaxmoto.LinearModel
        The design's model.
    """
    lo, hi = model.speed_range
    return float(lo), float(hi), 200


def _params(x, base, model, names, consistent):
    return model.replace(model.to_params(base), dict(zip(names, x, strict=True)), consistent)


def _critical(x, base, model, names, consistent, speed_range):
    out = analysis.critical_speeds(model, _params(x, base, model, names, consistent), speed_range)
    return jnp.stack([out[k] for k in model.critical_speed_names])


def _report(x, base, model, names, consistent, speed_range):
    """Validity, critical speeds and their Jacobian in ``x`` and stable intervals per control (the
    traced route of :func:`jaxmoto.core.analysis.stable_intervals`: Routh counts between the
    boundaries, as surveys classify) of one design.  One boundary search per control serves the
    speeds and the intervals (the search is most of the compiled program, and of loading it)."""
    lo, hi = (jnp.float64(v) for v in speed_range)

    def f(x):
        p = _params(x, base, model, names, consistent)
        controls, intervals = {}, []
        for c in model.controls:
            b = find_boundaries(model.charpoly_in_speed(p, c), lo, hi, support=model.charpoly_support(c))
            controls[c] = {"boundary_speed": b.speed, "boundary_kind": b.kind, "boundary_direction": b.direction}
            intervals.append(b.intervals)
        speeds = model.design_speeds(p, controls, lo, hi)["critical_speed"]
        out = jnp.stack([speeds[k] for k in model.critical_speed_names])
        return out, (out, model.validity(p), tuple(intervals))

    J, (value, code, intervals) = jax.jacfwd(f, has_aux=True)(x)
    return code, value, J, intervals


_STATIC = ("model", "names", "consistent", "speed_range")
# One program per model and speed range for the boundary work of analyze (tracing it is most of
# a command's time once the compiled program comes from the persistent cache).
_report_jit = jax.jit(_report, static_argnames=_STATIC)


def _mode_matrices(x, base, at, model, names, consistent):
    p = _params(x, base, model, names, consistent)
    return tuple(jax.vmap(lambda U, c=c: model.state_space(p, U, c)[0])(at) for c in model.controls)


_mode_matrices_jit = jax.jit(_mode_matrices, static_argnames=("model", "names", "consistent"))


def _critical_samples(X, base, model, names, consistent, speed_range):
    return jax.vmap(lambda x: _critical(x, base, model, names, consistent, speed_range))(X)


def _validity_samples(X, base, model, names, consistent):
    return jax.vmap(lambda x: model.validity(_params(x, base, model, names, consistent)))(X)


_critical_batch = jax.jit(_critical_samples, static_argnames=_STATIC)
_validity_batch = jax.jit(_validity_samples, static_argnames=("model", "names", "consistent"))


def _inputs(design: Design):
    """``(x0, base, names, sigma)``: every parameter is an input of the programs (one program per
    model, whatever is uncertain), ``sigma`` their standard uncertainties (0 where exact)."""
    model = design.model
    values = {k: float(v) for k, v in model.as_dict(design.p).items()}
    names = tuple(model.parameters)
    x0 = np.asarray([values[k] for k in names], dtype=np.float64)  # NumPy: no eager JAX op per value
    base = {k: np.float64(v) for k, v in values.items()}
    return x0, base, names, np.array([design.std.get(k, 0.0) for k in names])


def monte_carlo_check(design: Design, speed_range, n: int, *, seed: int = 0) -> dict:
    """Critical speeds of ``n`` designs drawn from independent Gaussians (the design's values and
    ``std``), in one vmapped call: the check of the first-order spread (module docstring).

    Parameters
    ----------
    design : Design
        The design with its ``std``.
    speed_range : (float, float)
        Speeds searched, m/s.
    n : int
        Number of designs drawn.
    seed : int
        Seed of the draws.

    Returns
    -------
    dict ``{"n", "valid", "mean": {name}, "std": {name}, "missing": {name: valid draws without it}}``
    (None where too few draws have the speed).
    """
    model = design.model
    x0, base, names, sigma = _inputs(design)
    X = jnp.asarray(np.asarray(x0)[None, :] + np.random.default_rng(seed).standard_normal((n, len(names))) * sigma)
    static = dict(model=model, names=names, consistent=design.consistent, speed_range=tuple(map(float, speed_range)))
    ok = np.asarray(_validity_batch(X, base, model=model, names=names, consistent=design.consistent)) == 0
    U = np.asarray(_critical_batch(X, base, **static))[ok]
    finite = np.isfinite(U)
    crit = model.critical_speed_names
    return {
        "n": int(n), "valid": int(ok.sum()),
        "mean": {k: float(np.mean(U[finite[:, i], i])) if finite[:, i].any() else None for i, k in enumerate(crit)},
        "std": {k: float(np.std(U[finite[:, i], i], ddof=1)) if finite[:, i].sum() > 1 else None
                for i, k in enumerate(crit)},
        "missing": {k: int((~finite[:, i]).sum()) for i, k in enumerate(crit)},
    }  # fmt: skip


def _mode_rows(model: LinearModel, matrices, at) -> dict[str, list[dict]]:
    rows: dict[str, list[dict]] = {f"{U:g}": [] for U in at}
    for control, A in zip(model.controls, matrices, strict=True):
        m = modes_of_matrices(model, A, np.asarray(at, dtype=float), control)
        for s, U in enumerate(at):
            for i, lam in enumerate(m.eigenvalues[s]):
                vec = m.eigenvectors[s, :, i]
                rows[f"{U:g}"].append({
                    "control": control,
                    "name": None if m.names is None else str(m.names[s, i]),
                    "eigenvalue": [float(lam.real), float(lam.imag)],
                    "frequency_hz": float(m.frequency_hz[s, i]),
                    "damping_ratio": _num(m.damping_ratio[s, i]),  # None for a zero eigenvalue
                    "time_to_double": _num(m.time_to_double[s, i]),
                    "time_to_halve": _num(m.time_to_halve[s, i]),
                    "eigenvector": {st: [float(abs(vec[j])), _degrees(vec[j])] for j, st in enumerate(m.states)},
                })  # fmt: skip
    return rows


def _degrees(z) -> float:
    """Phase of ``z`` in degrees in (-180, 180], with rounding noise about 0 and 180 removed."""
    deg = float(np.degrees(np.angle(z)))
    if abs(deg) < 1e-9:
        return 0.0
    return 180.0 if deg <= -180.0 + 1e-9 else deg


def _num(x) -> float | None:
    return float(x) if math.isfinite(float(x)) else None


def analyze_design(design: Design, speeds=None, at=(), *, monte_carlo: int = 0, seed: int = 0) -> dict:
    """Everything ``analyze`` reports for one design, as JSON-ready data (None for a missing speed).

    Parameters
    ----------
    design : Design
        The design.
    speeds : (start, stop, count), optional
        Speeds searched for boundaries, m/s (default :func:`default_speeds`); ``count`` is used by
        the figures only (boundaries are found without a grid).
    at : sequence of float
        Speeds of the mode tables, m/s.
    monte_carlo : int
        Gaussian designs sampled to check the first-order uncertainty (0: none).
    seed : int
        Seed of those samples.

    Returns
    -------
    dict with the keys of one entry of ``analyze --json``'s ``"designs"`` (``name``, ``source``,
    ``model``, ``valid``, ``critical_speeds``, ``critical_speed_std``, ``stable_intervals``,
    ``modes``, and ``monte_carlo`` when asked for), plus ``validity`` (the reason when invalid).
    """
    model = design.model
    lo, hi, _ = default_speeds(model) if speeds is None else speeds
    at = [float(u) for u in at]
    if not all(math.isfinite(u) and (u > 0 or (u == 0 and model.min_speed == "nonnegative")) for u in at):
        rule = ">= 0" if model.min_speed == "nonnegative" else "> 0"
        raise ValueError(f"--at speeds must be finite and {rule} m/s for {model.name}, got {at}")
    out = {"name": design.name, "source": design.source, "model": model.name}
    x0, base, names, sigma = _inputs(design)
    static = dict(model=model, names=names, consistent=design.consistent, speed_range=(float(lo), float(hi)))
    code, value, J, intervals = jax.device_get(
        call_exported_program("analyze", _report_jit, (x0, base), static, model=model)
    )
    if int(code) != 0:
        try:
            analysis.checked(model, design.p, need_control=False)
            reason = f"validity code {int(code)}"
        except ValueError as exc:
            reason = str(exc)
        return out | {"valid": False, "validity": reason, "critical_speeds": {}, "critical_speed_std": {},
                      "stable_intervals": {}, "modes": {}}  # fmt: skip
    crit = model.critical_speed_names
    with np.errstate(invalid="ignore"):
        std = np.sqrt(np.sum((np.where(sigma > 0, np.asarray(J), 0.0) * sigma) ** 2, axis=1))
    out |= {"valid": True, "critical_speeds": {k: _num(v) for k, v in zip(crit, value, strict=True)}}
    out["critical_speed_std"] = {k: (_num(s) if out["critical_speeds"][k] is not None else None)
                                 for k, s in zip(crit, std, strict=True)}  # fmt: skip
    if monte_carlo and design.std:
        out["monte_carlo"] = monte_carlo_check(design, (lo, hi), monte_carlo, seed=seed)
    out["stable_intervals"] = {c: [[float(a), float(b)] for a, b in np.asarray(iv) if np.isfinite(a)]
                               for c, iv in zip(model.controls, intervals, strict=True)}  # fmt: skip
    out["modes"] = {}
    if at:
        matrices = call_exported_program(
            "analyze-modes",
            _mode_matrices_jit,
            (x0, base, jnp.asarray(at)),
            dict(model=model, names=names, consistent=design.consistent),
            model=model,
        )
        out["modes"] = _mode_rows(model, jax.device_get(matrices), at)
    return out
