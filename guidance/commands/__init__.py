"""Subcommands of the `guidance` command line, one module each."""
