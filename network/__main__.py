"""`python -m network COMMAND ...`: see `python -m network --help`."""

from actuator_fe.cli_base import exit_process, run_cli

COMMANDS = {"simulate": "network.cli_simulate"}


def main(argv=None) -> int:
    return run_cli("python -m network", COMMANDS, argv)


if __name__ == "__main__":
    exit_process(main())
