"""The `strapdown` command line: one module per subcommand."""
