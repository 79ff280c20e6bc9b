"""Ctrl-C as a new user presses it (issue 21): heard at once while the kernel compiles, said so,
a second one stops without waiting, and nothing is left that --resume cannot use."""

import signal
import subprocess
import sys
import time

import h5py
import pytest

from jaxmoto.survey import interruptible

# Stands in for a long compile: the base design's computation (the run's first call of the
# kernel) sleeps, in XLA's place, where no signal handler can run.
SLOW_COMPILE = """
import sys, time
import jaxmoto.survey.run as run
def compiling(spec):
    print("compiling", flush=True)
    time.sleep(120)
run.base_design_results = compiling
from jaxmoto.cli import main
sys.exit(main())
"""

# Chunk 0 never comes back (its collection blocks on stdin): a chunk in flight that a first
# Ctrl-C waits for and a second does not.  Nothing is compiled: the kernel calls are stand-ins.
STUCK_CHUNK = """
import sys
import jaxmoto.survey.kernel as s
import jaxmoto.survey.run as run
run.base_design_results = lambda spec: {"design": {}}
s.dispatch_chunk = lambda spec, k: k
def stuck(k):
    print("chunk", k, flush=True)
    sys.stdin.readline()
s.collect_chunk = stuck
from jaxmoto.cli import main
sys.exit(main())
"""


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory, cli_spec_toml):
    path = tmp_path_factory.mktemp("spec") / "cli.toml"
    path.write_text(cli_spec_toml)
    return path


def _start(driver, spec_file, out):
    return subprocess.Popen([sys.executable, "-c", driver, "survey", str(spec_file), "--out", str(out),
                             "--no-progress"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip


def _wait_for(proc, word):
    for line in proc.stdout:
        if line.split()[:1] == [word]:
            return
    raise AssertionError(proc.communicate(timeout=60))


def test_ctrl_c_while_the_kernel_compiles_stops_within_a_second_and_leaves_no_file(spec_file, tmp_path):
    out = tmp_path / "c.h5"
    proc = _start(SLOW_COMPILE, spec_file, out)
    _wait_for(proc, "compiling")
    time.sleep(1.5)  # past the notice
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=30)
    took = time.perf_counter() - t0
    assert proc.returncode == 130, stderr
    assert took < 3.0, (took, stderr)  # the sleep had two minutes to go; interpreter exit is part of it
    assert "preparing the survey kernel for this shape" in stderr
    assert "SIGINT: stopping" in stderr and "nothing was written" in stderr and "--resume" in stderr
    assert not out.exists() and not (tmp_path / "c.h5.creating").exists()


def test_a_second_ctrl_c_stops_without_waiting_for_the_chunk_in_flight(spec_file, tmp_path):
    out = tmp_path / "s.h5"
    proc = _start(STUCK_CHUNK, spec_file, out)
    _wait_for(proc, "chunk")
    proc.send_signal(signal.SIGINT)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)  # chunk 0 still has not come back
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    assert stderr.count("SIGINT: stopping") == 1 and "4 of 4 chunks left" in stderr, stderr
    with h5py.File(out, "r") as f:  # the staged file, resumable
        assert f.attrs["stage"] == "running" and f["chunks/complete"][()].tolist() == [0, 0, 0, 0]


def test_an_abandoned_call_raises_at_once_and_is_reported_busy():
    import threading

    stop, release = threading.Event(), threading.Event()
    stop.set()
    t0 = time.perf_counter()
    with pytest.raises(interruptible.Abandoned):
        interruptible.call(release.wait, 60, stop=stop, grace=0.1)
    assert time.perf_counter() - t0 < 1.0
    assert interruptible.busy()
    release.set()
    assert interruptible.call(lambda: 7) == 7
    time.sleep(0.2)
    assert not interruptible.busy()


def test_a_resumed_run_says_that_it_prepares_the_kernel(spec_file, tmp_path, monkeypatch):
    from jaxmoto.outputs.hdf5 import SurveyWriter
    from jaxmoto.survey import kernel
    from jaxmoto.survey.run import run_survey
    from jaxmoto.survey.spec import SurveySpec

    spec = SurveySpec.from_toml(spec_file)
    path = tmp_path / "r.h5"
    SurveyWriter(path, spec, spec.model_info, resume=False, base_results=lambda: {"design": {}}).close()
    calls = []

    def dispatch(spec, k):  # the first call stands in for compiling; nothing is computed
        calls.append(k)
        time.sleep(1.6 if len(calls) == 1 else 0.0)
        return kernel.DispatchedChunk(spec, k, 0, time.perf_counter(), ())

    monkeypatch.setattr(kernel, "dispatch_chunk", dispatch)
    monkeypatch.setattr(kernel, "collect_chunk", lambda chunk: ({}, 0.0))
    lines = []
    run_survey(spec, path, resume=True, progress=False, log=lines.append)
    assert lines[0].startswith("preparing the survey kernel for this shape") and len(lines) == 2, lines
    assert lines[1].startswith("kernel ready in 1.") and calls == [0, 1, 2, 3]


def _never_done(spec_json, k):  # a worker's chunk that outlasts the test (pickled by reference)
    time.sleep(120)


def test_a_stop_while_pool_workers_start_and_compile_ends_at_once(spec_file, monkeypatch):
    import threading

    from jaxmoto.executors import local
    from jaxmoto.survey.spec import SurveySpec

    monkeypatch.setattr(local, "worker_compute", _never_done)
    stop = threading.Event()
    threading.Timer(1.0, stop.set).start()  # Ctrl-C's handler, a second into the run
    t0 = time.perf_counter()
    assert list(local._process_pool_chunks(SurveySpec.from_toml(spec_file), [0, 1, 2, 3], 2, stop)) == []
    assert time.perf_counter() - t0 < 5.0  # not the two minutes of the chunks in flight
