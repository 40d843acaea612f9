"""Command line: `camloop` (= `python -m pipeline`); one module per subcommand with ``register(subparsers)``."""
