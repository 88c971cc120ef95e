"""One module per `mbrl-mujoco` subcommand, each with HELP, add_arguments(parser) and main(args) -> exit code."""
