"""`python -m actuator_fe COMMAND ...`: see `python -m actuator_fe --help`."""

from actuator_fe.cli_base import exit_process, run_cli

COMMANDS = {"meshes": "actuator_fe.cli_meshes", "inflate": "actuator_fe.cli_inflate", "library": "actuator_fe.cli_library"}


def main(argv=None) -> int:
    return run_cli("python -m actuator_fe", COMMANDS, argv)


if __name__ == "__main__":
    exit_process(main())
