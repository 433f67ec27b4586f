"""The ``mimic`` command line. Each subcommand is one module in :mod:`mimic_cli.commands`."""
