"""Benchmarks of jaxmoto against a vectorised NumPy/LAPACK baseline (not part of the package).

``python benchmarks/bench.py --help``; ``python -m jaxmoto bench`` runs the same from a clone.
"""
