"""The ``pam-axis`` command line: one module per subcommand, each exposing ``register(subparsers)``."""
