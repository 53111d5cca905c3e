"""Subcommands of the `auvsampler` command.

Every module in this package is one subcommand. It defines ``NAME`` (the word typed after
``auvsampler``), ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
"""
