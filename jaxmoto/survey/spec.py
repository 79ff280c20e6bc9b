"""Survey definitions and their chunked, vmapped execution.

A :class:`SurveySpec` says which model to run, from which base parameter set, which
parameters vary and how (a full grid, or Sobol / Latin-hypercube / uniform random samples with a
seed, via :mod:`scipy.stats.qmc`, or Saltelli's design for Sobol indices, via SALib), over which
speeds, and what to store.  It is a frozen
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
    method = "sobol"                 # grid | sobol | lhs | uniform | saltelli
    count = 4096                     # designs (grid: the product of the per-axis counts;
    seed = 7                         #   saltelli: the base sample N, see below)
    [parameters]
    eps = { min = 0.35, max = 0.60 } # grid: count = N per axis, or values = [...]
    t = { min = 0.04, max = 0.12 }
    [store]
    eigenvalues = true               # also stores max_real
    max_real = false
    gains = false
    gradients = ["critical_speed/fixed", "stable_width/free"]  # d quantity / d varied parameter
    [rerun]
    map = ["eps", "t"]               # two grid axes for the stability-region images
    root_loci = [0]                  # designs whose root loci are logged
    [objective]                      # optional: what jaxmoto.optimize optimises (survey.objective)
    quantity = "stable_width/free"
    sense = "max"                    # or target = <value>
    constraints = ["critical_speed/free_divergence >= 12"]

``method = "saltelli"`` samples for global (Sobol) sensitivity indices
(:func:`jaxmoto.sobol_indices`, ``python -m jaxmoto sensitivity``): ``count = N`` is the base
sample and must be a power of two (a ``sobol`` count that is not one is accepted with a warning,
as SciPy gives: the sequence is balanced only at powers of two); the survey has ``N (2D + 2)`` designs (``D`` varied
parameters, each a ``min``/``max`` range, sampled uniformly) in SALib's fixed order
(:mod:`jaxmoto.survey.sampling`).  ``N = 1024`` with ``D = 25`` is 53,248 designs.

Unknown keys, missing keys and wrong types (checked by msgspec against :mod:`.spec_schema`),
unknown parameter names, empty or inverted ranges are a :class:`SpecError` naming the key.
Designs are a deterministic function of the spec and the design index (Sobol by
``fast_forward``, uniform by per-block seeds), so any chunk can be recomputed alone: that is
what makes ``--resume`` and distributed execution give identical results.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from pathlib import Path

import jax
import numpy as np
from msgspec import structs

from ..core.analysis import validity
from ..core.protocol import LinearModel
from .objective import Objective, objective_from_table
from .registry import get_model, model_path
from .spec_schema import AxisTable, SpecError, SpecTable, convert

__all__ = ["METHODS", "RerunOptions", "Sampling", "SpecError", "Speeds", "Store", "SurveySpec"]


METHODS = ("grid", "sobol", "lhs", "uniform", "saltelli")


DEFAULT_CHUNK = 256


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

    Every stability boundary between ``start`` and ``stop`` is found whatever the grid
    (:func:`jaxmoto.core.boundaries.find_boundaries` uses none).  ``bracket_step`` (m/s) has no
    effect on a survey's results: it sets the grid on which the optimiser's independent check
    (:mod:`jaxmoto.optimization.independent`) brackets boundaries between LAPACK eigenvalue counts.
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
    """Optional outputs (classes, boundaries, critical speeds and stable widths are always stored).

    ``gradients``: per-design quantities (:func:`jaxmoto.survey.quantities.quantity_names`, e.g.
    ``"critical_speed/fixed"``, ``"stable_width/free"``) whose derivatives with respect to every
    *varied* parameter are stored as ``/designs/gradient/<quantity>/<parameter>`` (m/s per unit
    of the parameter; fixed parameters are not varied, so not differentiated).  Forward mode in the
    kernel; with ``consistent`` fields, the total derivative through the consistency map.
    """

    eigenvalues: bool = False
    max_real: bool = False
    gains: bool = False
    gradients: tuple[str, ...] = ()

    def __post_init__(self):
        if isinstance(self.gradients, list):  # a script's list: keep the spec hashable
            object.__setattr__(self, "gradients", tuple(self.gradients))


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
    #: What :func:`jaxmoto.optimize` optimises over the parameter ranges (:mod:`.objective`); surveys ignore it.
    objective: Objective | None = None

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path) -> SurveySpec:
        """Load and validate a TOML survey definition."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise SpecError(f"{path}: not valid TOML: {exc}") from None
        spec = cls.from_dict(data)
        _warn_sobol_count(spec)  # here, not in validate: worker processes rebuild the spec from JSON
        return spec

    @classmethod
    def from_dict(cls, data: dict) -> SurveySpec:
        """Build and validate from the TOML structure (nested dicts): its keys and types are checked
        against :mod:`.spec_schema`, what the values mean by :meth:`validate`."""
        t = convert(data, SpecTable)
        axes = tuple(Axis(name, **structs.asdict(convert(ax, AxisTable, f"parameters.{name}")))
                     for name, ax in t.parameters.items())  # fmt: skip
        spec = cls(
            name=t.name,
            model=t.model,
            base=t.base or _default_base(t.model),
            speeds=Speeds(**structs.asdict(t.speeds)),
            parameters=axes,
            sampling=Sampling(**structs.asdict(t.sampling)),
            overrides=tuple(sorted((k, convert(v, float, f"overrides.{k}")) for k, v in t.overrides.items())),
            consistent=t.consistent,
            store=Store(**structs.asdict(t.store)),
            chunk=t.chunk,
            rerun=RerunOptions(**structs.asdict(t.rerun)),
            objective=None if t.objective is None else objective_from_table(t.objective),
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
            # gradients only when asked: the JSON of older specs, which --resume compares, is unchanged
            "store": {k: (list(v) if k == "gradients" else v) for k, v in dataclasses.asdict(self.store).items()
                      if k != "gradients" or v},
            "rerun": {"root_loci": list(self.rerun.root_loci)},
        }  # fmt: skip
        if self.rerun.map:
            d["rerun"]["map"] = list(self.rerun.map)
        if self.objective is not None:
            d["objective"] = self.objective.to_dict()
        return d

    def to_json(self) -> str:
        """JSON of :meth:`to_dict` (stored in the HDF5 file).  Key order is kept, not sorted:
        the order of ``parameters`` is the order of the grid axes."""
        return json.dumps(self.to_dict())

    # -- derived -----------------------------------------------------------------------
    @property
    def model_info(self) -> LinearModel:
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
        if self.sampling.method == "saltelli":  # N base samples, each a block of 2D + 2 designs
            return int(self.sampling.count) * (2 * len(self.parameters) + 2)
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
        """The independent check's bracketing grid (:func:`jaxmoto.optimization.independent.route_grid`):
        the stored grid if its spacing is at most ``speeds.bracket_step`` (``None`` is returned),
        else a finer one.  The survey kernel uses no grid for its boundaries."""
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
            if m == "saltelli":
                _check_power_of_two(self.sampling.count)
        if not (isinstance(self.chunk, int) and self.chunk >= 1):
            raise SpecError(f"chunk must be a positive integer, got {self.chunk!r}")
        if self.store.gains and model.steady_state is None:
            raise SpecError(f"store.gains: {model.name} has no steady-state gains")
        if self.store.gradients:
            self._validate_gradients(model)
        if self.rerun.map is not None:
            unknown = [n for n in self.rerun.map if n not in model.parameter_names]
            if unknown:  # a typo is not a parameter that is merely not varied
                raise SpecError(f"rerun.map: unknown parameter {unknown[0]}; the {model.name} parameters are "
                                f"{' '.join(model.parameter_names)}")  # fmt: skip
            if len(self.rerun.map) != 2 or not set(self.rerun.map) <= set(self.varied):
                raise SpecError(f"rerun.map: needs two varied parameters, got {list(self.rerun.map)}")
        for i in self.rerun.root_loci:
            if not 0 <= i < self.n_designs:
                raise SpecError(f"rerun.root_loci: design index {i} outside 0..{self.n_designs - 1}")
        if self.objective is not None:
            self.objective.validate(self)
        # The base design stands in for invalid designs inside the kernel: it must be valid.
        p = self.base_params()
        # Compiled once per model (core.analysis): run eagerly, each of its few hundred small JAX
        # operations would be compiled and dispatched on its own, seconds of every start-up.
        code = int(validity(model, jax.tree_util.tree_map(np.float64, p)))
        if code != 0:
            from ..core.validity import Validity

            raise SpecError(f"overrides: the base design {self.base_name} with these overrides is non-physical "
                            f"({Validity(code).name})")  # fmt: skip

    def _validate_gradients(self, model: LinearModel) -> None:
        from .quantities import check_quantity

        g = self.store.gradients
        if not isinstance(g, tuple) or not all(isinstance(q, str) for q in g):
            raise SpecError(f"store.gradients must be an array of quantity names, got {g!r}")
        for q in g:
            check_quantity(model, q, "store.gradients")
        if len(set(g)) != len(g):
            raise SpecError(f"store.gradients: {next(q for q in g if g.count(q) > 1)!r} given twice")
        if not self.parameters:
            raise SpecError("store.gradients: the survey varies no parameter; gradients are taken with respect to "
                            "the varied parameters")  # fmt: skip


def _warn_sobol_count(spec: SurveySpec) -> None:
    """A warning, as SciPy gives, for a Sobol count that is not a power of two (the sequence is
    balanced only at powers of two); accepted all the same."""
    n = spec.sampling.count
    if spec.sampling.method == "sobol" and n and n & (n - 1):
        import warnings

        lo = 1 << (n.bit_length() - 1)
        warnings.warn(f"sampling.count = {n}: Sobol points are balanced only for a power of two "
                      f"(e.g. {lo} or {2 * lo}); {n} points cover the space less evenly", UserWarning,
                      stacklevel=3)  # fmt: skip


def _check_power_of_two(n: int) -> None:
    """Saltelli's base sample is a prefix of a Sobol sequence, balanced only at powers of two."""
    if n & (n - 1):
        lo = 1 << (n.bit_length() - 1)
        raise SpecError(f"sampling.count = {n}: saltelli sampling needs a power of two (the base sample N; "
                        f"N (2D + 2) designs), e.g. {lo} or {2 * lo}")  # fmt: skip


def _check_domain(key: str, info, bounds: dict) -> None:
    """A :class:`SpecError` if any of ``bounds`` (label -> value) lies outside the parameter's
    own domain (sign, rake range): such a range would fill the survey with non-physical designs."""
    from ..core.validity import RULES, violates

    for label, v in bounds.items():
        if bool(violates(info.constraint, v, xp=np)):
            raise SpecError(f"{key}.{label} = {v:g} is outside the domain of {info.name} ({info.meaning}, "
                            f"{info.unit}): {info.name} {RULES[info.constraint]}")  # fmt: skip


def _default_base(model):
    try:
        return get_model(model).default_base
    except ValueError as exc:
        raise SpecError(f"model: {exc}") from None
