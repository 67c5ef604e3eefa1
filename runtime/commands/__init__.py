"""The subcommands of ``sbtwr`` (the entry point is ``sbtwr.cli``)."""
