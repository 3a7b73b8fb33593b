"""One module per `gtp` subcommand: ``configure(parser)`` and ``main(args) -> int``."""
