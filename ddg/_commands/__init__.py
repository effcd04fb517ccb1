"""The `ddg` command's subcommands: one module per group, each a dataclass with ``run()``."""
