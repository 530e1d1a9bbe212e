"""`python -m design COMMAND ...`: see `python -m design --help`."""

from actuator_fe.cli_base import exit_process, run_cli

COMMANDS = {"run": "design.cli_run", "sensitivity": "design.cli_sensitivity"}


def main(argv=None) -> int:
    return run_cli("python -m design", COMMANDS, argv)


if __name__ == "__main__":
    exit_process(main())
