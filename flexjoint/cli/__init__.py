"""The ``flexjoint`` command: one module per subcommand, each parsing its arguments, calling the library and printing."""
