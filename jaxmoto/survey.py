"""Survey definitions and their chunked, vmapped execution.

A :class:`SurveySpec` says which model to run, from which base parameter set, which
parameters vary and how (a full grid, or Sobol / Latin-hypercube / uniform random samples with a
seed, via :mod:`scipy.stats.qmc`), over which speeds, and what to store.  It is a frozen
dataclass that survey scripts build directly or load from TOML (:meth:`SurveySpec.from_toml`)::

    name = "rake_trail"
    model = "yeh_chen_1990"          # or "whipple_meijaard_2007"
    base = "weir_125cc"              # optional: the model's cited parameter set
    consistent = ["H", "j", "Z1"]    # recompute these from the varied parameters
    chunk = 256                      # optional: designs per chunk (memory is bounded by it)
    [overrides]
    B = 1.5
    [speeds]
    start = 1.0
    stop = 40.0
    count = 200
    [sampling]
    method = "sobol"                 # grid | sobol | lhs | uniform
    count = 4096                     # designs (grid: the product of the per-axis counts)
    seed = 7
    [parameters]
    eps = { min = 0.35, max = 0.60 } # grid: count = N per axis, or values = [...]
    t = { min = 0.04, max = 0.12 }
    [store]
    eigenvalues = true               # also stores max_real
    max_real = false
    gains = false
    [rerun]
    map = ["eps", "t"]               # two grid axes for the stability-region images
    root_loci = [0]                  # designs whose root loci are logged

Unknown keys, unknown parameter names, empty or inverted ranges are a :class:`SpecError`
naming the key.  Designs are a deterministic function of the spec and the design index (Sobol
by ``fast_forward``, uniform by per-block seeds), so any chunk can be recomputed alone: that is
what makes ``--resume`` and distributed execution give identical results.

Execution: the designs of one chunk (``chunk`` designs; the last chunk padded and masked) are
vmapped through the model's design kernel (:mod:`jaxmoto.models`) and jit-compiled once per
survey; results go to HDF5 chunk by chunk (:mod:`jaxmoto.store`).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import signal
import threading
import time
import tomllib
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ._checks import configure_jax, require_x64
from .linear import LinearModel
from .models import SurveyModel, design_kernel, get_model, model_path

__all__ = [
    "SpecError",
    "SurveyInterrupted",
    "SurveySpec",
    "base_design_results",
    "compute_chunk",
    "design_values",
    "run_survey",
]

METHODS = ("grid", "sobol", "lhs", "uniform")
#: Designs per random-number block of the "uniform" method (independent of the chunk size).
UNIFORM_BLOCK = 4096
DEFAULT_CHUNK = 256


#: Signals after which a survey stops once the chunks in flight are written (SIGTERM is what a
#: cluster scheduler sends before it kills a job).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class SpecError(ValueError):
    """An invalid survey definition; the message names the offending key."""


class SurveyInterrupted(KeyboardInterrupt):
    """A survey stopped by a signal (:data:`STOP_SIGNALS`) with every chunk it computed written.

    Attributes: ``path`` (the resumable file), ``chunks_left`` and ``n_chunks``, ``signum``;
    :attr:`exit_status` is the shell's convention for death by that signal (130 after SIGINT,
    143 after SIGTERM), which the CLI returns so that scripts and schedulers see the stop.
    """

    def __init__(self, path, chunks_left: int, n_chunks: int, signum: int):
        self.path, self.chunks_left, self.n_chunks, self.signum = Path(path), chunks_left, n_chunks, int(signum)
        super().__init__(f"interrupted by {signal.Signals(self.signum).name}: {chunks_left} of {n_chunks} chunks "
                         f"left in {self.path}, which is consistent and resumable")  # fmt: skip

    @property
    def exit_status(self) -> int:
        return 128 + self.signum


@dataclasses.dataclass(frozen=True)
class Axis:
    """How one parameter varies: a range [min, max] (with ``count`` points for a grid) or values."""

    name: str
    min: float | None = None
    max: float | None = None
    count: int | None = None
    values: tuple[float, ...] | None = None

    def grid_values(self) -> np.ndarray:
        if self.values is not None:
            return np.asarray(self.values, dtype=np.float64)
        return np.linspace(self.min, self.max, self.count)


@dataclasses.dataclass(frozen=True)
class Speeds:
    """Speed grid: ``count`` speeds from ``start`` to ``stop`` m/s inclusive.

    Stability boundaries are bracketed on the stored grid if its spacing is at most
    ``bracket_step`` m/s, else on a grid that fine (crossings closer together than the bracket
    spacing are not separated), then refined by regula falsi with a bisection fallback.
    """

    start: float
    stop: float
    count: int
    bracket_step: float = 0.25


@dataclasses.dataclass(frozen=True)
class Sampling:
    method: str = "grid"
    count: int | None = None
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class Store:
    """Optional per-point outputs (classes are always stored)."""

    eigenvalues: bool = False
    max_real: bool = False
    gains: bool = False


@dataclasses.dataclass(frozen=True)
class RerunOptions:
    map: tuple[str, str] | None = None
    root_loci: tuple[int, ...] = (0,)


@dataclasses.dataclass(frozen=True)
class SurveySpec:
    """A whole survey definition (see the module docstring for the TOML form)."""

    name: str
    model: str | LinearModel  #: a built-in name, an import path "package.module:MODEL", or the model
    speeds: Speeds
    parameters: tuple[Axis, ...] = ()
    sampling: Sampling = Sampling()
    base: str | None = None
    overrides: tuple[tuple[str, float], ...] = ()
    consistent: tuple[str, ...] = ()
    store: Store = Store()
    chunk: int = DEFAULT_CHUNK
    rerun: RerunOptions = RerunOptions()

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path) -> SurveySpec:
        """Load and validate a TOML survey definition."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise SpecError(f"{path}: not valid TOML: {exc}") from None
        return cls.from_dict(data)

    @classmethod
    def from_dict(cls, data: dict) -> SurveySpec:
        """Build and validate from the TOML structure (nested dicts)."""
        data = dict(data)
        top = {"name", "model", "base", "consistent", "chunk", "overrides", "speeds", "sampling",
               "parameters", "store", "rerun"}  # fmt: skip
        _unknown(data, top, "")
        for key in ("name", "model", "speeds"):
            if key not in data:
                raise SpecError(f"survey spec is missing the required key {key!r}")
        speeds = _table(data, "speeds", {"start", "stop", "count", "bracket_step"})
        sampling = _table(data, "sampling", {"method", "count", "seed"})
        store = _table(data, "store", {"eigenvalues", "max_real", "gains"})
        rerun = _table(data, "rerun", {"map", "root_loci"})
        params = data.get("parameters", {})
        if not isinstance(params, dict):
            raise SpecError("'parameters' must be a table of parameter = {min, max[, count]} or {values}")
        axes = []
        for name, ax in params.items():
            if not isinstance(ax, dict):
                raise SpecError(f"parameters.{name} must be a table such as {{ min = 0.1, max = 0.2 }}")
            _unknown(ax, {"min", "max", "count", "values"}, f"parameters.{name}.")
            values = ax.get("values")
            axes.append(Axis(name, _num(ax, "min", f"parameters.{name}"), _num(ax, "max", f"parameters.{name}"),
                             _int(ax, "count", f"parameters.{name}"),
                             None if values is None else tuple(float(v) for v in values)))  # fmt: skip
        overrides = data.get("overrides", {})
        if not isinstance(overrides, dict):
            raise SpecError("'overrides' must be a table of parameter = value")
        spec = cls(
            name=_str(data, "name"),
            model=_str(data, "model"),
            base=data.get("base") or _default_base(data["model"]),
            speeds=Speeds(
                _num(speeds, "start", "speeds"),
                _num(speeds, "stop", "speeds"),
                _int(speeds, "count", "speeds"),
                _default(_num(speeds, "bracket_step", "speeds"), 0.25),
            ),
            parameters=tuple(axes),
            sampling=Sampling(
                sampling.get("method", "grid"),
                _int(sampling, "count", "sampling"),
                _int(sampling, "seed", "sampling") or 0,
            ),
            overrides=tuple(sorted((k, _num(overrides, k, "overrides")) for k in overrides)),
            consistent=tuple(data.get("consistent", ())),
            store=Store(**{k: _bool(store, k, "store") for k in store}),
            chunk=_default(_int(data, "chunk", ""), DEFAULT_CHUNK),
            rerun=RerunOptions(
                tuple(rerun["map"]) if "map" in rerun else None,
                tuple(int(i) for i in rerun.get("root_loci", (0,))),
            ),
        )
        spec.validate()
        return spec

    def replace(self, **changes) -> SurveySpec:
        """A validated copy with some fields changed."""
        spec = dataclasses.replace(self, **changes)
        spec.validate()
        return spec

    def to_dict(self) -> dict:
        """The TOML structure (round-trips through :meth:`from_dict`)."""
        d = {
            "name": self.name,
            "model": model_path(self.model),
            "base": self.base_name,
            "consistent": list(self.consistent),
            "chunk": self.chunk,
            "overrides": dict(self.overrides),
            "speeds": dataclasses.asdict(self.speeds),
            "sampling": {k: v for k, v in dataclasses.asdict(self.sampling).items() if v is not None},
            "parameters": {
                a.name: {k: (list(v) if k == "values" else v) for k, v in dataclasses.asdict(a).items()
                         if k != "name" and v is not None}
                for a in self.parameters
            },
            "store": dataclasses.asdict(self.store),
            "rerun": {"root_loci": list(self.rerun.root_loci)},
        }  # fmt: skip
        if self.rerun.map:
            d["rerun"]["map"] = list(self.rerun.map)
        return d

    def to_json(self) -> str:
        """JSON of :meth:`to_dict` (stored in the HDF5 file).  Key order is kept, not sorted:
        the order of ``parameters`` is the order of the grid axes."""
        return json.dumps(self.to_dict())

    # -- derived -----------------------------------------------------------------------
    @property
    def model_info(self) -> SurveyModel:
        return get_model(self.model)

    @property
    def base_name(self) -> str:
        return self.base or self.model_info.default_base

    @property
    def varied(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.parameters)

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(len(a.grid_values()) for a in self.parameters)

    @property
    def n_designs(self) -> int:
        if self.sampling.method == "grid":
            return int(np.prod(self.grid_shape, dtype=np.int64)) if self.parameters else 1
        return int(self.sampling.count)

    @property
    def n_chunks(self) -> int:
        return math.ceil(self.n_designs / self.chunk)

    @property
    def n_points(self) -> int:
        return self.n_designs * self.speeds.count

    def speed_grid(self) -> np.ndarray:
        return np.linspace(self.speeds.start, self.speeds.stop, self.speeds.count)

    def bracket_grid(self) -> np.ndarray | None:
        """Grid on which boundaries are bracketed: the stored grid if its spacing is at most
        ``speeds.bracket_step`` (``None`` is returned: its counts are reused), else a finer one."""
        s = self.speeds
        if (s.stop - s.start) / (s.count - 1) <= s.bracket_step * (1 + 1e-12):
            return None
        return np.linspace(s.start, s.stop, math.ceil((s.stop - s.start) / s.bracket_step) + 1)

    def base_params(self):
        """The base parameter set with the overrides applied (and made consistent)."""
        model = self.model_info
        p = model.base_sets[self.base_name](**dict(self.overrides))
        if self.consistent:
            p = model.make_consistent(p, self.consistent)
        return p

    # -- validation --------------------------------------------------------------------
    def validate(self) -> None:
        """Raise :class:`SpecError` naming the first offending key."""
        if not self.name or not all(c.isalnum() or c in "-_." for c in self.name):
            raise SpecError(f"name must be a non-empty identifier (letters, digits, - _ .), got {self.name!r}")
        try:
            model = get_model(self.model)
        except ValueError as exc:
            raise SpecError(f"model: {exc}") from None
        names = set(model.parameter_names)
        infos = {i.name: i for i in model.parameter_info}
        if self.base is not None and self.base not in model.base_sets:
            raise SpecError(f"base: unknown parameter set {self.base!r} for {model.name}; "
                            f"known: {', '.join(model.base_sets)}")  # fmt: skip
        for k, _ in self.overrides:
            if k not in names:
                raise SpecError(f"overrides.{k}: unknown parameter of {model.name}")
        for f in self.consistent:
            if f not in model.consistent_fields:
                raise SpecError(f"consistent: cannot recompute {f!r} for {model.name}; "
                                f"allowed: {list(model.consistent_fields)}")  # fmt: skip
        s = self.speeds
        if not (math.isfinite(s.start) and math.isfinite(s.stop) and 0 < s.start < s.stop):
            raise SpecError(f"speeds: need 0 < start < stop, got start = {s.start}, stop = {s.stop}")
        if s.count is None or s.count < 2:
            raise SpecError(f"speeds.count must be >= 2, got {s.count}")
        if not (math.isfinite(s.bracket_step) and s.bracket_step > 0):
            raise SpecError(f"speeds.bracket_step must be > 0 m/s, got {s.bracket_step}")
        m = self.sampling.method
        if m not in METHODS:
            raise SpecError(f"sampling.method: unknown {m!r}; expected one of {', '.join(METHODS)}")
        seen = set()
        for a in self.parameters:
            key = f"parameters.{a.name}"
            if a.name not in names:
                raise SpecError(f"{key}: unknown parameter of {model.name}")
            if a.name in seen:
                raise SpecError(f"{key}: given twice")
            seen.add(a.name)
            if a.name in dict(self.overrides):
                raise SpecError(f"{key}: also in overrides; a parameter either varies or is fixed")
            if a.name in self.consistent:
                raise SpecError(f"{key}: is recomputed by 'consistent', so it cannot vary")
            if a.values is not None:
                if m != "grid":
                    raise SpecError(f"{key}.values: only a grid can list values; {m} sampling needs min and max")
                if a.min is not None or a.max is not None or a.count is not None:
                    raise SpecError(f"{key}: give either values or min/max[/count], not both")
                if len(a.values) == 0 or not all(math.isfinite(v) for v in a.values):
                    raise SpecError(f"{key}.values: must be a non-empty list of finite numbers")
                _check_domain(key, infos[a.name], {f"values[{i}]": v for i, v in enumerate(a.values)})
                continue
            if a.min is None or a.max is None:
                raise SpecError(f"{key}: needs min and max (or values for a grid)")
            if not (math.isfinite(a.min) and math.isfinite(a.max)):
                raise SpecError(f"{key}: min and max must be finite")
            if not a.min < a.max:
                raise SpecError(f"{key}: empty or inverted range min = {a.min} >= max = {a.max}")
            _check_domain(key, infos[a.name], {"min": a.min, "max": a.max})  # every domain is an interval
            if m == "grid" and (a.count is None or a.count < 1):
                raise SpecError(f"{key}.count: a grid axis needs count >= 1 (or values)")
            if m != "grid" and a.count is not None:
                raise SpecError(f"{key}.count: per-axis counts are for grids; use sampling.count")
        if m == "grid":
            if self.sampling.count is not None and self.sampling.count != self.n_designs:
                raise SpecError(f"sampling.count = {self.sampling.count} but the grid has {self.n_designs} designs")
        else:
            if not self.parameters:
                raise SpecError(f"parameters: {m} sampling needs at least one varied parameter")
            if self.sampling.count is None or self.sampling.count < 1:
                raise SpecError(f"sampling.count: {m} sampling needs count >= 1")
        if not (isinstance(self.chunk, int) and self.chunk >= 1):
            raise SpecError(f"chunk must be a positive integer, got {self.chunk!r}")
        if self.store.gains and model.gains is None:
            raise SpecError(f"store.gains: {model.name} has no steady-state gains")
        if self.rerun.map is not None:
            if len(self.rerun.map) != 2 or not set(self.rerun.map) <= set(self.varied):
                raise SpecError(f"rerun.map: needs two varied parameters, got {list(self.rerun.map)}")
        for i in self.rerun.root_loci:
            if not 0 <= i < self.n_designs:
                raise SpecError(f"rerun.root_loci: design index {i} outside 0..{self.n_designs - 1}")
        # The base design stands in for invalid designs inside the kernel: it must be valid.
        p = self.base_params()
        code = int(model.validity(jax.tree_util.tree_map(np.float64, p)))
        if code != 0:
            from .params import Validity

            raise SpecError(f"overrides: the base design {self.base_name} with these overrides is non-physical "
                            f"({Validity(code).name})")  # fmt: skip


def _check_domain(key: str, info, bounds: dict) -> None:
    """A :class:`SpecError` if any of ``bounds`` (label -> value) lies outside the parameter's
    own domain (sign, rake range): such a range would fill the survey with non-physical designs."""
    from .params import RULES, violates

    for label, v in bounds.items():
        if bool(violates(info.constraint, v, xp=np)):
            raise SpecError(f"{key}.{label} = {v:g} is outside the domain of {info.name} ({info.meaning}, "
                            f"{info.unit}): {info.name} {RULES[info.constraint]}")  # fmt: skip


def _default_base(model: str):
    try:
        return get_model(model).default_base
    except ValueError as exc:
        raise SpecError(f"model: {exc}") from None


def _default(value, default):
    return default if value is None else value


def _unknown(d: dict, allowed: set, prefix: str):
    extra = sorted(set(d) - allowed)
    if extra:
        raise SpecError(f"unknown key {prefix}{extra[0]!r} in survey spec; allowed: {', '.join(sorted(allowed))}")


def _table(data, key, allowed):
    t = data.get(key, {})
    if not isinstance(t, dict):
        raise SpecError(f"{key!r} must be a table")
    _unknown(t, allowed, f"{key}.")
    return t


def _num(d, key, where):
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SpecError(f"{where + '.' if where else ''}{key} must be a number, got {v!r}")
    return float(v)


def _int(d, key, where):
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int):
        raise SpecError(f"{where + '.' if where else ''}{key} must be an integer, got {v!r}")
    return v


def _bool(d, key, where):
    v = d[key]
    if not isinstance(v, bool):
        raise SpecError(f"{where}.{key} must be true or false, got {v!r}")
    return v


def _str(d, key):
    v = d.get(key)
    if not isinstance(v, str):
        raise SpecError(f"{key} must be a string, got {v!r}")
    return v


# ---------------------------------------------------------------------------------------
# Designs


@functools.lru_cache(maxsize=4)
def _lhs_matrix(d: int, n: int, seed: int) -> np.ndarray:
    from scipy.stats import qmc

    # A Latin hypercube is defined for all n designs at once; generate it once per process.
    return qmc.LatinHypercube(d=d, seed=seed).random(n)


def _unit_samples(spec: SurveySpec, lo: int, hi: int) -> np.ndarray:
    d = len(spec.parameters)
    m = spec.sampling.method
    if m == "sobol":
        import warnings

        from scipy.stats import qmc

        eng = qmc.Sobol(d=d, scramble=True, seed=spec.sampling.seed)
        if lo:
            eng.fast_forward(lo)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # balance warning for non-2^m counts
            return eng.random(hi - lo)
    if m == "lhs":
        return _lhs_matrix(d, spec.n_designs, spec.sampling.seed)[lo:hi]
    # uniform: fixed-size blocks, each from its own seed, so values do not depend on chunking.
    out = np.empty((hi - lo, d))
    for b in range(lo // UNIFORM_BLOCK, (hi - 1) // UNIFORM_BLOCK + 1):
        block = np.random.default_rng([spec.sampling.seed, b]).random((UNIFORM_BLOCK, d))
        s, e = max(lo, b * UNIFORM_BLOCK), min(hi, (b + 1) * UNIFORM_BLOCK)
        out[s - lo : e - lo] = block[s - b * UNIFORM_BLOCK : e - b * UNIFORM_BLOCK]
    return out


def design_values(spec: SurveySpec, lo: int, hi: int) -> dict[str, np.ndarray]:
    """Values of the varied parameters for designs ``lo..hi-1`` (deterministic)."""
    if not spec.parameters:
        return {}
    if spec.sampling.method == "grid":
        idx = np.unravel_index(np.arange(lo, hi), spec.grid_shape)
        return {a.name: a.grid_values()[i] for a, i in zip(spec.parameters, idx, strict=True)}
    u = _unit_samples(spec, lo, hi)
    return {a.name: a.min + u[:, j] * (a.max - a.min) for j, a in enumerate(spec.parameters)}


# ---------------------------------------------------------------------------------------
# The chunk kernel: defined once, jit-compiled once per (model, options, chunk shape).


def _chunk_kernel(varied, base, speeds, bracket, *, model, consistent_fields, opts):
    opts = dict(opts)

    def one(values):
        p = model.replace(base, values)
        if consistent_fields:
            p = model.make_consistent(p, consistent_fields)
        return p, design_kernel(model, p, base, speeds, bracket, opts)

    return jax.vmap(one)(varied)


_chunk_jit = jax.jit(_chunk_kernel, static_argnames=("model", "consistent_fields", "opts"))


def _opts(spec: SurveySpec):
    matrices = spec.store.eigenvalues or spec.store.max_real
    return (("gains", spec.store.gains), ("matrices", matrices))


def host_eigenvalues(A: np.ndarray) -> np.ndarray:
    """Eigenvalues of stacked state matrices with NumPy (LAPACK ``geev``, outside XLA), each row
    sorted by decreasing real part, then decreasing imaginary part (as :func:`jaxmoto.eigenvalues`)."""
    lam = np.linalg.eigvals(A)
    order = np.lexsort((-lam.imag, -lam.real), axis=-1)
    return np.take_along_axis(lam, order, axis=-1)


def compute_chunk(spec: SurveySpec, k: int) -> tuple[dict[str, np.ndarray], float]:
    """Compute chunk ``k``: ``({dataset path: rows}, seconds)``, rows trimmed to the real designs."""
    require_x64()
    t0 = time.perf_counter()
    lo = k * spec.chunk
    hi = min(spec.n_designs, lo + spec.chunk)
    rows = _rows(spec, design_values(spec, lo, hi), hi - lo, eigenvalues=True)
    return rows, time.perf_counter() - t0


def base_design_results(spec: SurveySpec) -> dict:
    """The base design (overrides and ``consistent`` applied) and its outputs on the survey's own
    speed grid: what a design of the survey equal to it gets, the baseline to compare against.

    Computed by the survey's own kernel (a chunk of copies of the base design: same shapes, so no
    second compilation).  Returns ``{"design": {parameter: value}, "valid": code,
    "critical_speed": {name: m/s or None}, "stable_intervals": {control: [[low, high], ...]}}``
    plus ``"strategy_case"`` where the model has one.
    """
    from .store import STRATEGY_CODES

    require_x64()
    base = spec.base_params()
    values = spec.model_info.as_dict(base)
    rows = _rows(spec, {n: np.array([float(values[n])]) for n in spec.varied}, 1, eigenvalues=False)

    def num(x):
        return None if not np.isfinite(x) else float(x)

    model = spec.model_info
    out = {
        "design": {n: float(rows[f"designs/{n}"][0]) for n in model.parameter_names},
        "valid": int(rows["designs/valid"][0]),
        "critical_speed": {n: num(rows[f"designs/critical_speed/{n}"][0]) for n in model.critical_speed_names},
        "stable_intervals": {
            c: [[float(a), float(b)] for a, b in rows[f"designs/stable_intervals/{c}"][0] if np.isfinite(a)]
            for c in model.controls
        },
    }
    if model.has_strategy:
        out["strategy_case"] = STRATEGY_CODES[int(rows["designs/strategy_case"][0])]
    return out


def _rows(spec: SurveySpec, values: dict[str, np.ndarray], n: int, *, eigenvalues: bool) -> dict[str, np.ndarray]:
    """``{dataset path: rows}`` of ``n`` designs (``values``: the varied parameters), computed as
    one padded chunk; ``eigenvalues=False`` skips the host eigenvalues even if the spec stores them."""
    model = spec.model_info
    pad = spec.chunk - n
    varied = {name: jnp.asarray(np.pad(v, (0, pad), mode="edge")) for name, v in values.items()}
    base = jax.tree_util.tree_map(jnp.float64, spec.base_params())
    speeds = jnp.asarray(spec.speed_grid())
    if not varied:  # a survey of the base design alone: vmap needs one mapped leaf
        first = model.parameter_names[0]
        varied = {first: jnp.full(spec.chunk, model.as_dict(base)[first])}
    bracket = spec.bracket_grid()
    bracket = None if bracket is None else jnp.asarray(bracket)
    p, out = _chunk_jit(varied, base, speeds, bracket, model=model,
                        consistent_fields=tuple(spec.consistent), opts=_opts(spec))  # fmt: skip
    valid = np.asarray(out["valid"])[:n]
    p = model.as_dict(p)
    rows = {f"designs/{name}": np.asarray(p[name])[:n] for name in model.parameter_names}
    rows["designs/valid"] = valid
    for name, v in out["design"]["critical_speed"].items():
        rows[f"designs/critical_speed/{name}"] = np.asarray(v)[:n]
    if model.has_strategy:
        rows["designs/strategy_case"] = np.asarray(out["design"]["strategy_case"])[:n]
    for o in out["controls"].values():
        if "state_matrix" in o and not eigenvalues:
            del o["state_matrix"]
        if "state_matrix" in o:
            lam = host_eigenvalues(np.asarray(o.pop("state_matrix"))[:n])
            lam[valid != 0] = complex(np.nan, np.nan)
            o["max_real"] = lam[..., 0].real
            if spec.store.eigenvalues:
                o["eigenvalues"] = lam
    for c, o in out["controls"].items():
        rows[f"designs/stable_intervals/{c}"] = np.asarray(o["stable_intervals"])[:n]
        for key in ("speed", "kind", "direction", "count"):
            rows[f"designs/boundaries/{c}/{key}"] = np.asarray(o[f"boundary_{key}"])[:n]
        rows[f"points/class/{c}"] = np.asarray(o["class"])[:n]
        if "max_real" in o:
            rows[f"points/max_real/{c}"] = np.asarray(o["max_real"])[:n]
        if "eigenvalues" in o:
            rows[f"points/eigenvalues/{c}"] = np.asarray(o["eigenvalues"])[:n]
        for inp, outs in o.get("gains", {}).items():
            for name, v in outs.items():
                rows[f"points/gains/{c}/{inp}/{name}"] = np.asarray(v)[:n]
    return rows


# ---------------------------------------------------------------------------------------
# Running


def default_output(spec: SurveySpec) -> Path:
    return Path("results") / spec.name / f"{spec.name}.h5"


def run_survey(
    spec: SurveySpec,
    out=None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    chunk: int | None = None,
    workers: int = 1,
    progress: bool = True,
    stream=None,
    executor: str = "local",
    scheduler: str | None = None,
    on_chunk: Callable | None = None,
    force: bool = False,
) -> Path:
    """Run (or resume) a survey into an HDF5 file; returns its path.

    Parameters
    ----------
    spec : SurveySpec
        The survey definition.
    out : str or Path, optional
        Output file (default ``results/<name>/<name>.h5``).
    resume : bool
        Continue an interrupted run from its incomplete chunks (the definition must match the
        one stored in the file; the chunk size is taken from the file unless ``chunk`` is given).
    overwrite : bool
        Replace an existing file instead of refusing.
    chunk : int, optional
        Designs per chunk (overrides the spec).
    workers : int
        Worker processes for the local executor (1: compute in this process, which already uses
        every core).  Workers are spawned, never forked (JAX is not fork-safe), each pinned to
        its own core; they pay off when stored eigenvalues (NumPy, single-threaded) dominate.
    progress : bool
        Show a progress bar (points/s, ETA) on stderr.
    stream : jaxmoto.stream.SurveyStream, optional
        A rerun stream that receives every chunk.
    executor : {"local", "dask"}
        Where chunks are computed.
    scheduler : str, optional
        Dask scheduler address (``executor="dask"``; default: a LocalCluster of ``workers``).
    on_chunk : callable, optional
        ``on_chunk(k)`` after each chunk is written (used by tests to interrupt).
    force : bool
        Skip the free-space check (:func:`jaxmoto.store.check_space`), for filesystems whose
        free-space figure is not reliable (network, quota-managed or compressing filesystems).

    Returns
    -------
    Path of the file.

    Raises
    ------
    SurveyInterrupted
        After SIGINT (Ctrl-C) or SIGTERM (what a batch scheduler sends before it kills a job),
        once the chunks in flight are written: the file stays consistent and ``resume=True``
        continues it.  A subclass of :class:`KeyboardInterrupt`, so ``except Exception`` does
        not swallow it.
    jaxmoto.store.NotEnoughSpace
        Before computing anything, if the output filesystem has less free space than the run needs.
    jaxmoto.store.SurveyWriteError
        If writing fails (disk full, quota, I/O error); it says which chunks are saved, and
        ``resume=True`` continues once there is space.
    """
    from .store import SurveyWriter, check_space, writer_lock

    require_x64()
    out = Path(out) if out is not None else default_output(spec)
    if chunk is not None:
        spec = spec.replace(chunk=int(chunk))
    elif resume and out.exists():
        spec = spec.replace(chunk=_stored_chunk(out, spec))
    stop = threading.Event()
    received: list[int] = []

    def on_signal(signum, frame):
        del frame
        received.append(signum)
        stop.set()

    in_main = threading.current_thread() is threading.main_thread()
    previous = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS} if in_main else {}
    for sig in previous:
        signal.signal(sig, on_signal)
    try:
        with writer_lock(out):
            if not force:
                check_space(out, spec, spec.model_info, resume=resume)
            writer = SurveyWriter(out, spec, spec.model_info, resume=resume, overwrite=overwrite,
                                  base_results=functools.partial(base_design_results, spec))  # fmt: skip
            try:
                pending = writer.pending()
                if stream is not None:
                    stream.start(spec, out)
                bar = _progress(spec, len(pending), progress)
                t0 = time.perf_counter()
                for k, rows, seconds in _execute(spec, pending, executor, workers, scheduler, stop):
                    writer.write_chunk(k, rows, seconds)
                    if stream is not None:
                        stream.log_chunk(k, rows, done=int(writer.done.sum()), elapsed=time.perf_counter() - t0)
                    if bar is not None:
                        bar.update(spec.chunk * spec.speeds.count if k < spec.n_chunks - 1
                                   else (spec.n_designs - k * spec.chunk) * spec.speeds.count)  # fmt: skip
                    if on_chunk is not None:
                        on_chunk(k)
                    # No break on Ctrl-C: the executors stop submitting and hand over the chunks
                    # already in flight, which are written rather than thrown away.
                if bar is not None:
                    bar.close()
                if writer.done.all():
                    writer.finalize()
                    if stream is not None:
                        stream.finish(out)
                else:
                    raise SurveyInterrupted(out, int((~writer.done).sum()), spec.n_chunks,
                                            received[0] if received else signal.SIGINT)  # fmt: skip
            finally:
                writer.close()
                if stream is not None:
                    stream.close()  # idempotent: after finish() it does nothing
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return out


def _stored_chunk(out: Path, spec: SurveySpec) -> int:
    import h5py

    try:
        with h5py.File(out, "r") as f:
            return int(f.attrs["chunk_size"])
    except (OSError, KeyError):
        return spec.chunk


def _progress(spec: SurveySpec, n_pending: int, enabled: bool):
    if not enabled or n_pending == 0:
        return None
    from tqdm import tqdm

    done_points = (spec.n_chunks - n_pending) * spec.chunk * spec.speeds.count
    return tqdm(total=spec.n_points, initial=min(done_points, spec.n_points), unit="pt", unit_scale=True,
                desc=spec.name, smoothing=0.1)  # fmt: skip


def _execute(spec, pending, executor, workers, scheduler, stop):
    """Yield ``(k, rows, seconds)`` for each pending chunk, in completion order."""
    if executor == "dask":
        from .distributed import dask_chunks

        yield from dask_chunks(spec, pending, workers=workers, scheduler=scheduler, stop=stop)
        return
    if executor != "local":
        raise ValueError(f"unknown executor {executor!r}; expected 'local' or 'dask'")
    workers = min(workers, len(pending))  # no point spawning idle processes
    if workers <= 1:
        for k in pending:
            rows, seconds = compute_chunk(spec, k)
            yield k, rows, seconds
            if stop.is_set():
                return
        return
    yield from _process_pool_chunks(spec, pending, workers, stop)


def _process_pool_chunks(spec, pending, workers, stop):
    import concurrent.futures as cf
    import multiprocessing as mp

    spec_json = spec.to_json()
    ctx = mp.get_context("spawn")  # never fork a process that has imported JAX
    counter = ctx.Value("i", 0)
    with cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=worker_init, initargs=(counter,)) as pool:
        todo = list(pending)
        running = {}
        while todo or running:
            while todo and len(running) < 2 * workers and not stop.is_set():
                k = todo.pop(0)
                running[pool.submit(worker_compute, spec_json, k)] = k
            if not running:
                return
            done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                k = running.pop(fut)
                rows, seconds = fut.result()
                yield k, rows, seconds


def pin_to_core(index: int) -> None:
    """Pin this process to core ``index % cores`` (Linux; elsewhere a no-op).

    XLA's CPU runtime spreads one process's kernel over every core it may use, so N worker
    processes on N cores would each spawn N busy threads; pinning gives each worker its own core.
    """
    import os

    if not hasattr(os, "sched_setaffinity"):
        return
    cores = sorted(os.sched_getaffinity(0))
    core = {cores[index % len(cores)]}
    # Affinity is per thread on Linux: pin every existing thread; new ones inherit it.
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setaffinity(tid, core)
        except OSError:
            pass


def worker_init(counter=None, warm_spec_json: str | None = None) -> None:
    """Configure a spawned worker: float64, SIGINT and SIGTERM ignored, its own core.

    Parameters
    ----------
    counter : multiprocessing.Value, optional
        Shared counter handing each worker the index of the core it is pinned to.
    warm_spec_json : str, optional
        Compile that survey's kernel now (the benchmark times steady state).
    """
    for sig in STOP_SIGNALS:  # the parent decides when to stop (a scheduler signals the whole group)
        signal.signal(sig, signal.SIG_IGN)
    if counter is not None:
        with counter.get_lock():
            index = counter.value
            counter.value += 1
        pin_to_core(index)
    configure_jax()
    if warm_spec_json is not None:
        compute_chunk(_spec_from_json(warm_spec_json), 0)


@functools.lru_cache(maxsize=8)
def _spec_from_json(spec_json: str) -> SurveySpec:
    return SurveySpec.from_dict(json.loads(spec_json))


def worker_compute(spec_json: str, k: int):
    """Entry point of a worker process: compute chunk ``k`` of the survey given as JSON."""
    return compute_chunk(_spec_from_json(spec_json), k)
