"""Subcommands of ``racearena``: each module has ``register(subparsers)`` adding its parser and
setting ``func`` (``args -> exit status``) as the parser default."""
