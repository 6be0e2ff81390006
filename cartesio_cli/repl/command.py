"""``cartesio repl``: an interactive Python prompt with one variable per task."""

from __future__ import annotations

import contextlib
from typing import Any

from cartesio_cli.cli_options import (
    DEFAULT_WEB_HOST,
    DEFAULT_WEB_PORT,
    WebHostOpt,
    WebOpt,
    WebPortOpt,
)
from cartesio_cli.client.connection import ClientFactory, Link, LinkOptions, link_options
from cartesio_cli.entry import run_command
from cartesio_cli.repl.console import interact
from cartesio_cli.repl.namespace import banner, build_namespace

# Replaced in tests (or by another middleware) to build the --connect client.
CLIENT_FACTORY: ClientFactory | None = None


@link_options
def repl(
    link: LinkOptions,
    web: WebOpt = False,
    web_port: WebPortOpt = DEFAULT_WEB_PORT,
    web_host: WebHostOpt = DEFAULT_WEB_HOST,
) -> None:
    """Interactive prompt: each task is a variable (LeftArm.move(dz=-0.1, t=2), status(), ...)."""
    with link.open(CLIENT_FACTORY) as opened:
        run_repl(opened, web, web_host, web_port)


def run_repl(
    link: Link, web: bool = False, host: str = DEFAULT_WEB_HOST, port: int = DEFAULT_WEB_PORT
) -> None:
    """Open the prompt on ``link`` (and the web page with ``web``) until the user quits."""
    extras: dict[str, Any] = {}
    if link.runner is not None:
        extras["runner"] = link.runner
    if web:
        from cartesio_cli.viz import start_web

        page = start_web(link.client("web"), host, port, robot=link.robot)
        link.on_close(page.close)
        extras["web"] = page
        print(f"web page: {page.url}")
    names = build_namespace(link.client("repl"), extras)
    with contextlib.suppress(SystemExit):  # exit() ends the prompt, not the program
        interact(names, banner(link.description, names))


def main() -> None:
    """``python -m cartesio_cli.repl``."""
    run_command(repl)
