"""Process-wide settings for a process that plans: called by the entry points, never on import.

The planning core changes no process state itself; a process that runs the optimiser (the
plan worker, ``simulate``/``convergence``, the benchmarks) calls ``tune_for_planning`` once:
- one BLAS thread: the optimiser's matrix products are small, and a second OpenBLAS thread only
  fights the first for the core (``docs/performance.md``);
- glibc keeps freed heap pages between cost evaluations (``planning.heap``).
"""

from __future__ import annotations

import functools

from threadpoolctl import threadpool_limits

from planner_service.planning.heap import retain_freed_memory


@functools.cache
def tune_for_planning() -> bool:
    """Apply both settings once per process; True where glibc's heap setting took effect."""
    threadpool_limits(limits=1, user_api="blas")
    return retain_freed_memory()
