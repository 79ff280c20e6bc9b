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

A constraint is one string ``"<quantity> <op> <right>"``: ``<op>`` is ``>=`` or ``<=``, ``<right>``
a number (in the quantity's units) or another quantity (the same units), e.g.
``"critical_speed/free_divergence >= critical_speed/fixed"`` (strategy case B or C).  A design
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

__all__ = ["DISTANCE", "OPS", "SENSES", "Constraint", "Objective", "objective_from_table"]


#: The optimiser's own quantity: relative distance of the varied parameters from the base design.
DISTANCE = "distance_to_base"

SENSES = ("max", "min")

OPS = (">=", "<=")

_CONSTRAINT = re.compile(r"^\s*(?P<lhs>[A-Za-z0-9_/]+)\s*(?P<op>>=|<=)\s*(?P<rhs>\S+)\s*$")

#: Defaults of the optimiser's settings (also in :class:`jaxmoto.survey.spec_schema.ObjectiveTable`).
DEFAULTS = {"starts": 16, "iterations": 200, "learning_rate": 0.05, "top": 10}


@dataclasses.dataclass(frozen=True)
class Constraint:
    """``lhs op rhs``: ``lhs`` a quantity, ``rhs`` a number or a quantity (``rhs_quantity``)."""

    lhs: str
    op: str
    rhs: float | str

    @property
    def rhs_quantity(self) -> bool:
        return isinstance(self.rhs, str)

    def __str__(self) -> str:
        return f"{self.lhs} {self.op} {self.rhs if self.rhs_quantity else repr(float(self.rhs))}"

    def slack(self, q: dict) -> float:
        """How far the constraint is satisfied (>= 0: satisfied; NaN where a quantity is NaN), in
        the quantity's units: ``lhs - rhs`` for ``>=``, ``rhs - lhs`` for ``<=``."""
        right = q[self.rhs] if self.rhs_quantity else self.rhs
        return (q[self.lhs] - right) if self.op == ">=" else (right - q[self.lhs])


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
            out += [c.lhs] + ([c.rhs] if c.rhs_quantity else [])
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
            for name in (c.lhs, c.rhs) if c.rhs_quantity else (c.lhs,):
                check_quantity_or_distance(model, name, key)
            if not c.rhs_quantity and not math.isfinite(c.rhs):
                raise SpecError(f"{key}: the bound must be a finite number, got {c.rhs}")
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
    """``"<quantity> >= <number | quantity>"`` (or ``<=``) as a :class:`Constraint`; SpecError naming ``where``."""
    if not isinstance(text, str):
        raise SpecError(f'{where} must be a string such as "critical_speed/fixed <= 30", got {text!r}')
    m = _CONSTRAINT.match(text)
    if not m:
        raise SpecError(f'{where} = {text!r}: expected "<quantity> >= <number or quantity>" (or <=)')
    rhs = m["rhs"]
    try:
        value: float | str = float(rhs)
    except ValueError:
        value = rhs
    return Constraint(m["lhs"], m["op"], value)


def objective_from_table(t) -> Objective:
    """An :class:`Objective` (not yet validated against a spec) from the msgspec table."""
    constraints = tuple(parse_constraint(c, f"objective.constraints[{i}]") for i, c in enumerate(t.constraints))
    return Objective(quantity=t.quantity, sense=t.sense, target=t.target, constraints=constraints, starts=t.starts,
                     iterations=t.iterations, learning_rate=t.learning_rate, top=t.top)  # fmt: skip
