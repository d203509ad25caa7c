"""The ``flexjoint`` command: a module per subcommand that parses, calls the library, prints."""
