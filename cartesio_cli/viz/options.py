"""The ``--web`` options, for every command that can serve the page."""

from __future__ import annotations

from typing import Annotated

import typer

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080

WebOpt = Annotated[
    bool,
    typer.Option("--web", help="Serve the 3-D page (robot, markers, sliders) while running."),
]
WebPortOpt = Annotated[int, typer.Option("--web-port", help="Port of the web page.")]
WebHostOpt = Annotated[
    str,
    typer.Option(
        "--web-host",
        help="Address to listen on; the default serves this machine only. 0.0.0.0 (or a "
        "LAN address) opens the page, unauthenticated, to the network.",
    ),
]
