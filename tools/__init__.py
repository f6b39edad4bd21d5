"""User-facing command-line tools: the idlemon entry point and its subcommands."""
