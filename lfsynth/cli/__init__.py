"""The ``lfsynth`` command line (one entry point, subcommands)."""
