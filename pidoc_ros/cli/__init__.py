"""Command-line entry points: flags built from the settings, one-line errors, exit codes.
The top layer: may use every other; nothing imports it."""
