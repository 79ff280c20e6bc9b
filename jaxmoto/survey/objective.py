"""The ``[objective]`` table of a survey spec: what :func:`jaxmoto.optimize` maximises, minimises or targets.

::

    [objective]
    quantity = "stable_width/free"     # a per-design quantity (jaxmoto.survey.quantities), or "distance_to_base"
    sense = "max"                      # "max" | "min"; or instead: target = 7.5
    constraints = ["critical_speed/free_divergence >= 12",
                   "critical_speed/free_divergence >= critical_speed/fixed"]
    starts = 16                        # gradient runs, started from the best designs of [sampling]
    iterations = 200                   # projected-Adam steps of every run
    learning_rate = 0.05               # first step, as a fraction of each parameter's range
    top = 10                           # designs reported (and checked by the independent route)

``quantity`` is one of :func:`jaxmoto.survey.quantities.quantity_names` of the model --
``critical_speed/<name>`` (m/s, NaN where none lies in the speed range) or
``stable_width/<control>`` (m/s, the widest stable speed interval, 0 where none) -- or
``distance_to_base`` (dimensionless): the root sum of squares of the relative changes of the varied
parameters from the base design, ``sqrt(sum_i ((x_i - x0_i) / s_i)^2)`` with ``s_i = |x0_i|``, or
the parameter's range width ``max_i - min_i`` where the base value is 0 (the optimiser's own
quantity, for "the nearest design that ..."; surveys do not store it).

Exactly one of ``sense`` and ``target`` is given: ``target = v`` minimises ``|q - v|``.

A constraint is one string ``"<left> <op> <right>"``: ``<op>`` is ``>=`` or ``<=``, each side a
quantity or a number, or several joined by ``+`` and ``-`` (all in the same units), e.g.
``"critical_speed/free_divergence >= 12"``, ``"critical_speed/free_divergence >=
critical_speed/fixed"`` (strategy case B or C) or ``"critical_speed/free_oscillatory +
stable_width/free >= critical_speed/fixed"``.  A design
where a quantity of a constraint or the objective is NaN (it does not exist, or the design is not
physical) is infeasible.  Malformed entries are a :class:`SpecError` naming the key
(``objective.constraints[1]``).  The optimiser varies only range axes (``min``/``max``): an axis
given as ``values`` cannot be optimised over.
"""

from __future__ import annotations

import dataclasses
import math
import re

from .quantities import check_quantity, quantity_names
from .spec_schema import SpecError

__all__ = ["DISTANCE", "OPS", "SENSES", "Constraint", "Objective", "objective_from_table", "parse_constraint"]


#: The optimiser's own quantity: relative distance of the varied parameters from the base design.
DISTANCE = "distance_to_base"

SENSES = ("max", "min")

OPS = (">=", "<=")

_TERM = re.compile(r"\s*([+-]?)\s*([A-Za-z_][A-Za-z0-9_/]*|[0-9.]+(?:[eE][+-]?[0-9]+)?)\s*")

#: Defaults of the optimiser's settings (also in :class:`jaxmoto.survey.spec_schema.ObjectiveTable`).
DEFAULTS = {"starts": 16, "iterations": 200, "learning_rate": 0.05, "top": 10}


@dataclasses.dataclass(frozen=True)
class Constraint:
    """``left op right``, each side a sum of quantities and numbers: held as
    ``slack = sum_i coef_i * term_i >= 0`` (``left - right`` for ``>=``, ``right - left`` for ``<=``),
    ``terms`` pairs ``(coef, quantity name)`` or ``(number, None)``."""

    text: str  #: as written, blanks normalised
    terms: tuple[tuple[float, str | None], ...]

    def __str__(self) -> str:
        return self.text

    @property
    def names(self) -> tuple[str, ...]:
        """The quantities it reads, in order."""
        return tuple(dict.fromkeys(n for _, n in self.terms if n is not None))

    @property
    def lhs(self) -> str:
        """The first quantity (whose units scale its violation)."""
        return self.names[0]

    def slack(self, q: dict):
        """How far the constraint is satisfied (>= 0: satisfied; NaN where a quantity is NaN), in
        the quantities' units."""
        return sum(c * (q[n] if n is not None else 1.0) for c, n in self.terms)

    def dslack(self, jac: dict):
        """Its gradient from the quantities' Jacobians."""
        return sum(c * jac[n] for c, n in self.terms if n is not None)


@dataclasses.dataclass(frozen=True)
class Objective:
    """A validated ``[objective]`` table (see the module docstring)."""

    quantity: str
    sense: str | None = None
    target: float | None = None
    constraints: tuple[Constraint, ...] = ()
    starts: int = DEFAULTS["starts"]
    iterations: int = DEFAULTS["iterations"]
    learning_rate: float = DEFAULTS["learning_rate"]
    top: int = DEFAULTS["top"]

    @property
    def mode(self) -> str:
        """``"max"``, ``"min"`` or ``"target"``."""
        return "target" if self.target is not None else self.sense

    @property
    def quantities(self) -> tuple[str, ...]:
        """Every quantity the objective and its constraints read, objective first."""
        out = [self.quantity]
        for c in self.constraints:
            out += list(c.names)
        return tuple(dict.fromkeys(out))

    def score(self, q) -> float:
        """Larger is better: ``q`` (max), ``-q`` (min), ``-|q - target|`` (target)."""
        if self.mode == "max":
            return q
        if self.mode == "min":
            return -q
        return -abs(q - self.target)

    def describe(self) -> str:
        what = f"{self.sense} {self.quantity}" if self.target is None else f"target {self.quantity} = {self.target:g}"
        return what + "".join(f"; {c}" for c in self.constraints)

    def to_dict(self) -> dict:
        d = {"quantity": self.quantity}
        d.update({"sense": self.sense} if self.target is None else {"target": self.target})
        d["constraints"] = [str(c) for c in self.constraints]
        d.update(starts=self.starts, iterations=self.iterations, learning_rate=self.learning_rate, top=self.top)
        return d

    def validate(self, spec) -> None:
        """:class:`SpecError` naming the key for anything that does not fit ``spec`` (its model and axes)."""
        model = spec.model_info
        check_quantity_or_distance(model, self.quantity, "objective.quantity")
        if (self.sense is None) == (self.target is None):
            raise SpecError('objective: give exactly one of sense = "max" | "min" and target = <value>')
        if self.sense is not None and self.sense not in SENSES:
            raise SpecError(f'objective.sense: expected "max" or "min", got {self.sense!r}')
        if self.target is not None and not math.isfinite(self.target):
            raise SpecError(f"objective.target must be a finite number, got {self.target}")
        for i, c in enumerate(self.constraints):
            key = f"objective.constraints[{i}]"
            for name in c.names:
                check_quantity_or_distance(model, name, key)
        for key, low in (("starts", 1), ("iterations", 0), ("top", 1)):
            v = getattr(self, key)
            if not (isinstance(v, int) and v >= low):
                raise SpecError(f"objective.{key} must be an integer >= {low}, got {v!r}")
        if not (math.isfinite(self.learning_rate) and 0 < self.learning_rate <= 1):
            raise SpecError(f"objective.learning_rate must be in (0, 1] (a fraction of each range), "
                            f"got {self.learning_rate}")  # fmt: skip
        if not spec.parameters:
            raise SpecError("objective: needs at least one varied parameter (a [parameters] range) to optimise over")
        for a in spec.parameters:
            if a.values is not None:
                raise SpecError(f"parameters.{a.name}: lists values; the optimiser needs a range "
                                f"(min and max) for every varied parameter")  # fmt: skip


def check_quantity_or_distance(model, name, where: str) -> str:
    """``name`` if it is a per-design quantity of ``model`` or :data:`DISTANCE`, else a SpecError naming ``where``."""
    if name == DISTANCE:
        return name
    try:
        return check_quantity(model, name, where)
    except SpecError:
        raise SpecError(f"{where}: {name!r} is not a quantity of {model.name}; expected one of: "
                        f"{', '.join((*quantity_names(model), DISTANCE))}") from None  # fmt: skip


def parse_constraint(text, where: str) -> Constraint:
    """``"<side> >= <side>"`` (or ``<=``), each side terms joined by ``+``/``-``, a term a quantity or a
    number, as a :class:`Constraint`; a SpecError naming ``where`` for anything else."""
    form = '"<quantity> >= <number or quantity>" (or <=; a side may add or subtract terms)'
    if not isinstance(text, str):
        raise SpecError(f'{where} must be a string such as "critical_speed/fixed <= 30", got {text!r}')
    ops = [op for op in OPS if op in text]
    if len(ops) != 1 or text.count(ops[0]) != 1:
        raise SpecError(f"{where} = {text!r}: expected {form}")
    left, right = text.split(ops[0])
    terms = []
    for side, sign in ((left, 1.0), (right, -1.0)):
        pos, first = 0, True
        if not side.strip():
            raise SpecError(f"{where} = {text!r}: expected {form}")
        while pos < len(side):
            m = _TERM.match(side, pos)
            if not m or m.end() == pos or (not first and not m[1]):
                raise SpecError(f"{where} = {text!r}: expected {form}")
            coef = sign * (-1.0 if m[1] == "-" else 1.0) * (1.0 if ops[0] == ">=" else -1.0)
            word = m[2]
            try:
                value = float(word)
            except ValueError:
                terms.append((coef, word))
            else:
                if not math.isfinite(value):
                    raise SpecError(f"{where} = {text!r}: numbers must be finite")
                terms.append((coef * value, None))
            pos, first = m.end(), False
    if all(n is None for _, n in terms):
        raise SpecError(f"{where} = {text!r}: names no quantity")
    return Constraint(" ".join(text.split()), tuple(terms))


def objective_from_table(t) -> Objective:
    """An :class:`Objective` (not yet validated against a spec) from the msgspec table."""
    constraints = tuple(parse_constraint(c, f"objective.constraints[{i}]") for i, c in enumerate(t.constraints))
    return Objective(quantity=t.quantity, sense=t.sense, target=t.target, constraints=constraints, starts=t.starts,
                     iterations=t.iterations, learning_rate=t.learning_rate, top=t.top)  # fmt: skip
