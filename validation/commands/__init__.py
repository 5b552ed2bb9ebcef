"""One module per `bridgestat` subcommand.

Each module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
Modules must import heavy dependencies (jax, numba kernels, matplotlib) inside ``run`` so that
``bridgestat --help`` stays fast.
"""
