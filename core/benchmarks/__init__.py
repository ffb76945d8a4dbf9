"""Benchmarks behind ``python -m core bench NAME``: each module has ``add_arguments(parser)`` and
``run(args)``, prints its figures (medians of several runs) and returns an exit status."""
