"""Subcommands of the ``rcdpr`` CLI: one module each, exposing ``register(subparsers)``."""
