"""Typed extension points of the model protocol: the optional machinery a model may supply beyond
its descriptor (:class:`jaxmoto.LinearModel`), each a small frozen object checked when the model
is built, so that a missing or inconsistent piece is a one-line ``ValueError`` there, not a
``KeyError`` deep in a survey.

* :class:`ReasonCodes` -- the model's own validity rules with richer reason codes;
* :class:`PerDesign` -- per-design outputs the model computes itself from its boundaries (closed
  forms of critical speeds, a categorical output with its code table, :class:`DesignOutput`);
* :class:`SteadyState` -- steady-state gains with their units;
* :class:`Consistency` -- derived parameters a survey may recompute from the others.

The core contract stays ``descriptor(p, control) -> (M, {k: A_k})``; none of these is needed to
survey a model.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

__all__ = ["Consistency", "DesignOutput", "PerDesign", "ReasonCodes", "SteadyState"]


def _require_callable(owner: str, name: str, f) -> None:
    if not callable(f):
        raise ValueError(f"{owner}.{name} must be a function, got {f!r}")


@dataclasses.dataclass(frozen=True)
class ReasonCodes:
    """A model's own validity rules.

    Parameters
    ----------
    kernel : callable
        ``kernel(p) -> int8`` :class:`jaxmoto.Validity` code of one design (pure jnp, vmap-able):
        0 valid, else the reason.  It must include the generic rules (finite values, domains, a
        positive definite mass matrix); the engine adds ``EQUATIONS_UNDEFINED`` itself.
    describe : callable, optional
        ``describe(p, code) -> str`` (host side, one design): the reason in words, for errors.
    """

    kernel: Callable
    describe: Callable | None = None

    def __post_init__(self):
        _require_callable("ReasonCodes", "kernel", self.kernel)
        if self.describe is not None:
            _require_callable("ReasonCodes", "describe", self.describe)


@dataclasses.dataclass(frozen=True)
class DesignOutput:
    """A categorical per-design output of :class:`PerDesign`, stored as int8 under
    ``/designs/<name>`` with its code table as CF ``flag_values``/``flag_meanings``.

    Parameters
    ----------
    name : str
        Key in the dict :attr:`PerDesign.function` returns, and the dataset name (letters,
        digits, ``_``).
    doc : str
        Meaning, stored as the dataset's ``long_name``.
    codes : mapping
        ``code -> name`` (int -> str) of every value the output takes; an invalid design gets
        :attr:`fill`.
    fill : int
        Code of a design that was not computed or is invalid (default -1).
    """

    name: str
    doc: str
    codes: Mapping[int, str]
    fill: int = -1

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.replace("_", "").isalnum():
            raise ValueError(f"DesignOutput name must be letters, digits and _, got {self.name!r}")
        codes = {int(k): str(v) for k, v in dict(self.codes).items()}
        if not codes:
            raise ValueError(f"DesignOutput {self.name!r}: codes must name at least one code")
        if not all(-128 <= k <= 127 for k in [*codes, self.fill]):
            raise ValueError(f"DesignOutput {self.name!r}: codes and fill must fit in int8")
        object.__setattr__(self, "codes", codes)


@dataclasses.dataclass(frozen=True)
class PerDesign:
    """Per-design outputs a model computes itself from the boundaries of its controls.

    Parameters
    ----------
    function : callable
        ``function(p, controls, lo, hi) -> {"critical_speed": {name: m/s}, <output>: int8, ...}``
        (pure jnp, one design): ``controls[c]`` holds the boundary arrays ``"boundary_speed"``,
        ``"boundary_kind"``, ``"boundary_direction"`` of control ``c`` within ``[lo, hi]`` m/s; a
        speed that does not exist in the range is NaN.  It replaces the lowest-boundary rule of
        :class:`jaxmoto.CriticalSpeed` (for closed forms such as Yeh & Chen's U_c).
    speed_docs : mapping
        ``name -> meaning`` of every critical speed it returns, in order.
    outputs : tuple of DesignOutput
        Its categorical outputs (default none).
    """

    function: Callable
    speed_docs: Mapping[str, str]
    outputs: tuple[DesignOutput, ...] = ()

    def __post_init__(self):
        _require_callable("PerDesign", "function", self.function)
        docs = {str(k): str(v) for k, v in dict(self.speed_docs).items()}
        if not docs:
            raise ValueError("PerDesign.speed_docs must name at least one critical speed")
        object.__setattr__(self, "speed_docs", docs)
        outputs = tuple(self.outputs)
        bad = [o for o in outputs if not isinstance(o, DesignOutput)]
        if bad:
            raise ValueError(f"PerDesign.outputs must be DesignOutput objects, got {bad[0]!r}")
        names = [o.name for o in outputs]
        if len(set(names)) != len(names) or "critical_speed" in names:
            raise ValueError(f"PerDesign.outputs: names must be distinct and not 'critical_speed', got {names}")
        object.__setattr__(self, "outputs", outputs)


@dataclasses.dataclass(frozen=True)
class SteadyState:
    """Steady-state gains of a model, with their units (stored by surveys with ``store.gains``).

    Parameters
    ----------
    kernel : callable
        ``kernel(p, U, control) -> {input: {output: gain}}`` (pure jnp, one design and speed).
    gains : mapping
        ``control -> {input: (output, ...)}``: the keys ``kernel`` returns for each control.
    input_units, output_units : mapping
        ``name -> units`` of every input and output named in ``gains``; a gain is stored in
        ``output units / input units``.
    """

    kernel: Callable
    gains: Mapping[str, Mapping[str, tuple[str, ...]]]
    input_units: Mapping[str, str]
    output_units: Mapping[str, str]

    def __post_init__(self):
        _require_callable("SteadyState", "kernel", self.kernel)
        gains = {str(c): {str(i): tuple(o) for i, o in dict(g).items()} for c, g in dict(self.gains).items()}
        object.__setattr__(self, "gains", gains)
        for kind, units, names in (("input", self.input_units, {i for g in gains.values() for i in g}),
                                   ("output", self.output_units,
                                    {o for g in gains.values() for outs in g.values() for o in outs})):  # fmt: skip
            missing = sorted(names - set(units))
            if missing:
                raise ValueError(f"SteadyState: no {kind}_units for {', '.join(map(repr, missing))}")


@dataclasses.dataclass(frozen=True)
class Consistency:
    """Derived parameters a survey or an optimisation may recompute from the others
    (``consistent = [...]`` in a spec).

    Parameters
    ----------
    function : callable
        ``function(p, fields) -> p`` (pure jnp, works on traced values): ``p`` with each
        parameter of ``fields`` recomputed from the others.
    fields : tuple of str
        The parameters it can recompute.
    """

    function: Callable
    fields: tuple[str, ...]

    def __post_init__(self):
        _require_callable("Consistency", "function", self.function)
        object.__setattr__(self, "fields", tuple(str(f) for f in self.fields))
        if not self.fields:
            raise ValueError("Consistency.fields must name at least one parameter")
