"""One module per ``mimic`` subcommand (discovered automatically by :mod:`mimic_cli.main`)."""
