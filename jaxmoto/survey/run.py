"""Running a survey: chunks from an executor, written to HDF5 as they arrive, streamed to rerun.

:func:`run_survey` is the one entry point; behaviour comes in as objects (cf. diffrax): an
executor (this process, or :mod:`jaxmoto.executors`: a pool of spawned processes, or Dask), a
sink (:mod:`jaxmoto.outputs.sinks`, e.g. :class:`jaxmoto.outputs.rerun.SurveyStream`) and a
progress reporter (:mod:`jaxmoto.survey.progress`), the same kinds of object as the optimiser's.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path

from .._checks import require_x64
from .inprocess import InProcess
from .interruptible import STOP_SIGNALS, Abandoned, call
from .kernel import base_design_results
from .progress import reporter
from .sampling import prefetch
from .spec import SurveySpec

__all__ = ["STOP_SIGNALS", "SurveyInterrupted", "default_output", "run_survey"]


class SurveyInterrupted(KeyboardInterrupt):
    """A survey stopped by a signal (:data:`STOP_SIGNALS`) with every chunk it computed written.

    Attributes: ``path`` (the resumable file), ``chunks_left`` and ``n_chunks``, ``signum``;
    :attr:`exit_status` is the shell's convention for death by that signal (130 after SIGINT,
    143 after SIGTERM), which the CLI returns so that scripts and schedulers see the stop.
    """

    def __init__(self, path, chunks_left: int, n_chunks: int, signum: int):
        self.path, self.chunks_left, self.n_chunks, self.signum = Path(path), chunks_left, n_chunks, int(signum)
        self.at_once = False  #: True after a second signal: the chunks in flight were not waited for
        name = signal.Signals(self.signum).name
        if self.path.exists():
            text = f"{chunks_left} of {n_chunks} chunks left in {self.path}, which is consistent and resumable"
        else:  # stopped while the kernel compiled, before the file was created
            text = f"stopped before {self.path} was created; nothing was written"
        super().__init__(f"interrupted by {name}: {text}")

    @property
    def exit_status(self) -> int:
        return 128 + self.signum


def default_output(spec: SurveySpec) -> Path:
    return Path("results") / spec.name / f"{spec.name}.h5"


def run_survey(
    spec: SurveySpec,
    out=None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    chunk: int | None = None,
    executor=None,
    progress: bool = True,
    stream=None,
    on_chunk: Callable | None = None,
    force: bool = False,
    log: Callable[[str], None] | None = None,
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
    executor : executor object, optional
        Where chunks are computed: this process by default
        (:class:`jaxmoto.survey.inprocess.InProcess`, what :class:`jaxmoto.executors.LocalExecutor`
        does with one worker; ``LocalExecutor(workers=N)`` for N spawned processes, each pinned to
        its own core) or :class:`jaxmoto.executors.DaskExecutor`.  Anything with a method
        ``chunks(spec, pending, stop)`` yielding ``(k, rows, seconds)`` will do.
    progress : bool or reporter
        Show a progress bar (points/s, ETA) on stderr; or the reporter to show it with
        (:class:`jaxmoto.survey.progress.Progress`, the optimiser's too).
    stream : sink, optional
        Receives the run (:mod:`jaxmoto.outputs.sinks`): ``start``, ``log_chunk`` after every
        chunk is written, ``finish`` with the complete file, ``close``; e.g.
        :class:`jaxmoto.outputs.rerun.SurveyStream`.
    on_chunk : callable, optional
        ``on_chunk(k)`` after each chunk is written (used by tests to interrupt).
    log : callable, optional
        ``log(line)`` receives what the run says while it runs: that it compiles the kernel (and
        how long that took), that it is stopping after a signal.  Default: above the progress
        bar, and nothing without one.
    force : bool
        Skip the free-space check (:func:`jaxmoto.outputs.space.check_space`), for filesystems whose
        free-space figure is not reliable (network, quota-managed or compressing filesystems).

    Returns
    -------
    Path of the file.

    Raises
    ------
    SurveyInterrupted
        After SIGINT (Ctrl-C) or SIGTERM (what a batch scheduler sends before it kills a job),
        once the chunks in flight are written: the file stays consistent and ``resume=True``
        continues it.  The signal is heard at once, also while the kernel compiles (the run then
        stops before creating the file); a second signal stops without waiting for the chunks in
        flight (``at_once`` is then True), the file still resumable.  A subclass of
        :class:`KeyboardInterrupt`, so ``except Exception`` does not swallow it.
    jaxmoto.outputs.space.NotEnoughSpace
        Before computing anything, if the output filesystem has less free space than the run needs.
    jaxmoto.outputs.space.SurveyWriteError
        If writing fails (disk full, quota, I/O error); it says which chunks are saved, and
        ``resume=True`` continues once there is space.
    """
    from ..outputs.hdf5 import SurveyWriter, check_target, writer_lock
    from ..outputs.space import check_space

    require_x64()
    shown = reporter(progress)
    if executor is None:
        executor = InProcess()
    if not callable(getattr(executor, "chunks", None)):
        raise TypeError(f"executor must be an executor object (jaxmoto.executors.LocalExecutor or DaskExecutor), "
                        f"got {executor!r}")  # fmt: skip
    out = Path(out) if out is not None else default_output(spec)
    check_target(out, resume=resume, overwrite=overwrite)  # before a lock file or a compile: a clear refusal
    if chunk is not None:
        spec = spec.replace(chunk=int(chunk))
    elif resume and out.exists():
        spec = spec.replace(chunk=_stored_chunk(out, spec))
    stop = threading.Event()
    received: list[int] = []
    bar = None

    def say(message: str) -> None:
        if log is not None:
            log(message)
        elif bar is not None:
            bar.say(message)

    def on_signal(signum, frame):
        del frame
        name = signal.Signals(signum).name
        received.append(signum)
        if stop.is_set():  # the second one: stop now (the staged file is safe at any moment)
            raise _StopNow(signum)
        stop.set()
        say(f"{name}: stopping; what is computed is written and the file stays resumable (again: stop at once)")

    in_main = threading.current_thread() is threading.main_thread()
    previous = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS} if in_main else {}
    for sig in previous:
        signal.signal(sig, on_signal)
    importing = writer = None
    try:
        with writer_lock(out):
            if not force:
                check_space(out, spec, spec.model_info, resume=resume)
            connect = getattr(executor, "connect", None)
            if callable(connect):  # e.g. Dask: an unreachable scheduler fails before any file exists
                connect()
            # scipy.stats for the sampler, while the kernel for the base design loads (only where
            # this process samples: worker processes and Dask workers sample for themselves)
            importing = prefetch(spec) if getattr(executor, "workers", None) == 1 else None
            try:
                if resume and out.exists():
                    writer = SurveyWriter(out, spec, spec.model_info, resume=True)
                    bar = _progress(spec, len(writer.pending()), shown)
                    stop.kernel_notice = _KernelNotice(spec, say, bar)  # its first dispatch compiles
                else:
                    bar = _progress(spec, spec.n_chunks, shown)  # at once: compiling comes next
                    base = _base_results(spec, stop, _KernelNotice(spec, say, bar))
                    writer = SurveyWriter(out, spec, spec.model_info, resume=resume, overwrite=overwrite,
                                          base_results=lambda: base)  # fmt: skip
                pending = writer.pending()
                if stream is not None:
                    stream.start(spec, out)
                t0 = time.perf_counter()
                chunks = contextlib.closing(executor.chunks(spec, pending, stop))
                with chunks as computed:  # closed on an error too: nothing left running behind it
                    for k, rows, seconds in computed:
                        writer.write_chunk(k, rows, seconds)
                        if stream is not None:
                            stream.log_chunk(k, rows, done=int(writer.done.sum()), elapsed=time.perf_counter() - t0)
                        if bar is not None:
                            bar.advance(spec.chunk * spec.speeds.count if k < spec.n_chunks - 1
                                       else (spec.n_designs - k * spec.chunk) * spec.speeds.count)  # fmt: skip
                        if on_chunk is not None:
                            on_chunk(k)
                        # No break on Ctrl-C: the executors stop submitting and hand over the chunks
                        # already in flight, which are written rather than thrown away.
                if bar is not None:
                    bar.end()
                if writer.done.all():
                    writer.finalize()
                    if stream is not None:
                        stream.finish(out)
                else:
                    raise _interrupted(out, writer, spec, received)
            finally:
                if writer is not None:
                    writer.close()  # under the lock: no other writer opens it before this one has let go
    except (_StopNow, Abandoned) as exc:
        raise _interrupted(out, writer, spec, received, now=isinstance(exc, _StopNow)) from None
    finally:
        if callable(close := getattr(executor, "close", None)):
            close()  # a connection made for this run and not taken over by its chunks (an early error)
        if bar is not None:
            bar.end()  # idempotent
        if stream is not None:
            stream.close()  # idempotent: after finish() it does nothing
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if importing is not None:
            importing.join()  # never leave an import half done at interpreter exit (an early error)
    return out


class _StopNow(KeyboardInterrupt):
    """A second stop signal: raised by the handler wherever the main thread is (never inside XLA:
    long calls run on a helper thread, :mod:`jaxmoto.survey.interruptible`)."""


def _interrupted(out: Path, writer, spec: SurveySpec, received: list[int], now: bool = False) -> SurveyInterrupted:
    left = int((~writer.done).sum()) if writer is not None else spec.n_chunks
    exc = SurveyInterrupted(out, left, spec.n_chunks, received[0] if received else signal.SIGINT)
    exc.at_once = now
    return exc


#: Seconds after which the base design's computation is said to be compiling the kernel (a cached
#: kernel loads in well under this; compiling takes 10-60 s).
COMPILE_NOTICE_SECONDS = 1.0


class _KernelNotice:
    """Says that the kernel is being prepared when its first call is slow (10-60 s to compile,
    seconds to trace with a cached one), then how long that took; the progress bar says so too.
    Handed to the local executor as ``stop.kernel_notice`` for the first dispatch of a resumed
    run, whose file exists so that no base design is computed before it."""

    def __init__(self, spec: SurveySpec, say, bar):
        self.spec, self.say, self.bar, self.t0, self.noticed = spec, say, bar, time.perf_counter(), False

    def start(self) -> None:
        self.t0, self.noticed = time.perf_counter(), False

    def slow(self) -> None:
        self.noticed = True
        # Not "compiling" alone: with the kernel in the cache, tracing it still takes seconds.
        self.say(
            "preparing the survey kernel for this shape (the first run compiles it; later runs load it "
            "from the cache) ..."
        )
        if self.bar is not None:
            self.bar.describe(f"{self.spec.name} (preparing the kernel)")

    def ready(self) -> None:
        if self.noticed:
            self.say(f"kernel ready in {time.perf_counter() - self.t0:.1f} s")
            if self.bar is not None:
                self.bar.describe(self.spec.name)
        self.noticed = False


def _base_results(spec: SurveySpec, stop: threading.Event, notice: _KernelNotice) -> dict:
    """The base design's results (:func:`base_design_results`: the run's first call of the kernel,
    which compiles it), computed on a helper thread: a Ctrl-C meanwhile stops the run at once,
    before any file exists."""
    notice.start()
    base = call(base_design_results, spec, stop=stop, grace=0.0, slow=COMPILE_NOTICE_SECONDS, on_slow=notice.slow)
    notice.ready()
    return base


def _stored_chunk(out: Path, spec: SurveySpec) -> int:
    import h5py

    try:
        with h5py.File(out, "r") as f:
            return int(f.attrs["chunk_size"])
    except (OSError, KeyError):
        return spec.chunk


def _progress(spec: SurveySpec, n_pending: int, shown):
    """``shown`` with its bar begun over the survey's points, or ``None`` (no reporter, nothing to do)."""
    if shown is None or n_pending == 0:
        return None
    done_points = (spec.n_chunks - n_pending) * spec.chunk * spec.speeds.count
    shown.begin(spec.n_points, initial=min(done_points, spec.n_points), unit="pt", desc=spec.name, unit_scale=True,
                smoothing=0.1)  # fmt: skip
    return shown
