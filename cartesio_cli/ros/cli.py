"""``cartesio ros list | echo TOPIC | call SERVICE``: inspect a running server.

The ROS 2 wheels ship no ``ros2`` tool; these three cover what a user needs to look at a
cartesio server: what it offers, what it publishes, and calling its services. Messages print
as YAML (or one JSON object per line with ``--json``). rclpy is imported only when a command
runs, so the main CLI works without ROS installed.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from typing import Annotated, Any

import typer
import yaml

from cartesio_cli.cli_options import (
    MAX_SECONDS,
    DomainOpt,
    SubnetOpt,
    TimeoutOpt,
    number_in,
    ros_name,
)
from cartesio_cli.entry import run_app
from cartesio_cli.errors import CartesioError
from cartesio_cli.yamlfile import load_yaml

ros_app = typer.Typer(
    help="Inspect a running cartesio ROS 2 server (list, echo, call).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

JsonOpt = Annotated[bool, typer.Option("--json", help="One JSON object per line.")]


def _node(domain_id: int | None, subnet: bool) -> Any:
    from cartesio_cli.ros.node import RosNode

    ros = RosNode(
        f"cartesio_cli_{os.getpid()}",
        domain_id=domain_id,
        subnet=subnet,
        events=True,
        start_parameter_services=False,
        enable_rosout=False,
    )
    ros.start()
    return ros


def _print(data: Any, as_json: bool) -> None:
    if as_json:
        print(json.dumps(data), flush=True)
    else:
        print(yaml.safe_dump(data, sort_keys=False, default_flow_style=None).rstrip(), flush=True)
        print("---", flush=True)


@ros_app.command("list")
def list_graph(
    domain_id: DomainOpt = None,
    subnet: SubnetOpt = False,
    wait: Annotated[
        float,
        typer.Option(help="Seconds to wait for discovery.", parser=number_in(0, MAX_SECONDS)),
    ] = 3.0,
    as_json: JsonOpt = False,
) -> None:
    """Nodes, topics, services and actions on the graph, with their types."""
    from cartesio_cli.ros.introspect import wait_for_graph

    with _node(domain_id, subnet) as ros:
        graph = wait_for_graph(ros.node, settle=min(1.0, wait / 2), timeout=wait)
    nodes = graph.nodes
    if as_json:
        data = {
            "nodes": nodes,
            "topics": graph.topics,
            "services": graph.services,
            "actions": graph.actions,
        }
        print(json.dumps(data))
        return
    sections: list[tuple[str, dict[str, Any]]] = [
        ("topics", graph.topics),
        ("services", graph.services),
        ("actions", graph.actions),
    ]
    print(f"nodes ({len(nodes)}):")
    for name in nodes:
        print(f"  {name}")
    for title, entries in sections:
        print(f"{title} ({len(entries)}):")
        for name in sorted(entries):
            types = entries[name]
            print(f"  {name}  [{types if isinstance(types, str) else ', '.join(types)}]")


@ros_app.command()
def echo(
    topic: Annotated[
        str, typer.Argument(help="Topic name, e.g. /cartesian/solution.", parser=ros_name)
    ],
    count: Annotated[
        int, typer.Option(help="Stop after this many messages (0: never).", min=0)
    ] = 0,
    once: Annotated[bool, typer.Option("--once", help="Print one message and exit.")] = False,
    timeout: Annotated[
        float,
        typer.Option(
            help="Give up if nothing arrives for this many seconds (0: never).",
            parser=number_in(0, MAX_SECONDS),
        ),
    ] = 10.0,
    domain_id: DomainOpt = None,
    subnet: SubnetOpt = False,
    as_json: JsonOpt = False,
) -> None:
    """Print the messages of a topic (latched ones too, e.g. /tf_static)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile

    from cartesio_cli.ros.introspect import interface_class, to_data, wait_for_type

    limit = 1 if once else count
    with _node(domain_id, subnet) as ros:
        node = ros.node
        msg_type = interface_class(wait_for_type(node, topic, False, timeout or 10.0))
        qos = QoSProfile(depth=100)
        publishers = node.get_publishers_info_by_topic(topic)
        if any(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers):
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
        received: list[Any] = []
        arrived = threading.Condition()

        def on_message(msg: Any) -> None:
            with arrived:
                received.append(msg)
                arrived.notify_all()

        node.create_subscription(msg_type, topic, on_message, qos)
        printed = 0
        try:
            while limit == 0 or printed < limit:
                with arrived:
                    if not received and not arrived.wait(timeout or None):
                        raise CartesioError(f"no message on '{topic}' within {timeout:g} s")
                    batch, received[:] = list(received), []
                for msg in batch:
                    if limit and printed >= limit:
                        break
                    _print(to_data(msg), as_json)
                    printed += 1
        except KeyboardInterrupt:
            pass


@ros_app.command()
def call(
    service: Annotated[
        str, typer.Argument(help="Service name, e.g. /cartesian/get_task_list.", parser=ros_name)
    ],
    request: Annotated[
        str, typer.Argument(help="The request as YAML or JSON, e.g. '{data: true}'.")
    ] = "{}",
    timeout: TimeoutOpt = 10.0,
    domain_id: DomainOpt = None,
    subnet: SubnetOpt = False,
    as_json: JsonOpt = False,
) -> None:
    """Call a service; exits with 1 if the response says ``success: false``."""
    from cartesio_cli.ros.introspect import from_data, interface_class, to_data, wait_for_type
    from cartesio_cli.ros.transport import wait_future

    try:
        data = load_yaml(request)
    except CartesioError as exc:
        raise CartesioError(f"the request is not YAML/JSON: {exc.message}") from None
    start = time.monotonic()
    with _node(domain_id, subnet) as ros:
        node = ros.node
        srv_type = interface_class(wait_for_type(node, service, True, timeout))
        client = node.create_client(srv_type, service)
        remaining = max(0.1, timeout - (time.monotonic() - start))
        if not client.wait_for_service(timeout_sec=remaining):
            raise CartesioError(f"service '{service}' is not available")
        future = client.call_async(from_data(srv_type.Request, data))
        if not wait_future(future, max(0.1, timeout - (time.monotonic() - start))):
            raise CartesioError(f"no answer from '{service}' within {timeout:g} s")
        response = to_data(future.result())
    _print(response, as_json)
    if isinstance(response, dict) and response.get("success") is False:
        sys.exit(1)


def main() -> None:
    """Run the ``ros`` sub-app alone (``python -m cartesio_cli.ros.cli``)."""
    run_app(ros_app, "cartesio ros")


if __name__ == "__main__":
    main()
