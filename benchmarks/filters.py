"""HDF5 filters for survey files: write and read time and size of each, on a real survey's data.

``python benchmarks/filters.py [--designs 1024]``: runs a Sobol survey of the benchmark space
(256 speeds, eigenvalues stored), then writes its per-point datasets (classes int8, max_real
float64, eigenvalues complex128) in HDF5 chunks of 256 designs with each filter -- none,
shuffle + lzf, shuffle + gzip 1, shuffle + gzip 4 (jaxmoto's default before schema 4), zstd and
blosc(lz4) via hdf5plugin -- and prints MB/s of writing (flush included) and reading, and the
file size against the raw data.  Each is the median of three passes.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np


def _filters():
    import hdf5plugin

    return {
        "none": {},
        "shuffle+lzf": {"compression": "lzf", "shuffle": True},
        "shuffle+gzip1": {"compression": "gzip", "compression_opts": 1, "shuffle": True},
        "shuffle+gzip4": {"compression": "gzip", "compression_opts": 4, "shuffle": True},
        "zstd": dict(hdf5plugin.Zstd(clevel=3)),
        "blosc-lz4": dict(hdf5plugin.Blosc(cname="lz4", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE)),
    }


def survey_data(designs: int) -> dict[str, np.ndarray]:
    """Per-point datasets of a real survey (the benchmark space, eigenvalues stored)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import jaxmoto

    jaxmoto.configure_jax()
    from benchmarks.end_to_end import spec_dict
    from jaxmoto.outputs.reader import open_survey
    from jaxmoto.survey.run import run_survey
    from jaxmoto.survey.spec import SurveySpec

    with tempfile.TemporaryDirectory() as tmp:
        spec = SurveySpec.from_dict(spec_dict(designs, True))
        r = open_survey(run_survey(spec, Path(tmp) / "f.h5", progress=False))
    out = {}
    for group in ("class", "max_real", "eigenvalues"):
        for c, v in r.points[group].items():
            out[f"{group}/{c}"] = v
    return out


def measure(data: dict[str, np.ndarray], rows: int = 256) -> dict:
    raw = sum(v.nbytes for v in data.values())
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, opts in _filters().items():
            w, r, size = [], [], 0
            for i in range(3):
                path = Path(tmp) / f"{name}-{i}.h5"
                t0 = time.perf_counter()
                with h5py.File(path, "w") as f:
                    for k, v in data.items():
                        ds = f.create_dataset(k, shape=v.shape, dtype=v.dtype, chunks=(rows, *v.shape[1:]), **opts)
                        for lo in range(0, v.shape[0], rows):  # chunk by chunk, as a survey writes
                            ds[lo : lo + rows] = v[lo : lo + rows]
                    f.flush()
                w.append(time.perf_counter() - t0)
                size = path.stat().st_size
                t0 = time.perf_counter()
                with h5py.File(path, "r") as f:
                    for k in data:
                        f[k][()]
                r.append(time.perf_counter() - t0)
            results[name] = {"write_MB_s": raw / 1e6 / statistics.median(w),
                             "read_MB_s": raw / 1e6 / statistics.median(r),
                             "size_MB": size / 1e6, "ratio": size / raw}  # fmt: skip
    return {"raw_MB": raw / 1e6, "filters": results}


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=1024)
    a = ap.parse_args()
    res = measure(survey_data(a.designs))
    print(f"raw per-point data {res['raw_MB']:.1f} MB ({a.designs} designs x 256 speeds, both controls)")
    print(f"{'filter':<15} {'write MB/s':>11} {'read MB/s':>10} {'size MB':>8} {'of raw':>7}")
    for name, f in res["filters"].items():
        print(f"{name:<15} {f['write_MB_s']:>11.0f} {f['read_MB_s']:>10.0f} {f['size_MB']:>8.1f} {f['ratio']:>7.2f}")
