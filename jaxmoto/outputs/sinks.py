"""Where a run reports to: the sink protocol of surveys and optimisations, and rerun's sinks.

A *sink* is an object handed to a run (cf. diffrax: behaviour as objects, not strings):
:func:`jaxmoto.run_survey` takes one as ``stream=``, :func:`jaxmoto.optimize` as ``stream=``
beside its own HDF5 sink (:class:`jaxmoto.optimization.store.OptimisationFile`).  The run calls

``start(spec, out)``
    once, before the first result; ``out`` is the run's HDF5 file (``None``: an optimisation
    that writes none).
``log_chunk(k, rows, *, done, elapsed)``
    a survey, after chunk ``k`` is written (:meth:`jaxmoto.outputs.rerun.SurveyStream.log_chunk`).
``log_iteration(i, best, feasible_runs, current, feasible)``
    an optimisation, after evaluation ``i``
    (:meth:`jaxmoto.optimization.stream.OptimizeStream.log_iteration`).
``finish(result)``
    once, after the last result: a survey's complete file, an optimisation's
    :class:`~jaxmoto.optimization.result.OptimizeResult`.
``close()``
    always, also after an error or an interruption; idempotent.

:class:`Sink` does nothing at each of them, so a sink defines only what it uses.

:class:`RerunSink` is the one place a rerun recording is opened: written to a ``.rrd`` file
(``"save"``), streamed to a viewer it spawns (``"spawn"``, listening on 127.0.0.1 unless ``bind``
says otherwise, :mod:`jaxmoto.outputs.viewer`; ``rerun.spawn`` would bind 0.0.0.0) or to a
running one it connects out to (``"connect"``), always through its own
:class:`rerun.RecordingStream`, never the global one.  The survey's and the optimiser's streams
are its subclasses; they differ only in what they log.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

from . import viewer as _viewer

__all__ = ["MODES", "RerunSink", "Sink", "import_rerun"]


def import_rerun():
    """The ``rerun`` module, or a ``RuntimeError`` saying how to install it: rerun-sdk (several
    hundred MB with its viewer) is the ``rerun`` extra, needed only to stream or save recordings."""
    try:
        import rerun
    except ImportError as exc:
        raise RuntimeError("a rerun recording needs rerun-sdk: pip install 'jaxmoto[rerun]' "
                           "(or leave out --rerun; survey scripts: --no-rerun)") from exc  # fmt: skip
    return rerun


#: Where a :class:`RerunSink` sends its recording.
MODES = ("save", "spawn", "connect")


class Sink:
    """A sink that does nothing at any call of the protocol (module docstring); subclass it."""

    def start(self, spec, out) -> None:
        """Called once before the first result.

        Parameters
        ----------
        spec : jaxmoto.SurveySpec
            The run's definition.
        out : Path or None
            The run's HDF5 file (``None`` where it writes none).
        """

    def log_chunk(self, k: int, rows: dict, *, done: int, elapsed: float) -> None:
        """A survey's chunk ``k``, written.

        Parameters
        ----------
        k : int
            Chunk index.
        rows : dict
            Dataset path -> the chunk's rows.
        done : int
            Chunks complete so far.
        elapsed : float
            Seconds since the run started.
        """

    def log_iteration(self, i: int, best: float, feasible_runs: int, current, feasible) -> None:
        """An optimisation's evaluation ``i`` (0: the starting designs).

        Parameters
        ----------
        i : int
            The evaluation.
        best : float
            The best feasible value of the objective's quantity so far (NaN: none yet).
        feasible_runs : int
            Gradient runs at a feasible design.
        current : numpy.ndarray
            The objective's quantity at each run's current design.
        feasible : numpy.ndarray
            Whether each run's current design is feasible.
        """

    def finish(self, result) -> None:
        """Called once after the last result.

        Parameters
        ----------
        result : Path or jaxmoto.OptimizeResult
            A survey's complete file, or an optimisation's result.
        """

    def close(self) -> None:
        """Called always, last (idempotent)."""


class RerunSink(Sink):
    """A sink that owns a rerun recording and where it goes (module docstring).

    Parameters
    ----------
    mode : {"save", "spawn", "connect"}
        ``"save"``: write a ``.rrd`` file; ``"spawn"``: start a rerun viewer listening on ``bind``
        and stream to it over gRPC (without a display: a window-less gRPC server, see
        :mod:`jaxmoto.outputs.viewer`; it outlives the run, see :attr:`viewer`); ``"connect"``:
        stream to a running viewer over gRPC (connects out; listens on nothing).
    target : str or Path, optional
        ``"save"``: the ``.rrd`` path (default: the run's HDF5 file with suffix ``.rrd``, known at
        :meth:`open`).  ``"connect"``: the viewer's gRPC URL (default rerun's,
        ``"rerun+http://127.0.0.1:9876/proxy"``).  ``"spawn"``: the viewer's TCP port, 1..65535
        (default 9876).
    application_id : str
        rerun application id of the recording (the viewer groups recordings by it).
    bind : str, optional
        ``"spawn"`` only: the IP address the viewer listens on.  Default ``"127.0.0.1"``: only
        processes on this machine can reach it.  Anything wider (``"0.0.0.0"``, ``"::"``, a
        network address) is an explicit choice: anyone who can reach that address and port can
        read the stream and push data into the viewer.

    Raises
    ------
    ValueError
        For an unknown ``mode`` (naming it), a ``"spawn"`` target that is not a port number, a
        ``bind`` that is not an IP address, or a ``bind`` with a mode other than ``"spawn"``.
    """

    def __init__(self, mode: str = "save", target=None, *, application_id: str = "jaxmoto", bind: str | None = None):
        rr = import_rerun()

        if mode not in MODES:
            raise ValueError(f"unknown rerun stream mode {mode!r}; expected one of {', '.join(map(repr, MODES))}")
        if mode == "spawn" and target is not None:
            try:
                _viewer.check_port(target)
            except ValueError:
                raise ValueError(f"spawn mode: target must be a port number in 1..65535, got {target!r}") from None
        if bind is not None and mode != "spawn":
            raise ValueError(f"bind is the address a spawned viewer listens on: it needs mode 'spawn', not {mode!r}")
        #: Address the spawned viewer listens on (mode "spawn").
        self.bind = _viewer.check_bind(bind) if bind is not None else _viewer.LOOPBACK
        #: The started viewer (:class:`jaxmoto.outputs.viewer.Viewer`, mode "spawn", once :meth:`open`
        #: ran).  It keeps running after the run; ``stream.viewer.stop()`` ends it.
        self.viewer = None
        self.mode, self.target, self.application_id = mode, target, application_id
        #: The dedicated recording (never rerun's global one).
        self.recording = rr.RecordingStream(application_id)
        #: Path of the ``.rrd`` file (mode "save"), known once :meth:`open` ran.
        self.path: Path | None = None
        self._closed = False

    def open(self, name: str, out) -> None:
        """Send the recording where :attr:`mode` says and name it ``name``.

        Parameters
        ----------
        name : str
            The recording's name in the viewer.
        out : Path or None
            The run's HDF5 file: in mode ``"save"`` without a target the recording goes beside
            it, with suffix ``.rrd``.
        """
        rec = self.recording
        if self.mode == "save":
            if self.target is None and out is None:
                raise ValueError("rerun save mode needs the .rrd path as target when the run writes no file")
            self.path = Path(self.target) if self.target is not None else Path(out).with_suffix(".rrd")
            self.path.parent.mkdir(parents=True, exist_ok=True)
            rec.save(self.path)
        elif self.mode == "spawn":
            port = int(self.target) if self.target is not None else _viewer.DEFAULT_PORT
            self.viewer = _viewer.connect_spawned(rec, port, self.bind)
            what = "gRPC server without a window (no display)" if self.viewer.headless else "viewer"
            print(f"rerun: {what} pid {self.viewer.process.pid} listening on {self.viewer.bind}:{port}"
                  + (f"; view it with `rerun {self.viewer.url}`" if self.viewer.headless else ""),
                  file=sys.stderr)  # fmt: skip
        else:
            rec.connect_grpc(self.target)  # None: rerun's default URL
        rec.send_recording_name(name)

    def close(self) -> None:
        """Flush and close the recording (idempotent; ``finish`` calls it).

        Call it after an interrupted run to close the ``.rrd`` file cleanly.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self.recording.flush(timeout_sec=60.0)
        except RuntimeError as exc:  # e.g. a viewer that went away; a file sink never fails here
            if self.mode == "save":
                raise
            warnings.warn(f"rerun stream: could not flush to the viewer: {exc}", RuntimeWarning, stacklevel=2)
        self.recording.disconnect()
