"""The ``pam-axis`` command line: one module per subcommand.

:data:`~pam_axis.scenarios.cli.main.COMMANDS` maps each command to its module. A command module defines
``add_arguments(p)``, which declares its arguments and sets ``p.set_defaults(handler=...)``; it is imported
only when its command runs.
"""
