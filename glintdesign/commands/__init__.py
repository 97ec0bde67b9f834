"""Subcommands of ``glint-design``, one module each (``register(subparsers)``)."""
