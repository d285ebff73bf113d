"""The main job (``cpgblocks demo``): :func:`run_demo` in :mod:`~cpgblocks.demo.run`, its
command line in :mod:`~cpgblocks.demo.cli`."""

from cpgblocks.demo.run import progress_log, run_demo

__all__ = ["progress_log", "run_demo"]
