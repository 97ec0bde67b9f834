"""Subcommands of ``glint-markers``, one module each (``register(subparsers)``)."""
