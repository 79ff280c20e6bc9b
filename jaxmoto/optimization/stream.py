"""Live `rerun <https://rerun.io>`_ streaming of an optimisation's convergence.

:class:`OptimizeStream` is the ``stream`` of :func:`jaxmoto.optimize`: ``start`` once,
``log_iteration`` after every evaluation of the gradient runs, ``finish`` with the result.  Like
:class:`jaxmoto.outputs.rerun.SurveyStream` it writes a ``.rrd`` file (``"save"``), spawns a viewer
that listens on 127.0.0.1 unless ``bind`` says otherwise (``"spawn"``, :mod:`jaxmoto.outputs.viewer`;
``rerun.spawn`` would bind 0.0.0.0) or connects out to a running one (``"connect"``), through its
own :class:`rerun.RecordingStream`.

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

import sys
from pathlib import Path

import numpy as np
import rerun as rr

from ..outputs import viewer as _viewer

__all__ = ["MODES", "OptimizeStream"]

MODES = ("save", "spawn", "connect")


class OptimizeStream:
    """Streams an optimisation's convergence to rerun (see the module docstring).

    Parameters
    ----------
    mode : {"save", "spawn", "connect"}
        ``"save"``: write ``target`` (a ``.rrd`` path, required); ``"spawn"``: start a viewer listening
        on ``bind``:``target`` (a port, default 9876) and stream to it; ``"connect"``: stream to the
        viewer at the gRPC URL ``target`` (default rerun's, ``rerun+http://127.0.0.1:9876/proxy``).
    target : str, optional
        See ``mode``.
    bind : str, optional
        ``"spawn"`` only: the IP address the viewer listens on (default ``"127.0.0.1"``, this machine only).
    """

    def __init__(self, mode: str = "save", target=None, *, bind: str | None = None):
        if mode not in MODES:
            raise ValueError(f"unknown rerun stream mode {mode!r}; expected one of {', '.join(map(repr, MODES))}")
        if mode == "save" and target is None:
            raise ValueError("save mode needs the .rrd path as target")
        if mode == "spawn" and target is not None:
            _viewer.check_port(target)
        if bind is not None and mode != "spawn":
            raise ValueError(f"bind is the address a spawned viewer listens on: it needs mode 'spawn', not {mode!r}")
        self.mode, self.target = mode, target
        self.bind = _viewer.check_bind(bind) if bind is not None else _viewer.LOOPBACK
        self.viewer = None
        self.recording = rr.RecordingStream("jaxmoto")
        self._closed = False

    def start(self, spec) -> None:
        """Open the sink and log the summary."""
        rec = self.recording
        if self.mode == "save":
            Path(self.target).parent.mkdir(parents=True, exist_ok=True)
            rec.save(self.target)
        elif self.mode == "spawn":
            port = int(self.target) if self.target is not None else _viewer.DEFAULT_PORT
            self.viewer = _viewer.connect_spawned(rec, port, self.bind)
            where = f"{self.viewer.bind}:{port}"
            print(f"rerun: viewer pid {self.viewer.process.pid} listening on {where}", file=sys.stderr)
        else:
            rec.connect_grpc(self.target)
        rec.send_recording_name(f"optimize {spec.name}")
        obj = spec.objective
        text = (
            f"optimize {spec.name}: model {spec.model_info.name}, {obj.describe()}; over "
            + ", ".join(f"{a.name} in [{a.min:g}, {a.max:g}]" for a in spec.parameters)
            + f"; {obj.starts} runs x {obj.iterations} steps from {spec.n_designs} {spec.sampling.method} designs"
        )
        rec.log("/optimize/summary", rr.TextLog(text, level=rr.TextLogLevel.INFO), static=True)

    def log_iteration(self, i: int, best: float, feasible_runs: int, current, feasible) -> None:
        """Log evaluation ``i``: the best feasible value so far, each run's current value, the feasible count."""
        rec = self.recording
        rec.set_time("iteration", sequence=i)
        if np.isfinite(best):
            rec.log("/optimize/best", rr.Scalars(best))
        rec.log("/optimize/feasible_runs", rr.Scalars(float(feasible_runs)))
        for k, v in enumerate(np.asarray(current, dtype=np.float64)):
            if np.isfinite(v):
                rec.log(f"/optimize/runs/{k}", rr.Scalars(v))

    def finish(self, result) -> None:
        """Log the best design as TOML ``[overrides]`` and close."""
        self.recording.log("/optimize/result", rr.TextLog(result.overrides_toml(), level=rr.TextLogLevel.INFO))
        self.close()

    def close(self) -> None:
        """Flush and close the recording (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.recording.flush(timeout_sec=60.0)
        self.recording.disconnect()
