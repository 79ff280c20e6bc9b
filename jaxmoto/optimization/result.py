"""What :func:`jaxmoto.optimize` returns (:class:`OptimizeResult`, its :class:`Design` rows) and
raises (:class:`OptimizeError`): the room below both the run (:mod:`.run`) and the optimisation
file (:mod:`.store`), so that neither needs the other."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from .independent import ATOL

if TYPE_CHECKING:
    from ..survey.spec import SurveySpec

__all__ = ["Design", "OptimizeError", "OptimizeResult"]


class OptimizeError(RuntimeError):
    """No design could be reported: none valid to start from, none feasible, or none that the
    independent route confirms."""


@dataclasses.dataclass(frozen=True)
class Design:
    """One reported design: its varied parameters and quantities by both routes."""

    values: dict  #: varied parameter -> value (SI units)
    quantities: dict  #: quantity -> value by the survey kernel (m/s; distance_to_base dimensionless)
    independent: dict  #: quantity -> value by the independent route (LAPACK eigenvalues + brentq)
    value: float  #: the objective's quantity (kernel)
    feasible: bool  #: constraints satisfied by the kernel's quantities
    verified: bool  #: both routes agree on the objective's and constraints' quantities and it is feasible by both
    #: control -> [(low, high), ...] m/s, by the independent route
    stable_intervals: dict = dataclasses.field(default_factory=dict)
    note: str = ""  #: why it is not verified, if it is not


@dataclasses.dataclass(frozen=True)
class OptimizeResult:
    """What :func:`optimize` found (see the module docstring)."""

    spec: SurveySpec
    best: dict  #: varied parameter -> value of the best verified design
    value: float  #: the objective's quantity at ``best`` (kernel)
    independent_value: float  #: the same by the independent route
    top: tuple[Design, ...]  #: the best distinct designs, best first (``best`` is the first verified)
    #: "value", "feasible_runs", "penalty", "learning_rate", "seconds" (since the start, sampling
    #: included), "rejected_steps" (runs whose last step led to a non-finite loss or gradient and
    #: was taken back): arrays over the evaluations 0..iterations
    history: dict
    starts: dict  #: varied parameter -> (starts,) values the gradient runs started from
    n_sampled: int  #: designs of [sampling] evaluated to pick the starts
    n_sampled_feasible: int
    seconds: dict  #: wall time of "sampling", "descent" and "check" (the independent route)
    tolerance: float = ATOL  #: m/s: agreement required between the two routes

    @property
    def objective(self):
        return self.spec.objective

    @property
    def bounded_by(self) -> str:
        """``""``, or why the optimum is set by the speed range (:func:`.bounds.speed_range_bound`)."""
        from .bounds import speed_range_bound

        b = next(d for d in self.top if d.verified)
        return speed_range_bound(self.spec, self.objective.quantity, self.value, b.stable_intervals)

    def overrides(self) -> dict:
        """The spec's overrides with the best design's varied parameters added."""
        return dict(sorted({**dict(self.spec.overrides), **self.best}.items()))

    def overrides_toml(self) -> str:
        """The best design as a TOML ``[overrides]`` table (the spec's own overrides included), to paste
        into a spec in place of its ``[overrides]`` once the varied parameters are fixed."""
        b = next(d for d in self.top if d.verified)
        obj = self.objective
        head = (f"# {self.spec.name}: {obj.describe()}\n# best: {obj.quantity} = {self.value!r} (independent route "
                f"{b.independent.get(obj.quantity, self.value)!r})\n")  # fmt: skip
        return head + "[overrides]\n" + "".join(f"{k} = {v!r}\n" for k, v in self.overrides().items())
