"""Command line: ``python -m jaxmoto {survey,inspect,sensitivity,optimize,bench} ...``.

``survey SPEC.toml [--out PATH] [--resume] [--overwrite] [--rerun save|spawn [PORT]|connect [ADDR]]
[--rerun-bind ADDR] [--chunk N] [--workers N] [--executor local|dask] [--scheduler ADDRESS] [--no-progress]
[--force]`` runs a survey into HDF5 with a progress bar; Ctrl-C (SIGINT) or SIGTERM stops it after
the chunks in flight with the file consistent and resumable (heard at once, also while the kernel
compiles; a second one stops without waiting for the chunks in flight).  ``inspect FILE.h5`` summarises a
result.  ``optimize SPEC.toml [--out PATH] [--overwrite] [--rerun save|spawn [PORT]|connect [URL]]
[--rerun-bind ADDR] [--no-progress]`` optimises the spec's ``[objective]`` (:func:`jaxmoto.optimize`),
writes the optimisation file (default ``results/<name>/<name>.optimize.h5``) and prints the best
design as a TOML ``[overrides]`` table on stdout.  ``bench`` measures throughput.

``sensitivity FILE.h5 --quantity Q [--png PATH] [--nan raise|drop|VALUE] [--no-store]`` computes
the Sobol indices of the per-design quantity ``Q`` (``critical_speed/<name>`` or
``stable_width/<control>``) of a finished ``saltelli`` survey (:func:`jaxmoto.sobol_indices`),
prints them sorted by the total index, writes a bar chart (default ``FILE_sobol_<Q>.png`` next
to the file) and stores them in the file as ``/sensitivity/<Q>/`` (replacing an earlier run's).

A full disk: ``survey`` refuses to start when the output filesystem has less free space than
the run needs (``--force`` skips the check), and a write that fails anyway (disk full, quota,
I/O error) ends with the error, what is saved and the command that continues it.

The output folder is created when it does not exist (the header line says so).

Exit status: 0 done; 2 an error, one line on stderr; 74 (``EXIT_IO_ERROR``, sysexits' EX_IOERR)
not enough space, an output folder that cannot be written (read-only, no permission) or a failed
write; 128 + the signal's number (130 SIGINT, 143 SIGTERM) after an interruption, with the command
that continues the run on stderr; 141 (128 + SIGPIPE), silently, when the reader of stdout has
gone (``inspect X.h5 | head -1``).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import signal
import sys
import warnings
from pathlib import Path

from .analyze_cli import add_parser as add_analyze_parser
from .analyze_cli import run as run_analyze

__all__ = ["EXIT_IO_ERROR", "main"]

#: Exit status when the output cannot be written: not enough free space, or a write failed.
EXIT_IO_ERROR = 74


class _RerunArgs(argparse.Action):
    """``--rerun MODE [ARG]``, which takes what follows it: a survey definition typed after it
    (``--rerun save spec.toml``) would be taken as its argument and then reported missing."""

    def __call__(self, parser, namespace, values, option_string=None):
        toml = next((v for v in values if v.endswith(".toml")), None)
        if toml is not None:
            parser.error(
                f"{option_string} took {toml!r} as its argument: put the survey definition before "
                f"{option_string} (... {toml} {option_string} {' '.join(v for v in values if v != toml)})"
            )
        setattr(namespace, self.dest, values)


def _add_sink_options(p, what: str) -> None:
    """The sink options of a command that writes HDF5 (``survey``, ``optimize``): ``--rerun``,
    ``--rerun-bind``; :func:`_rerun_stream` makes the sink of what they say."""
    p.add_argument("--rerun", nargs="+", metavar="MODE", action=_RerunArgs,
                   help=f"stream {what} to rerun: save (<out>.rrd) | spawn [PORT] (start a viewer listening on "
                   "--rerun-bind's address, port PORT, default 127.0.0.1:9876) "
                   "| connect [URL] (connects out; default rerun+http://127.0.0.1:9876/proxy)")  # fmt: skip
    p.add_argument("--rerun-bind", metavar="ADDR",
                   help="IP address the --rerun spawn viewer listens on (default 127.0.0.1, this machine only); "
                   "e.g. 0.0.0.0 lets anyone who can reach this machine read the stream and push data "
                   "into the viewer")  # fmt: skip


def _rerun_stream(args, stream_class):
    """The rerun sink that ``--rerun`` and ``--rerun-bind`` ask for, or ``None``: an instance of
    ``stream_class()`` (a :class:`jaxmoto.outputs.sinks.RerunSink`; loaded only then, since rerun
    is a heavy import); the recording of ``save`` goes beside the command's HDF5 file."""
    if args.rerun_bind is not None and not (args.rerun and args.rerun[0] == "spawn"):
        raise ValueError("--rerun-bind needs --rerun spawn (only a spawned viewer listens)")
    if not args.rerun:
        return None
    from .outputs.sinks import MODES

    mode, *rest = args.rerun
    if mode not in MODES or len(rest) > 1 or (mode == "save" and rest):
        raise ValueError("--rerun takes save, spawn [PORT], or connect [URL]")
    return stream_class()(mode, rest[0] if rest else None, bind=args.rerun_bind)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m jaxmoto", description="jaxmoto: motorcycle design-space surveys")
    sub = ap.add_subparsers(dest="command", required=True)

    s = sub.add_parser("survey", help="run a survey definition (TOML) into an HDF5 file")
    s.add_argument("spec", type=Path, help="survey definition, TOML")
    s.add_argument("--out", type=Path, help="output HDF5 file (default results/<name>/<name>.h5)")
    s.add_argument("--resume", action="store_true", help="continue an interrupted run from its first incomplete chunk")
    s.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    _add_sink_options(s, "the survey")
    s.add_argument("--chunk", type=int, help="designs per chunk (memory is bounded by it)")
    s.add_argument(
        "--workers",
        type=int,
        default=1,
        help="worker processes, each pinned to a core (default 1: one process already uses every core; "
        "more pay off when eigenvalues are stored; dask: LocalCluster size)",
    )
    s.add_argument("--executor", choices=("local", "dask"), default="local", help="where chunks are computed")
    s.add_argument("--scheduler",
                   help="dask scheduler address to connect out to (default: a LocalCluster of --workers processes "
                   "listening on 127.0.0.1 only)")  # fmt: skip
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.add_argument("--force", action="store_true",
                   help="skip the free-space check (for filesystems whose free-space figure is wrong)")  # fmt: skip

    i = sub.add_parser("inspect", help="summarise a survey result file")
    i.add_argument("file", type=Path)
    i.add_argument("--json", action="store_true", help="print the summary as one JSON object")

    _add_sensitivity_parser(sub)
    add_analyze_parser(sub)
    o = sub.add_parser("optimize", help="optimise the [objective] of a survey definition over its parameter ranges")
    o.add_argument("spec", type=Path, help="survey definition with an [objective] table, TOML")
    o.add_argument("--out", type=Path, help="output HDF5 file (default results/<name>/<name>.optimize.h5)")
    o.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    _add_sink_options(o, "the convergence")
    o.add_argument("--no-progress", action="store_true", help="no progress bar")

    b = sub.add_parser("bench", help="throughput of jaxmoto against the NumPy baseline")
    b.add_argument("--points", type=int, default=1_000_000, help="design/speed points (default 1e6)")
    b.add_argument("--json", action="store_true", help="also print the results as one JSON line")
    b.add_argument("--scaling", action="store_true", help="also run N = 1e5, 1e6, 1e7 for jaxmoto alone")
    b.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    b.add_argument("--shapes", default="small,eigen,big", metavar="LIST",
                   help="whole CLI surveys timed end to end against NumPy: a comma-separated subset of "
                   "small (65,536 points), eigen (1M points, eigenvalues stored), big (33.5M points), "
                   "or none (default: all three)")  # fmt: skip
    b.add_argument("--repeats", type=int, default=3, help="timed runs of each end-to-end survey after a "
                   "warm-up run (default 3)")  # fmt: skip
    b.add_argument("--memory", action="store_true", help="also the peak memory of 1M, 10M and 100M-point surveys")
    b.add_argument("--no-exported-kernel", action="store_true", help="do not also time the small survey with "
                   "JAXMOTO_EXPORTED_KERNEL=1 (the opt-in exported kernel)")  # fmt: skip
    return ap


def main(argv=None) -> int:
    """Entry point of ``python -m jaxmoto`` (float64 and the compilation cache; the library
    itself never changes JAX's configuration)."""
    # Until run_survey takes over SIGTERM (stop after the chunks in flight), it ends the command
    # like Ctrl-C: with a message and status 143, not silently.
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    shown = warnings.showwarning
    try:
        status = _main(argv)
    finally:
        signal.signal(signal.SIGTERM, previous)
        warnings.showwarning = shown
    from .survey.interruptible import busy

    if argv is None and busy():
        # A command stopped while XLA still compiles (or computes) on a helper thread: end the
        # process now rather than wait for it, or have the interpreter tear JAX down under it.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status


def _warning_line(message, category, filename, lineno, file=None, line=None):
    """A warning as one ``warning: ...`` line on stderr, as errors are (not Python's file:line form)."""
    del category, filename, lineno, line
    print(f"warning: {message}", file=sys.stderr if file is None else file)


class _NeverRaised(Exception):
    """Stands for the HDF5 output errors where a command writes no HDF5 file."""


class _Terminated(KeyboardInterrupt):
    signum = signal.SIGTERM


def _raise_terminated(signum, frame):
    del signum, frame
    raise _Terminated


def _main(argv) -> int:
    from ._checks import configure_jax

    configure_jax()
    args = _parser().parse_args(argv)
    if args.command == "analyze":  # writes no HDF5: spare it h5py's import
        NotEnoughSpace = OutputNotWritable = SurveyWriteError = _NeverRaised
    else:
        from .outputs.space import NotEnoughSpace, OutputNotWritable, SurveyWriteError
    warnings.showwarning = _warning_line
    try:
        if args.command == "survey":
            return _survey(args)
        if args.command == "inspect":
            return _inspect(args)
        if args.command == "optimize":
            return _optimize(args)
        if args.command == "bench":
            return _bench(args)
        if args.command == "sensitivity":
            return _sensitivity(args)
        if args.command == "analyze":
            return run_analyze(args)
    except OutputNotWritable as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_IO_ERROR
    except NotEnoughSpace as exc:
        print(f"error: {exc}; --force runs anyway", file=sys.stderr)
        return EXIT_IO_ERROR
    except SurveyWriteError as exc:
        print(f"error: {exc.headline}", file=sys.stderr)
        if exc.resumable:
            print(f"{exc.saved}; free space, then continue with:\n  {_resume_command(args, exc.path)}", file=sys.stderr)
        else:
            print(f"{exc.saved}; free space, then run again:\n  {_python()} -m jaxmoto {shlex.join(_argv(argv))}",
                  file=sys.stderr)  # fmt: skip
        return EXIT_IO_ERROR
    except BrokenPipeError:  # inspect ... | head -1: the reader has gone; end quietly, as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so the interpreter's final flush does not fail again
        return 128 + signal.SIGPIPE
    except FileNotFoundError as exc:  # a mistyped spec path: the file's name, not Python's errno text
        print(f"error: no such file: {exc.filename}", file=sys.stderr)
        return 2
    except (ValueError, FileExistsError, RuntimeError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # SurveyInterrupted is handled in _survey; this is before any chunk
        signum = getattr(exc, "signum", signal.SIGINT)
        print(f"interrupted by {signal.Signals(signum).name} before any chunk was computed", file=sys.stderr)
        return 128 + signum
    return 1


def _argv(argv) -> list[str]:
    return list(sys.argv[1:] if argv is None else argv)


def _python() -> str:
    """How to call this interpreter: ``python`` if that is what the shell finds, else its path."""
    return "python" if shutil.which("python") == sys.executable else sys.executable


def _bench(args) -> int:
    """``bench``: ``python -m benchmarks.bench`` of the source tree this package was imported from,
    as a child process.  The benchmark (a NumPy/LAPACK baseline, whole CLI surveys timed end to
    end) is developer tooling that an installed package does not ship: where the source tree is
    absent the command says so and how to get it, rather than putting the tree on this process's
    import path (where another project's ``benchmarks`` package could stand in for it)."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    if not (root / "benchmarks" / "bench.py").is_file():
        raise RuntimeError(f"python -m jaxmoto bench runs benchmarks/bench.py of jaxmoto's source tree, which this "
                           f"installation ({root}) does not have: run it from a clone of the repository (an "
                           "editable install, pip install -e .)")  # fmt: skip
    cmd = [sys.executable, "-m", "benchmarks.bench", "--points", str(args.points), "--shapes", args.shapes,
           "--repeats", str(args.repeats)]  # fmt: skip
    cmd += ["--workers", str(args.workers)] if args.workers is not None else []
    cmd += [flag for flag, on in (("--json", args.json), ("--scaling", args.scaling), ("--memory", args.memory),
                                  ("--no-exported-kernel", args.no_exported_kernel)) if on]  # fmt: skip
    # cwd: python -m puts it first on the child's path, so the tree's own benchmarks package is found
    return subprocess.run(cmd, cwd=root).returncode


def _resume_command(args, out) -> str:
    """The command that continues this survey (its options that matter, --resume, no --overwrite)."""
    cmd = ["survey", str(args.spec), "--out", str(out), "--resume"]
    if args.workers != 1:
        cmd += ["--workers", str(args.workers)]
    if args.executor != "local":
        cmd += ["--executor", args.executor]
    if args.scheduler:
        cmd += ["--scheduler", args.scheduler]
    if args.rerun:
        cmd += ["--rerun", *args.rerun]
    if args.force:
        cmd += ["--force"]
    return f"{_python()} -m jaxmoto {shlex.join(cmd)}"


def _survey(args) -> int:
    from .outputs.hdf5 import check_target
    from .outputs.reader import file_stage
    from .survey.run import SurveyInterrupted, default_output, run_survey
    from .survey.spec import SurveySpec

    if args.workers < 1:
        raise ValueError(f"--workers takes a positive number of worker processes, got {args.workers}")
    spec = SurveySpec.from_toml(args.spec)
    out = args.out or default_output(spec)
    stream = _rerun_stream(args, _survey_stream)
    if args.executor == "dask":
        from .executors.dask import DaskExecutor

        executor = DaskExecutor(args.workers, args.scheduler)
    else:
        from .executors import LocalExecutor

        if args.scheduler:
            raise ValueError("--scheduler needs --executor dask")
        executor = LocalExecutor(args.workers)
    if args.chunk is not None:  # 0 too: refused here, before the header line counts its chunks
        spec = spec.replace(chunk=int(args.chunk))
    check_target(out, resume=args.resume, overwrite=args.overwrite)  # so is an output that cannot be one
    # The output folder is created if it does not exist (results/<name>/ by default), and said so.
    new_folder = not out.absolute().parent.exists()
    print(
        f"survey {spec.name}: {spec.n_designs} designs x {spec.speeds.count} speeds = {spec.n_points:,} points, "
        f"{spec.n_chunks} chunks of {spec.chunk} -> {out}"
        + (f" (creating the folder {out.parent})" if new_folder else ""),
        file=sys.stderr,
    )
    was_complete = args.resume and file_stage(out) == "complete"
    try:
        run_survey(spec, out, resume=args.resume, overwrite=args.overwrite, chunk=args.chunk, executor=executor,
                   progress=not args.no_progress, stream=stream, force=args.force,
                   log=_stderr_line if args.no_progress else None)  # fmt: skip
    except SurveyInterrupted as exc:
        print(f"{exc}; continue with: {_resume_command(args, out)}", file=sys.stderr)
        return exc.exit_status
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the survey is complete: nothing left to stop
    if was_complete:
        print(f"{out} is already complete ({spec.n_points:,} points: {spec.n_designs:,} designs x "
              f"{spec.speeds.count} speeds); nothing to do", file=sys.stderr)  # fmt: skip
        return 0
    invalid = _invalid_line(out)
    print(f"done: {out}" + (f"; {invalid}" if invalid else ""), file=sys.stderr)
    return 0


def _stderr_line(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _add_sensitivity_parser(sub) -> None:
    g = sub.add_parser("sensitivity", help="Sobol indices of a per-design quantity of a saltelli survey")
    g.add_argument("file", type=Path, help='a finished survey file sampled with method = "saltelli"')
    g.add_argument("--quantity", required=True,
                   help="per-design quantity: critical_speed/<name> or stable_width/<control>")  # fmt: skip
    g.add_argument("--png", type=Path, help="bar chart of S1 and ST (default FILE_sobol_<quantity>.png next to FILE)")
    g.add_argument("--nan", default="raise", metavar="raise|drop|VALUE",
                   help="designs where the quantity is NaN (invalid, or no critical speed in the speed range): "
                   "raise (default: an error with the counts), drop (the base samples holding them), or a "
                   "number that stands in for them")  # fmt: skip
    g.add_argument("--no-store", action="store_true", help="do not store the indices in the file")


def _sensitivity(args) -> int:
    """``sensitivity``: print, plot and store the Sobol indices (the file is written under its lock)."""
    from .outputs.sobol import sobol_indices, store_sobol_indices

    nan = args.nan
    if nan not in ("raise", "drop"):
        try:
            nan = float(nan)
        except ValueError:
            raise ValueError(f"--nan takes raise, drop or a number, got {args.nan!r}") from None
    s = sobol_indices(args.file, args.quantity, nan=nan)
    dropped = f" ({s.n_base_dropped} dropped: NaN)" if s.n_base_dropped else ""
    print(f"Sobol indices of {s.quantity} in {args.file}: N = {s.n_base} base samples{dropped}, {len(s)} parameters, "
          f"+- half-widths of {100 * s.conf_level:g} % bootstrap intervals (SALib)")  # fmt: skip
    print(s.table())
    from .outputs.sensitivity_figures import plot_sobol_indices

    png = args.png or args.file.with_name(f"{args.file.stem}_sobol_{s.quantity.replace('/', '_')}.png")
    png.parent.mkdir(parents=True, exist_ok=True)
    plot_sobol_indices(s).savefig(png, dpi=110)
    print(f"wrote {png}", file=sys.stderr)
    if not args.no_store:
        try:
            store_sobol_indices(args.file, s)
        except OSError as exc:  # a full disk or another I/O failure while writing into the file
            print(f"error: cannot store the indices in {args.file}: {exc}", file=sys.stderr)
            return EXIT_IO_ERROR
        print(f"stored {args.file}:/sensitivity/{s.quantity}", file=sys.stderr)
    return 0


def _survey_stream():
    from .outputs.rerun import SurveyStream

    return SurveyStream


def _optimize_stream():
    from .optimization.stream import OptimizeStream

    return OptimizeStream


def _optimize(args) -> int:
    from .optimization.run import optimize
    from .optimization.store import OptimisationFile
    from .survey.spec import SurveySpec

    spec = SurveySpec.from_toml(args.spec)
    out = args.out or Path("results") / spec.name / f"{spec.name}.optimize.h5"
    OptimisationFile(out, overwrite=args.overwrite).start(spec)  # refused before the header line
    stream = _rerun_stream(args, _optimize_stream)
    obj = spec.objective
    print(f"optimize {spec.name}: {obj.describe() if obj else 'no [objective]'}; {spec.n_designs} "
          f"{spec.sampling.method} designs -> {obj.starts if obj else 0} runs -> {out}", file=sys.stderr)  # fmt: skip
    result = optimize(spec, out, overwrite=args.overwrite, stream=stream, progress=not args.no_progress)
    b = next(d for d in result.top if d.verified)
    print(f"done: {out}; {obj.quantity} = {result.value:.10g} (independent route {result.independent_value:.10g}, "
          f"tolerance {result.tolerance:g} m/s); {sum(d.verified for d in result.top)} of {len(result.top)} "
          f"reported designs verified; {b.note or 'constraints hold'}", file=sys.stderr)  # fmt: skip
    if result.bounded_by:
        print(f"warning: {result.bounded_by}", file=sys.stderr)
    print(result.overrides_toml(), end="")
    return 0


def _invalid_line(path) -> str:
    """``"invalid designs: N of D (reason n, ...)"`` from a finished file, or ``""`` if all are valid."""
    import h5py

    with h5py.File(path, "r") as f:
        counts = json.loads(f.attrs.get("invalid_designs", "{}"))
        total = int(f.attrs["n_designs"])
    if not counts:
        return ""
    reasons = ", ".join(f"{k.replace('_', ' ')} {v:,}" for k, v in counts.items())
    return f"invalid designs: {sum(counts.values()):,} of {total:,} ({reasons})"


def _inspect(args) -> int:
    from .optimization.store import is_optimisation_file, summarise_result
    from .outputs.summary import format_optimisation, format_summary, summarise

    optimisation = is_optimisation_file(args.file)
    s = summarise_result(args.file) if optimisation else summarise(args.file)
    print(json.dumps(s) if args.json else (format_optimisation(s) if optimisation else format_summary(s)))
    return 0
