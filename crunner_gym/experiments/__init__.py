"""Experiment commands of ``crunner`` (one module per subcommand, see crunner_gym.cli)."""
