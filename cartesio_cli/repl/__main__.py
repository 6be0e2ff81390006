"""``python -m cartesio_cli.repl STACK``: the REPL without the ``cartesio`` entry point."""

from cartesio_cli.repl.command import main

main()
