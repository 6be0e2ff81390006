"""Reading recordings back: open, check, recover, iterate messages, read the metadata.

A bag is a rosbag2 folder (``metadata.yaml`` + one ``.mcap`` or ``.db3`` file). Reading uses
rosbags' ``AnyReader`` with an *empty* typestore: every type comes from the definitions
stored in the bag. A bag whose writer was killed (no MCAP footer, or ``cartesio.state`` still
``recording``) is recovered first: every complete chunk is kept, the rest is lost (at most
the recorder's ``flush_interval``).
"""

from __future__ import annotations

import fcntl
import json
import shutil
import sqlite3
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

from cartesio_cli.errors import CartesioError
from cartesio_cli.record.metadata_yaml import read_yaml, topic_entry, write_yaml

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class BagFiles:
    """The files of a rosbag2 folder."""

    folder: Path
    metadata: Path
    storage: str  # mcap or sqlite3
    data: Path


def bag_files(path: str | Path) -> BagFiles:
    """Locate the storage file of a bag folder (raises a clear error if it is not one)."""
    folder = Path(path)
    if folder.is_file() and folder.parent.joinpath("metadata.yaml").exists():
        folder = folder.parent
    if not folder.is_dir():
        raise CartesioError("no such recording (a rosbag2 folder)", file=folder)
    mcaps = sorted(folder.glob("*.mcap"))
    dbs = sorted(folder.glob("*.db3"))
    if mcaps:
        return BagFiles(folder, folder / "metadata.yaml", "mcap", mcaps[0])
    if dbs:
        return BagFiles(folder, folder / "metadata.yaml", "sqlite3", dbs[0])
    raise CartesioError("not a rosbag2 folder: no .mcap or .db3 file in it", file=folder)


def _info(files: BagFiles) -> dict[str, Any]:
    if not files.metadata.exists():
        return {}
    data = read_yaml(files.metadata)
    info: dict[str, Any] = data.get("rosbag2_bagfile_information", {})
    return info


def custom_data(path: str | Path) -> dict[str, str]:
    """``custom_data`` of ``metadata.yaml``."""
    return dict(_info(bag_files(path)).get("custom_data") or {})


def is_finished(path: str | Path) -> bool:
    """Whether the bag was closed by its writer (index, footer, final metadata.yaml)."""
    files = bag_files(path)
    state = custom_data(files.folder).get("cartesio.state", "closed")
    if files.storage == "mcap":
        with files.data.open("rb") as f:
            f.seek(0, 2)
            size = f.tell()
            if size < 2 * len(MCAP_MAGIC):
                return False
            f.seek(size - len(MCAP_MAGIC))
            if f.read() != MCAP_MAGIC:
                return False
    return state != "recording" and files.metadata.exists()


@dataclass(frozen=True)
class Recovery:
    """What :func:`recover` kept."""

    messages: int
    end_time: float  # seconds (log time of the last message kept)


def recover(path: str | Path) -> Recovery:
    """Make an unfinished bag readable again, in place; keeps every complete chunk."""
    files = bag_files(path)
    with files.data.open("rb") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise CartesioError(
                "the bag is still being recorded (its writer holds it)", file=files.folder
            ) from None
        if files.storage == "mcap":
            return _recover_mcap(files)
        return _recover_sqlite(files)


def _known_hash(msgtype: str) -> str:
    """The RIHS01 hash of a type this package knows (a connection made after the last
    metadata.yaml was written has none there); zeros for a type it does not know."""
    from cartesio_cli.record import msgs

    try:
        return msgs.definition(msgtype)[1]
    except Exception:  # a foreign type: rosbags accepts a zero hash
        return "RIHS01_" + "0" * 64


def _recover_mcap(files: BagFiles) -> Recovery:
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    info = _info(files)
    digests = {
        t["topic_metadata"]["name"]: t["topic_metadata"].get("type_description_hash", "")
        for t in info.get("topics_with_message_count", [])
    }
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    with files.data.open("rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
        except Exception:  # the cut: a truncated record ends what can be read
            pass
    tmp = files.folder.with_name(files.folder.name + ".recovering")
    shutil.rmtree(tmp, ignore_errors=True)
    writer = Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    for key, value in (info.get("custom_data") or {}).items():
        writer.set_custom_data(str(key), str(value))
    writer.set_custom_data("cartesio.state", "recovered")
    writer.open()
    conns = {}
    for cid, channel in sorted(channels.items()):
        schema = schemas[channel.schema_id]
        conns[cid] = writer.add_connection(
            channel.topic,
            schema.name,
            msgdef=schema.data.decode(),
            rihs01=digests.get(channel.topic, "") or _known_hash(schema.name),
        )
    messages.sort(key=lambda m: m.log_time)
    for message in messages:
        if message.channel_id in conns:
            writer.write(conns[message.channel_id], message.log_time, message.data)
    writer.close()
    produced = tmp / f"{tmp.name}.mcap"
    produced.replace(files.data)
    meta = read_yaml(tmp / "metadata.yaml")
    info_new = meta["rosbag2_bagfile_information"]
    info_new["relative_file_paths"] = [files.data.name]
    for entry in info_new["files"]:
        entry["path"] = files.data.name
    write_yaml(files.metadata, meta)
    shutil.rmtree(tmp, ignore_errors=True)
    end = max((m.log_time for m in messages), default=0)
    return Recovery(len(messages), end / 1e9)


def _recover_sqlite(files: BagFiles) -> Recovery:
    info = _info(files)
    db = sqlite3.connect(f"file:{files.data}?mode=ro", uri=True)
    try:
        rows = db.execute(
            "SELECT topics.id, topics.name, topics.type, topics.type_description_hash, "
            "COUNT(messages.id), MIN(messages.timestamp), MAX(messages.timestamp) "
            "FROM topics LEFT JOIN messages ON messages.topic_id = topics.id GROUP BY topics.id"
        ).fetchall()
    finally:
        db.close()
    from cartesio_cli.record.metadata_yaml import metadata_dict

    topics = [topic_entry(name, typ, digest, count) for _, name, typ, digest, count, _, _ in rows]
    starts = [r[5] for r in rows if r[5] is not None]
    ends = [r[6] for r in rows if r[6] is not None]
    custom = {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}
    custom["cartesio.state"] = "recovered"
    data = metadata_dict(
        "sqlite3", files.data.name, topics, min(starts, default=0), max(ends, default=0), custom
    )
    write_yaml(files.metadata, data)
    return Recovery(sum(r[4] for r in rows), max(ends, default=0) / 1e9)


def ensure_readable(path: str | Path) -> Recovery | None:
    """Recover the bag if its writer did not finish it; None if it was fine."""
    return None if is_finished(path) else recover(path)


def recording_metadata(path: str | Path) -> dict[str, Any]:
    """The run's metadata (robot, stack, settings, versions) stored in the bag."""
    with Bag(path) as bag:
        for _, _, msg in bag.messages(["/cartesio/metadata"]):
            data: dict[str, Any] = json.loads(msg.data)
            return data
    raise CartesioError("the bag has no cartesio metadata (not recorded by cartesio?)", file=path)


class Bag:
    """A recording opened for reading (types from the bag itself)."""

    def __init__(self, path: str | Path) -> None:
        self.files = bag_files(path)
        self.path = self.files.folder
        self.recovery = ensure_readable(self.path)
        self.reader = AnyReader([self.path])

        self._types: dict[str, str] = {}
        self._topics: dict[str, tuple[str, int]] = {}

    def __enter__(self) -> Bag:
        self.reader.open()
        self._topics = {
            name: (info.msgtype or "", info.msgcount) for name, info in self.reader.topics.items()
        }
        self._types = {name: typ for name, (typ, _) in self._topics.items()}
        return self

    def __exit__(self, *exc: object) -> None:
        self.reader.close()

    @property
    def topics(self) -> dict[str, tuple[str, int]]:
        """Topic -> (message type, message count)."""
        return self._topics

    def messages(self, topics: Sequence[str] | None = None) -> Iterator[tuple[str, int, Any]]:
        """``(topic, log time ns, message)`` in time order, for ``topics`` (all if None)."""
        wanted = None if topics is None else set(topics)
        conns = [c for c in self.reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return
        for conn, stamp, raw in self.reader.messages(connections=conns):
            yield conn.topic, stamp, self.reader.deserialize(raw, conn.msgtype)

    def raw(self, topics: Sequence[str]) -> Iterator[tuple[str, int, bytes]]:
        """``(topic, log time ns, CDR bytes)``."""
        wanted = set(topics)
        conns = [c for c in self.reader.connections if c.topic in wanted]
        if not conns:
            return
        for conn, stamp, raw in self.reader.messages(connections=conns):
            yield conn.topic, stamp, raw

    def deserialize(self, topic: str, raw: bytes) -> Any:
        """Decode a raw message of ``topic``."""
        return self.reader.deserialize(raw, self._types[topic])
