"""One module per `forestboard` subcommand: argument parsing and the call into `app`, `evaluation` or `view`."""
