"""Benchmarks: each stage registers a function that times the real code path the service runs.

``fusewatch bench [STAGE...] --json`` prints one JSON line per stage:
``{"stage": "fusion", "p50_ms": ..., "p99_ms": ..., "per_s": ...}`` (ms per item).
"""
