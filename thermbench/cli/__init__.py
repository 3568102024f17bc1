"""The command line: one module per command, each with ``register`` and ``run``.

Modules here only parse arguments, call the library and print; the work lives below.
"""
