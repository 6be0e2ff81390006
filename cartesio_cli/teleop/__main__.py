"""``python -m cartesio_cli.teleop STACK``: keyboard teleoperation without the entry point."""

from cartesio_cli.teleop.command import main

main()
