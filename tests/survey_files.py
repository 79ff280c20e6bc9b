"""A survey file's datasets read into memory and compared: the check of every test that says two
runs (resumed, interrupted, in another executor) wrote the same file."""

import h5py
import numpy as np


def read_all(path) -> dict:
    """Every dataset of the file: its path -> its values."""
    with h5py.File(path, "r") as f:
        out = {}
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
        return out


def assert_same(a: dict, b: dict, *, bytewise: bool = False):
    """Every dataset identical, NaNs included; ``bytewise``: the same dtype and bytes too (so -0.0
    against 0.0, or another NaN payload, fails).  Wall times are measurements, not results."""
    assert set(a) == set(b)
    for k in set(a) - {"chunks/seconds"}:
        if bytewise:
            assert a[k].dtype == b[k].dtype, k
            assert a[k].tobytes() == b[k].tobytes(), k
        else:
            assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind in "fc"), k
