r"""The model protocol: any linear vehicle model ``M x' = sum_k U^k A_k x`` the engine can survey.

A researcher writes one function and one object::

    def descriptor(p, control):          # p: mapping name -> scalar (traced under jit/vmap)
        ...
        return M, {-1: A_m1, 0: A_0, 1: A_1}   # any integer powers of the forward speed U

    MY_MODEL = jaxmoto.LinearModel(
        name="my_model",
        parameters={"m": (1500.0, "kg", "vehicle mass"), ...},   # name -> (reference, units, meaning)
        states=("v", "r"),
        descriptor=descriptor,
    )

and the engine does the rest (cf. jax-md's ``smap.pair``: the model supplies a small function,
generic machinery lifts it): the state matrix ``A(U) = M^-1 sum_k U^k A_k``; the characteristic
polynomial as an exact polynomial in lambda and U,

.. math::  \det E(\lambda, U) = U^{s} \det(\lambda M - \textstyle\sum_k U^k A_k)
           = U^{s} \det M \, \det(\lambda I - A(U)),

each row of ``lambda M - sum_k U^k A_k`` multiplied by the power of U (``s`` in all) that clears
its negative powers, so that for U > 0 and ``det M > 0`` it is a positive multiple of
``det(lambda I - A)`` (:func:`poly_matrix`); its Routh and Sturm counts, classes, stability
boundaries and stable intervals (:mod:`jaxmoto.core.stability`, :mod:`jaxmoto.core.analysis`); the
survey kernel, HDF5 file, rerun stream and executors (:mod:`jaxmoto.survey`).

Validity follows the physics: every value finite, each parameter inside its declared domain,
and the mass matrix M positive definite (its symmetric part, by the pivots of an unrolled
LDL^T factorisation).  A parameter that may physically be zero (a massless wheel, a point
mass without inertia) is declared ``"nonnegative"``, not ``"positive"``.

Structural zeros.  The descriptor returns dense arrays, but the determinant's Laplace expansion
is cheap only where it knows which entries vanish.  The pattern is found once per (model,
control) by evaluating the descriptor at two random designs around the reference values: an
entry that is exactly 0.0 at both is structurally zero, and a third random design must agree (an
entry that vanishes at two random designs but not everywhere, say a ``where`` on a parameter, is
a ``ValueError`` naming it: write such models with smooth expressions).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .extensions import Consistency, PerDesign, ReasonCodes, SteadyState
from .linalg import positive_definite, solve_no_pivot
from .polynomial import poly_det
from .stability import SPEED_RANGE, BoundaryKind, lowest_where
from .structure import charpoly_support, descriptor_structure, u_degree
from .validity import RULES, ParamInfo, Validity, table_validity, violates

__all__ = ["DOMAINS", "SPEED_RANGE", "CriticalSpeed", "LinearModel", "check_values", "generic_validity", "model_of",
           "speed_ok"]  # fmt: skip


#: Parameter pytree type -> the model it belongs to (``LinearModel(params_type=...)``), for the
#: single-point API's ``f(p, ...)`` spelling (:func:`model_of`).
_MODEL_OF_TYPE: dict[type, LinearModel] = {}


#: Parameter domains a model may declare (the rule a value must satisfy; :mod:`jaxmoto.yeh_chen.params`).
DOMAINS = ("positive", "nonnegative", "negative", "rake", "any")


#: Validity code of each domain when it is broken (the generic rule for models without their own codes).
_DOMAIN_CODE = {"positive": Validity.OUTSIDE_DOMAIN, "nonnegative": Validity.OUTSIDE_DOMAIN,
                "negative": Validity.OUTSIDE_DOMAIN, "rake": Validity.RAKE_OUT_OF_RANGE,
                "any": Validity.VALID}  # fmt: skip


class CriticalSpeed(NamedTuple):
    """A named per-design speed: the lowest stability boundary of ``control`` of ``kind``
    (``"divergence"`` or ``"oscillatory"``) and, if given, ``direction`` (+1 destabilising with
    increasing speed, -1 stabilising).  Stored under ``/designs/critical_speed/<name>``."""

    control: str
    kind: str
    direction: int | None = None
    doc: str = ""


def _identity(p):
    return p


@dataclasses.dataclass(frozen=True, eq=False)  # hashed by identity: a static argument of jit
class LinearModel:
    """A linear vehicle model for the survey engine (see the module docstring).

    Parameters
    ----------
    name : str
        Identifier stored in survey files (letters, digits, ``_``).
    parameters : mapping
        ``name -> (reference value, units, meaning)``, SI units; the names are the model's symbols.
    states : tuple of str, or mapping control -> tuple of str
        State names in the order of ``x``.
    descriptor : callable
        ``descriptor(p, control) -> (M, {k: A_k})``: ``M x' = sum_k U^k A_k x`` (U in m/s, any
        integer k), pure ``jax.numpy`` of ``p`` (a mapping ``name -> scalar``, or the model's own
        pytree, see ``to_params``); M must not depend on U.
    controls : tuple of str
        Names passed to ``descriptor`` as ``control`` (default one control, ``"default"``).
    domains : mapping, optional
        ``name -> rule`` from :data:`DOMAINS` (default ``"any"``).
    parameter_sets : mapping, optional
        Named, cited parameter sets: ``name -> {parameter: value}`` (partial sets complete
        themselves from the reference values) or a factory ``(**overrides) -> p``.  The first
        is the default base of a survey; ``"reference"`` (the reference values) is always there.
    critical_speeds : mapping, optional
        ``name -> CriticalSpeed`` (lowest boundary of a kind), stored per design by surveys.
    reference : str
        Citation of the model.
    min_speed : {"positive", "nonnegative"}
        Whether U = 0 is a valid speed (a model with 1/U tyre terms needs U > 0).
    to_params, from_params : callable, optional
        Convert a ``{name: value}`` dict to the model's parameter pytree and back (default: the
        dict itself).
    speed_range : (float, float)
        Default speed range (m/s) of the single-point API and of :func:`jaxmoto.elasticities`
        (default 0.5-60 m/s).
    params_type : type, optional
        The model's parameter pytree class (what ``to_params`` returns): a design of this type
        names its model, so the single-point API may be called as ``f(p, ...)`` (:func:`model_of`;
        the first model built with a type keeps it).
    parameter_table : tuple of ParamInfo, optional
        The parameters' units, meanings, domains and reason codes, one row per parameter in
        order (default: from ``parameters`` and ``domains``).
    reason_codes : ReasonCodes, optional
        The model's own validity rules (richer reason codes than the generic ones).
    per_design : PerDesign, optional
        Critical speeds the model computes itself (closed forms) and categorical per-design
        outputs with their code tables, instead of the lowest-boundary rule of ``critical_speeds``.
    steady_state : SteadyState, optional
        Steady-state gains and their units.
    consistency : Consistency, optional
        Derived parameters that ``consistent = [...]`` recomputes.
    inputs : callable, optional
        ``inputs(p, control) -> {name: {k: b_k}}``: the inputs ``u`` of
        ``M x' = sum_k U^k A_k x + sum_k U^k B_k u`` in the descriptor's speed-power form, one
        column ``b_k`` (shape (n,), pure jnp of ``p``) per input and power of U; the keys' order
        is the order of ``u``, and the same names for every design (frequency response and
        simulation, :mod:`jaxmoto.core.response`).
    outputs : callable, optional
        ``outputs(p, control) -> {name: c}``: outputs ``y_i = c_i . x`` (rows of shape (n,));
        default the states.
    mode_names : callable, optional
        ``mode_names(eigenvalues, eigenvectors, U, control) -> sequence of str`` (NumPy, host
        side, one speed; eigenvector ``i`` is column ``i``): the model's names of its modes for
        the mode tables of :func:`jaxmoto.modes`.
    """

    name: str
    parameters: Mapping[str, tuple[float, str, str]]
    states: tuple[str, ...] | Mapping[str, tuple[str, ...]]
    descriptor: Callable
    controls: tuple[str, ...] = ("default",)
    domains: Mapping[str, str] = dataclasses.field(default_factory=dict)
    parameter_sets: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    critical_speeds: Mapping[str, CriticalSpeed] = dataclasses.field(default_factory=dict)
    reference: str = ""
    min_speed: str = "positive"
    to_params: Callable = _identity
    from_params: Callable = dict
    inputs: Callable | None = None
    outputs: Callable | None = None
    mode_names: Callable | None = None
    speed_range: tuple[float, float] = SPEED_RANGE
    params_type: type | None = None
    parameter_table: tuple[ParamInfo, ...] | None = None
    reason_codes: ReasonCodes | None = None
    per_design: PerDesign | None = None
    steady_state: SteadyState | None = None
    consistency: Consistency | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.replace("_", "").isalnum():
            raise ValueError(f"LinearModel name must be letters, digits and _, got {self.name!r}")
        params = {}
        for k, v in dict(self.parameters).items():
            try:
                value, units, meaning = v
                params[k] = (float(value), str(units), str(meaning))
            except (TypeError, ValueError):
                raise ValueError(f"{self.name}: parameters[{k!r}] must be (reference value, units, meaning), "
                                 f"got {v!r}") from None  # fmt: skip
        object.__setattr__(self, "parameters", params)
        controls = tuple(self.controls)
        if not controls or not all(isinstance(c, str) for c in controls):
            raise ValueError(f"{self.name}: controls must be a non-empty tuple of names, got {self.controls!r}")
        object.__setattr__(self, "controls", controls)
        states = self.states
        states = {c: tuple(states[c]) for c in controls} if isinstance(states, Mapping) else dict.fromkeys(
            controls, tuple(states))  # fmt: skip
        object.__setattr__(self, "states", states)
        for k, rule in self.domains.items():
            if k not in params:
                raise ValueError(f"{self.name}: domains names unknown parameter {k!r}")
            if rule not in DOMAINS:
                raise ValueError(f"{self.name}: domains[{k!r}] = {rule!r}; expected one of {', '.join(DOMAINS)}")
        for k, cs in self.critical_speeds.items():
            if cs.control not in controls or cs.kind not in ("divergence", "oscillatory"):
                raise ValueError(f"{self.name}: critical_speeds[{k!r}] = {cs!r} needs a control of {controls} "
                                 "and kind 'divergence' or 'oscillatory'")  # fmt: skip
        if self.min_speed not in ("positive", "nonnegative"):
            raise ValueError(f"{self.name}: min_speed must be 'positive' or 'nonnegative', got {self.min_speed!r}")
        for k in ("inputs", "outputs", "mode_names"):
            if getattr(self, k) is not None and not callable(getattr(self, k)):
                raise ValueError(f"{self.name}: {k} must be a function (see LinearModel), got {getattr(self, k)!r}")
        self._check_extensions(params)

    def _check_extensions(self, params):
        """The typed extension points, each of its type and consistent with the parameters and
        controls (one-line errors at construction)."""
        try:
            lo, hi = (float(x) for x in self.speed_range)
        except (TypeError, ValueError):
            raise ValueError(f"{self.name}: speed_range must be (low, high) in m/s, got {self.speed_range!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"{self.name}: speed_range must satisfy 0 < low < high, got {self.speed_range!r}")
        object.__setattr__(self, "speed_range", (lo, hi))
        for field, kind in (("reason_codes", ReasonCodes), ("per_design", PerDesign),
                            ("steady_state", SteadyState), ("consistency", Consistency)):  # fmt: skip
            value = getattr(self, field)
            if value is not None and not isinstance(value, kind):
                raise ValueError(f"{self.name}: {field} must be a jaxmoto.core.extensions.{kind.__name__}, "
                                 f"got {type(value).__name__}")  # fmt: skip
        if self.per_design is not None and self.critical_speeds:
            raise ValueError(f"{self.name}: give critical_speeds or per_design, not both")
        if self.per_design is not None:  # an output is stored at /designs/<name>, beside the parameters
            taken = set(params) | {"valid", "critical_speed", "gradient", "boundaries", "stable_intervals",
                                   "stable_width"}  # fmt: skip
            clash = [o.name for o in self.per_design.outputs if o.name in taken]
            if clash:
                raise ValueError(f"{self.name}: per_design output name(s) {clash} are taken (a parameter, or a "
                                 "dataset group under /designs)")  # fmt: skip
        if self.steady_state is not None:
            unknown = sorted(set(self.steady_state.gains) - set(self.controls))
            if unknown:
                raise ValueError(f"{self.name}: steady_state.gains names unknown control(s) {unknown}")
        if self.consistency is not None:
            unknown = [f for f in self.consistency.fields if f not in params]
            if unknown:
                raise ValueError(f"{self.name}: consistency.fields names unknown parameter(s) {unknown}")
        if self.parameter_table is not None:
            table = tuple(self.parameter_table)
            if [i.name for i in table] != list(params):
                raise ValueError(f"{self.name}: parameter_table must list the parameters in order, "
                                 f"got {[i.name for i in table]}")  # fmt: skip
            object.__setattr__(self, "parameter_table", table)
        if self.params_type is not None:
            if not isinstance(self.params_type, type):
                raise ValueError(f"{self.name}: params_type must be a class, got {self.params_type!r}")
            # The first model of a type keeps it: a copy (dataclasses.replace of a built-in model,
            # say) must not change which model jaxmoto.critical_speeds(p) uses for every design.
            _MODEL_OF_TYPE.setdefault(self.params_type, self)

    # -- metadata ------------------------------------------------------------------------
    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(self.parameters)

    @functools.cached_property
    def parameter_info(self) -> tuple[ParamInfo, ...]:
        """:class:`ParamInfo` rows (units, meaning, domain, code) in parameter order."""
        if self.parameter_table is not None:
            return self.parameter_table
        rows = []
        for k, (_, units, meaning) in self.parameters.items():
            rule = self.domains.get(k, "any")
            rows.append(ParamInfo(k, units, meaning, rule, _DOMAIN_CODE[rule], k))
        return tuple(rows)

    @property
    def reference_values(self) -> dict[str, float]:
        return {k: v[0] for k, v in self.parameters.items()}

    @functools.cached_property
    def base_sets(self) -> dict[str, Callable]:
        """Named parameter-set factories ``(**overrides) -> p`` (the first is the default base)."""
        out = {}
        for k, s in {**self.parameter_sets, "reference": self.reference_values}.items():
            out.setdefault(k, s if callable(s) else functools.partial(self._make, dict(s)))
        return out

    def _make(self, values: dict, **overrides):
        unknown = [k for k in overrides if k not in self.parameters]
        if unknown:
            raise TypeError(f"unknown parameter name(s) {', '.join(map(repr, unknown))} of {self.name}; "
                            f"its parameters are {' '.join(self.parameters)}")  # fmt: skip
        return self.to_params({**self.reference_values, **values, **overrides})

    @property
    def default_base(self) -> str:
        return next(iter(self.base_sets))

    def n_states(self, control: str) -> int:
        return len(self.states[control])

    @property
    def critical_speed_names(self) -> tuple[str, ...]:
        return tuple(self.critical_speed_docs)

    @property
    def critical_speed_docs(self) -> dict[str, str]:
        """``name -> meaning`` of every named critical speed, in order."""
        if self.per_design is not None:
            return dict(self.per_design.speed_docs)
        return {k: cs.doc or f"lowest {cs.kind} boundary of {cs.control} control"
                for k, cs in self.critical_speeds.items()}  # fmt: skip

    @property
    def design_outputs(self) -> tuple:
        """The model's categorical per-design outputs (:class:`~jaxmoto.core.extensions.DesignOutput`)."""
        return self.per_design.outputs if self.per_design is not None else ()

    @property
    def consistent_fields(self) -> tuple[str, ...]:
        return self.consistency.fields if self.consistency is not None else ()

    def make_consistent(self, p, fields):
        """``p`` with ``fields`` (of :attr:`consistent_fields`) recomputed from the other parameters."""
        if self.consistency is None:
            raise ValueError(f"{self.name} has no derived parameters to make consistent")
        return self.consistency.function(p, tuple(fields))

    def callables(self) -> tuple[Callable, ...]:
        """Every function the model supplies (what a compiled program of it depends on)."""
        out = [self.descriptor, self.to_params, self.from_params, self.inputs, self.outputs, self.mode_names]
        for ext in (self.reason_codes, self.per_design, self.steady_state, self.consistency):
            if ext is not None:
                out += [getattr(ext, f.name) for f in dataclasses.fields(ext)]
        return tuple(f for f in out if callable(f) and not isinstance(f, type))

    def as_dict(self, p) -> dict:
        """The parameter pytree ``p`` as ``{name: value}``."""
        return dict(self.from_params(p))

    def replace(self, p, values: Mapping, consistent: tuple[str, ...] = ()):
        """``p`` with some parameters changed, then the derived fields ``consistent`` recomputed
        from them by the model's ``make_consistent`` (works on traced values)."""
        p = self.to_params({**self.as_dict(p), **values})
        return self.make_consistent(p, tuple(consistent)) if consistent else p

    # -- kernels (pure jnp, one design; the engine vmaps them) --------------------------------
    def terms(self, p, control: str):
        """``(M, {k: A_k})`` as float arrays of shape (n, n); a descriptor that returns another
        structure is a ``ValueError`` saying what was expected."""
        where = f"{self.name}: descriptor(p, {control!r})"
        out = self.descriptor(p, control)
        if not (isinstance(out, tuple | list) and len(out) == 2):
            raise ValueError(f"{where} must return a pair (M, {{power of U: A_k}}), got {type(out).__name__}")
        M, A = out
        if not isinstance(A, Mapping) or not A:
            raise ValueError(f"{where} must return (M, {{power of U: A_k}}) with a non-empty dict as its second item "
                             f"(e.g. {{-1: A_m1, 1: A_1}}), got {type(A).__name__}")  # fmt: skip
        bad = [k for k in A if isinstance(k, bool) or not isinstance(k, int | np.integer)]
        if bad:
            raise ValueError(f"{where}: the keys of {{power of U: A_k}} must be integer powers, got {bad[0]!r}")
        n = self.n_states(control)
        M = jnp.asarray(M)
        A = {int(k): jnp.asarray(v) for k, v in A.items()}
        if M.shape != (n, n) or any(v.shape != (n, n) for v in A.values()):
            raise ValueError(f"{where} must return ({n}, {n}) matrices for the "
                             f"{n} states {self.states[control]}; got M {M.shape}, "
                             + ", ".join(f"A[{k}] {v.shape}" for k, v in A.items()))  # fmt: skip
        return M, A

    def equations_defined(self, p):
        """Whether every entry of ``M`` and every ``A_k`` of every control is finite (bool, vmap-able;
        parameters given as arrays get one answer per design, like the validity rules)."""
        values = self.as_dict(p)
        shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in values.values()))
        if shape:  # a batch evaluated eagerly: descriptors are written for one design
            flat = {k: jnp.broadcast_to(jnp.asarray(v), shape).reshape(-1) for k, v in values.items()}
            return jax.vmap(lambda v: self.equations_defined(self.to_params(v)))(flat).reshape(shape)
        ok = True
        for c in self.controls:
            M, A = self.terms(p, c)
            ok = ok & jnp.all(jnp.isfinite(M))
            for a in A.values():
                ok = ok & jnp.all(jnp.isfinite(a))
        return jnp.asarray(ok)

    def state_space(self, p, U, control: str):
        """``(A, B)``: the state matrix ``M^-1 sum_k U^k A_k`` (B is ``None``: see :meth:`input_terms`)."""
        M, A = self.terms(p, control)
        total = sum(U**k * a for k, a in A.items())
        return solve_no_pivot(M, total), None

    def input_terms(self, p, control: str):
        """``(names, {k: B_k})``: the declared inputs and their (n, m) matrices ``B_k`` (``((), {})``
        for a model without inputs); a column of the wrong shape is a ``ValueError``."""
        if self.inputs is None:
            return (), {}
        decl, n = dict(self.inputs(p, control)), self.n_states(control)
        cols = {u: {int(k): jnp.asarray(b) for k, b in dict(terms).items()} for u, terms in decl.items()}
        bad = [f"{u}[{k}] {b.shape}" for u, t in cols.items() for k, b in t.items() if b.shape != (n,)]
        if bad:
            raise ValueError(f"{self.name}: inputs(p, {control!r}) columns must have shape ({n},): {', '.join(bad)}")
        powers = sorted({k for t in cols.values() for k in t})
        zero = jnp.zeros((n,), dtype=jnp.result_type(float))
        return tuple(cols), {k: jnp.stack([t.get(k, zero) for t in cols.values()], axis=1) for k in powers}

    def output_terms(self, p, control: str):
        """``(names, C)``: the outputs ``y = C x``, C of shape (n_out, n); the states by default."""
        n = self.n_states(control)
        if self.outputs is None:
            return self.states[control], jnp.eye(n, dtype=jnp.result_type(float))
        decl = {y: jnp.asarray(c) for y, c in dict(self.outputs(p, control)).items()}
        bad = [f"{y} {c.shape}" for y, c in decl.items() if c.shape != (n,)]
        if bad:
            raise ValueError(f"{self.name}: outputs(p, {control!r}) rows must have shape ({n},): {', '.join(bad)}")
        return tuple(decl), jnp.stack(list(decl.values()))

    def poly_matrix(self, p, control: str):
        """``E[i][j] = {(a, b): coefficient of lambda^a U^b}`` of ``U^s (lambda M - sum_k U^k A_k)`` (rows scaled)."""
        pattern, shift = descriptor_structure(self, control)
        M, A = self.terms(p, control)
        n = self.n_states(control)
        E = []
        for i in range(n):
            row = []
            for j in range(n):
                entry = {}
                if pattern[("M", i, j)]:
                    entry[(1, shift[i])] = M[i, j]
                for k, a in A.items():
                    if pattern[(k, i, j)]:
                        entry[(0, k + shift[i])] = -a[i, j]
                row.append(entry)
            E.append(row)
        return E

    def charpoly_in_speed(self, p, control: str):
        """``Q[a, b]``: the characteristic polynomial as a polynomial in lambda and U (one design)."""
        E = self.poly_matrix(p, control)
        return poly_det(E, self.n_states(control), u_degree(E))

    def charpoly_support(self, control: str) -> np.ndarray:
        """Static bool array of :meth:`charpoly_in_speed`'s shape: False where ``Q[a, b]`` is zero for
        every design (from the descriptor's structural nonzeros); read-only, computed once."""
        return charpoly_support(self, control)

    def design_speeds(self, p, controls: dict, lo, hi) -> dict:
        """Per-design outputs from the boundaries of each control (``controls[c]["boundary_*"]``):
        ``{"critical_speed": {name: m/s or NaN}}`` (plus the model's extras, e.g. a strategy case)."""
        if self.per_design is not None:
            return self.per_design.function(p, controls, lo, hi)
        crit = {}
        for k, cs in self.critical_speeds.items():
            ctrl = controls[cs.control]
            ok = ctrl["boundary_kind"] == BoundaryKind[cs.kind.upper()]
            if cs.direction is not None:
                ok = ok & (ctrl["boundary_direction"] == cs.direction)
            crit[k] = lowest_where(ctrl["boundary_speed"], ok)
        return {"critical_speed": crit}

    def validity(self, p):
        """:class:`Validity` code (int8) of a design: the model's own rules, else the generic ones;
        a design that passes them but whose descriptor has a non-finite entry is
        ``EQUATIONS_UNDEFINED`` (its equations do not exist there: never classified)."""
        if self.reason_codes is None:
            return generic_validity(self, p)
        code = self.reason_codes.kernel(p)
        return jnp.where((code == 0) & ~self.equations_defined(p), jnp.int8(Validity.EQUATIONS_UNDEFINED), code)

    def describe_undefined(self, p) -> str:
        """The non-finite entries of the descriptor at ``p`` (host-side, one design), in words."""
        bad = []
        for c in self.controls:
            M, A = self.terms(p, c)
            for name, m in [("M", M), *((f"A_{k}", a) for k, a in sorted(A.items()))]:
                m = np.asarray(m)
                for i, j in zip(*np.nonzero(~np.isfinite(m)), strict=True):
                    bad.append(f"{name}[{i}, {j}] = {m[i, j]}" + (f" ({c})" if len(self.controls) > 1 else ""))
        shown = ", ".join(bad[:6]) + (f" and {len(bad) - 6} more" if len(bad) > 6 else "")
        return f"equations undefined (non-finite descriptor) of {self.name}: {shown}"


def generic_validity(model: LinearModel, p):
    """Finite values and each parameter in its domain (the lowest failing code), then, for a
    design that passes those, a finite descriptor (else ``EQUATIONS_UNDEFINED``) and M positive
    definite for every control."""
    values = model.as_dict(p)
    code = table_validity(values, model.parameter_info)
    pd = True
    for c in model.controls:
        pd = pd & positive_definite(model.terms(p, c)[0])
    code = jnp.where((code == 0) & ~pd, jnp.int8(Validity.INERTIA_NOT_POSITIVE_DEFINITE), code)
    undefined = (code == 0) | (code == Validity.INERTIA_NOT_POSITIVE_DEFINITE)
    return jnp.where(undefined & ~model.equations_defined(p), jnp.int8(Validity.EQUATIONS_UNDEFINED), code)


def model_of(p) -> LinearModel:
    """The model a design belongs to, by its parameter pytree's type (``LinearModel(params_type=...)``).

    Parameters
    ----------
    p : pytree
        One design, e.g. :func:`jaxmoto.weir_125cc` or :func:`jaxmoto.whipple.meijaard_2007`.
    """
    model = _MODEL_OF_TYPE.get(type(p))
    if model is None:
        known = ", ".join(sorted(t.__name__ for t in _MODEL_OF_TYPE)) or "none"
        raise TypeError(f"cannot tell the model of a {type(p).__name__} design: pass the model first, "
                        f"f(model, p, ...) (parameter types that name their model: {known})")  # fmt: skip
    return model


def speed_ok(model: LinearModel, U):
    """Whether ``U`` is a valid forward speed of the model (finite; > 0, or >= 0 if it allows 0)."""
    U = jnp.asarray(U)
    return jnp.isfinite(U) & ((U >= 0) if model.min_speed == "nonnegative" else (U > 0))


def check_values(model: LinearModel, values: Mapping[str, float]) -> None:
    """Raise ``ValueError`` naming each value outside its parameter's domain (host-side, NumPy)."""
    bad = []
    for info in model.parameter_info:
        if info.name in values:
            v = values[info.name]
            if not math.isfinite(float(v)) or bool(violates(info.constraint, v, xp=np)):
                bad.append(f"{info.name} = {v} {info.unit} ({info.meaning}) {RULES.get(info.constraint, 'finite')}")
    if bad:
        raise ValueError(f"non-physical {model.name} parameters: " + "; ".join(bad))
