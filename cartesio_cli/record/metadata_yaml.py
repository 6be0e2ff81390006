"""rosbag2's ``metadata.yaml`` for a bag still being written (or recovered).

rosbags writes ``metadata.yaml`` only when a bag is closed. The recorder also writes it when
the bag opens and whenever topics are added (same content as rosbags', with the counts so
far), so that a bag cut short by a crash is still a rosbag2 folder whose topics and type
hashes are known; recovery recounts the messages.
"""

from __future__ import annotations

from io import StringIO
from pathlib import Path
from typing import Any

from rosbags.interfaces import ConnectionExtRosbag2
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.metadata import dump_qos_v9
from ruamel.yaml import YAML


def metadata_dict(
    storage: str,
    file_name: str,
    topics: list[dict[str, Any]],
    start_ns: int,
    end_ns: int,
    custom_data: dict[str, str],
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping (version 9)."""
    count = sum(int(t["message_count"]) for t in topics)
    start = start_ns if count else 0
    duration = max(0, end_ns - start_ns) if count else 0
    return {
        "rosbag2_bagfile_information": {
            "version": 9,
            "storage_identifier": storage,
            "relative_file_paths": [file_name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": file_name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": custom_data or None,
            "ros_distro": "rosbags",
        }
    }


def topic_entry(name: str, msgtype: str, digest: str, count: int) -> dict[str, Any]:
    """One ``topics_with_message_count`` entry."""
    return {
        "topic_metadata": {
            "name": name,
            "type": msgtype,
            "serialization_format": "cdr",
            "offered_qos_profiles": dump_qos_v9([]),
            "type_description_hash": digest,
        },
        "message_count": count,
    }


def write_yaml(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` to ``path`` atomically (temp file + rename)."""
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    stream = StringIO()
    yaml.dump(data, stream)
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(stream.getvalue(), "utf8")
    tmp.replace(path)


def read_yaml(path: Path) -> dict[str, Any]:
    """Parse a YAML file."""
    data: dict[str, Any] = YAML(typ="safe").load(path.read_text("utf8"))
    return data


def write_metadata_yaml(writer: Writer) -> None:
    """``metadata.yaml`` of an open rosbags writer, with the counts written so far."""
    storage: Any = writer.storage
    if storage is None:
        return
    topics = [
        topic_entry(c.topic, c.msgtype, c.digest, writer.counts[c.id])
        for c in writer.connections
        if isinstance(c.ext, ConnectionExtRosbag2)
    ]
    data = metadata_dict(
        writer.storage_plugin.name.lower(),
        Path(storage.path).name,
        topics,
        writer.min_timestamp,
        writer.max_timestamp,
        dict(writer.custom_data),
    )
    write_yaml(writer.metapath, data)
