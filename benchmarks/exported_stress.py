"""Reproducer for the XLA crash in ``executable.serialize()`` (issue 22): many kernels in one long process.

Each variant runs in a fresh interpreter (spawned, never forked after importing JAX) on a fresh
compilation cache with the write threshold at 0 s, so that every compiled program is serialised
into the cache -- the call that crashed -- and compiles ``--programs`` distinct programs ``--rounds``
times over:

* ``exported``: through :func:`jaxmoto.survey.exported.call_exported_program` with the exported
  route on and more distinct programs than ``_load``'s ``lru_cache`` holds, so deserialised
  ``Exported`` objects are evicted and loaded again between calls (the suspect);
* ``jit``: the same programs traced and compiled by plain ``jax.jit`` (the control: what the test
  sessions that crashed compiled, with the exported route off);
* ``reserialise``: not a stress but the defect :mod:`jaxmoto.core.programs` avoids: ``analyze``'s
  boundary program compiled (and cached by JAX) in one process, loaded from JAX's cache and
  serialised again in a second, and that file loaded and run in a third (exit 1 there:
  ``NOT_FOUND: Function ... not found``, jax 0.10.2).

Prints one line per variant: its exit status (negative: the signal that killed it) and the number of
compilations it got through.  Usage: ``python benchmarks/exported_stress.py [--programs 40] [--rounds 3]
[--variants exported,jit,reserialise]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

CHILD = r"""
import os, sys
import jax, jax.numpy as jnp
import jaxmoto
from jaxmoto.survey import exported
from jaxmoto.survey.analyze import _mode_matrices_jit, _inputs, load_design
variant, programs, rounds = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
jaxmoto.configure_jax(os.environ["JAXMOTO_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
design = load_design("weir_125cc")
x0, base, names, _ = _inputs(design)
static = dict(model=design.model, names=names, consistent=())
n = 0
for r in range(rounds):
    for k in range(1, programs + 1):
        at = jnp.linspace(1.0, 30.0, k)
        if variant == "exported":
            out = exported.call_exported_program("stress", _mode_matrices_jit, (x0, base, at), static,
                                                 model=design.model)  # fmt: skip
        else:
            # A new program each time:
            out = jax.jit(lambda x0, base, at: _mode_matrices_jit(x0, base, at, **static))(x0, base, at)
        jax.block_until_ready(out)
        n += 1
        print(n, flush=True)
print("done", n, "loaded", exported._load.cache_info(), flush=True)
"""


RESERIALISE = r"""
import pickle, sys, glob
import jax, jaxmoto
from jax.experimental import serialize_executable as se
from jaxmoto.survey.analyze import _report_jit, _inputs, load_design
jaxmoto.configure_jax()
step, path = sys.argv[1], sys.argv[2]
x0, base, names, _ = _inputs(load_design("meijaard_2007"))
static = dict(model=load_design("meijaard_2007").model, names=names, consistent=(), speed_range=(0.5, 10.0))
if step == "load":
    c = se.deserialize_and_load(*pickle.loads(open(path, "rb").read()))
    print(jax.device_get(c(x0, base))[1])
else:  # "compile" (fresh: JAX caches it) then "reserialise" (a cache hit, serialised again)
    c = _report_jit.lower(x0, base, **static).compile()
    open(path, "wb").write(pickle.dumps(se.serialize(c)))
"""


def reserialise(env) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        out = []
        for step in ("compile", "reserialise", "load"):
            p = subprocess.run([sys.executable, "-c", RESERIALISE, step, f"{tmp}/exe.pkl"], env=env,
                               capture_output=True, text=True)  # fmt: skip
            why = f" ({p.stderr.strip().splitlines()[-1]})" if p.returncode else ""
            out.append(f"{step}: exit {p.returncode}{why}")
        return "; ".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--programs", type=int, default=40, help="distinct programs (> _load's maxsize of 16)")
    ap.add_argument("--rounds", type=int, default=3, help="times each program is called")
    ap.add_argument("--variants", default="exported,jit")
    args = ap.parse_args(argv)
    for variant in args.variants.split(","):
        with tempfile.TemporaryDirectory(prefix="jaxmoto-stress-") as cache:
            env = {**os.environ, "JAXMOTO_CACHE_DIR": cache, "JAXMOTO_EXPORTED_KERNEL": "1"}
            if variant == "reserialise":
                print("reserialise:", reserialise(env))
                continue
            p = subprocess.run([sys.executable, "-c", CHILD, variant, str(args.programs), str(args.rounds)],
                               env=env, capture_output=True, text=True)  # fmt: skip
            lines = p.stdout.split()
            done = next((s for s in reversed(p.stdout.splitlines()) if s.startswith("done")), None)
            count = done.split()[1] if done else (lines[-1] if lines else "0")
            print(f"{variant}: exit {p.returncode}, {count} programs compiled and serialised"
                  + (f"; {done}" if done else "; stderr tail: " + p.stderr[-600:].replace("\n", " | ")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
