"""Live `rerun <https://rerun.io>`_ streaming of an optimisation's convergence.

:class:`OptimizeStream` is the ``stream`` of :func:`jaxmoto.optimize`: ``start`` once,
``log_iteration`` after every evaluation of the gradient runs, ``finish`` with the result (the
sink protocol of :mod:`jaxmoto.outputs.sinks`).  Where the recording goes (``"save"``,
``"spawn"``, ``"connect"``) is :class:`~jaxmoto.outputs.sinks.RerunSink`'s, as for
:class:`jaxmoto.outputs.rerun.SurveyStream`.

Timeline ``iteration`` (sequence: the evaluation, 0 = the starting designs).  Entities
(``<q>``: the objective's quantity, m/s; ``distance_to_base`` dimensionless):

``/optimize/summary``            static ``TextLog``: the spec, the objective and the constraints.
``/optimize/best``               ``Scalars``: the best feasible ``<q>`` found so far.
``/optimize/runs``               ``Scalars``, one series per gradient run (``/optimize/runs/<k>``):
                                 ``<q>`` at the run's current design (NaN where undefined).
``/optimize/feasible_runs``      ``Scalars``: runs at a feasible design.
``/optimize/result``             ``TextLog`` at the last iteration: the best design as TOML ``[overrides]``.
"""

from __future__ import annotations

import numpy as np

from ..outputs.sinks import RerunSink, import_rerun

rr = import_rerun()  # the rerun extra: a one-line error naming it where it is not installed

__all__ = ["OptimizeStream"]


class OptimizeStream(RerunSink):
    """Streams an optimisation's convergence to rerun (see the module docstring).

    Its parameters (``mode``, ``target``, ``application_id``, ``bind``) say where the recording
    goes: :class:`jaxmoto.outputs.sinks.RerunSink`.  In mode ``"save"`` without a target the
    recording is the optimisation file's path with suffix ``.rrd`` (an optimisation that writes
    no file needs a target).
    """

    def start(self, spec, out=None) -> None:
        """Open the sink and log the summary.

        Parameters
        ----------
        spec : jaxmoto.SurveySpec
            The optimisation's definition (with its ``[objective]``).
        out : Path, optional
            The optimisation file, if one is written.
        """
        rec = self.recording
        self.open(f"optimize {spec.name}", out)
        obj = spec.objective
        text = (
            f"optimize {spec.name}: model {spec.model_info.name}, {obj.describe()}; over "
            + ", ".join(f"{a.name} in [{a.min:g}, {a.max:g}]" for a in spec.parameters)
            + f"; {obj.starts} runs x {obj.iterations} steps from {spec.n_designs} {spec.sampling.method} designs"
        )
        rec.log("/optimize/summary", rr.TextLog(text, level=rr.TextLogLevel.INFO), static=True)

    def log_iteration(self, i: int, best: float, feasible_runs: int, current, feasible) -> None:
        """Log evaluation ``i``: the best feasible value so far, each run's current value, the feasible count
        (arguments: :meth:`jaxmoto.outputs.sinks.Sink.log_iteration`)."""
        rec = self.recording
        rec.set_time("iteration", sequence=i)
        if np.isfinite(best):
            rec.log("/optimize/best", rr.Scalars(best))
        rec.log("/optimize/feasible_runs", rr.Scalars(float(feasible_runs)))
        for k, v in enumerate(np.asarray(current, dtype=np.float64)):
            if np.isfinite(v):
                rec.log(f"/optimize/runs/{k}", rr.Scalars(v))

    def finish(self, result) -> None:
        """Log the best design as TOML ``[overrides]`` and close.

        Parameters
        ----------
        result : jaxmoto.OptimizeResult
            What the optimisation found.
        """
        self.recording.log("/optimize/result", rr.TextLog(result.overrides_toml(), level=rr.TextLogLevel.INFO))
        self.close()
