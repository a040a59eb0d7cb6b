"""Make what a killed recorder wrote readable again (what ``ros2 bag reindex`` does for a bag).

The recorder (:mod:`apf_msgs_py.recorder`) writes its MCAP file as it records and closes it
(summary, footer, ``metadata.yaml``) when it stops. A recorder killed mid-flight (``kill -9``,
out of memory) leaves an MCAP without its end and no ``metadata.yaml``: ``rosbags`` refuses the
folder. :func:`salvage_bag` reads every complete record the file holds (schemas, channels,
messages and whole chunks; the records after the last complete one are cut off), and writes them
again as a closed recording in the same folder (same topics, types, QoS and stamps; messages in
stamp order, which an unindexed file cannot promise and ``rosbags`` requires), with its
``metadata.yaml``. What the recorder had not yet written to the file (its open chunk, up to
1 MB) is lost; everything before it can be read by ``rosbags``
(:func:`apf_experiments.graph.bag_flight.read_flight`).
"""

from __future__ import annotations

from pathlib import Path
import shutil
import struct

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapReader

MAGIC = b'\x89MCAP0\r\n'
OP_FOOTER = 0x02
OP_DATA_END = 0x0F
BAG_VERSION = 9


def _complete_records_end(data: bytes) -> int:
    """Offset after the last complete top-level record of an MCAP file's bytes."""
    pos = len(MAGIC)
    end = pos
    while pos + 9 <= len(data):
        op = data[pos]
        (size,) = struct.unpack_from('<Q', data, pos + 1)
        if op in (0x00, OP_FOOTER, OP_DATA_END) or pos + 9 + size > len(data):
            break
        pos += 9 + size
        end = pos
    return end


def salvage_bag(bag: Path) -> int:
    """Rewrite the recording in folder ``bag`` as a closed one; return the messages kept.

    Raises:
        ValueError: ``bag`` holds no MCAP file, or one that is not a recording.
    """
    files = sorted(bag.glob('*.mcap'))
    if len(files) != 1:
        raise ValueError(f'{bag}: expected one .mcap file, found {len(files)}')
    path = files[0]
    data = path.read_bytes()
    if not data.startswith(MAGIC):
        raise ValueError(f'{path}: not an MCAP file')
    partial = bag.with_name(bag.name + '.partial')
    if partial.exists():
        shutil.rmtree(partial)
    bag.rename(partial)
    cut = partial / path.name
    # The complete records, then DataEnd (crc 0: not checked), a footer without summary (the
    # reader scans the records) and the magic.
    tail = bytes([OP_DATA_END]) + struct.pack('<QI', 4, 0)
    tail += bytes([OP_FOOTER]) + struct.pack('<QQQI', 20, 0, 0, 0) + MAGIC
    cut.write_bytes(data[:_complete_records_end(data)] + tail)
    reader = McapReader(cut)
    reader.open()
    try:
        connections = list(reader.connections)
        messages = sorted(((t, c.id, raw) for c, t, raw in reader.messages_scan(connections)),
                          key=lambda m: (m[0], m[1]))
    finally:
        reader.close()
    writer = Writer(bag, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    try:
        out = {c.id: writer.add_connection(
            c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest or 'salvaged',
            serialization_format=c.ext.serialization_format,  # type: ignore[union-attr]
            offered_qos_profiles=c.ext.offered_qos_profiles)  # type: ignore[union-attr]
            for c in connections}
        for t_ns, cid, raw in messages:
            writer.write(out[cid], t_ns, raw)
        writer.set_custom_data('salvaged', 'the recorder did not close this bag')
    finally:
        writer.close()
    shutil.rmtree(partial)
    return len(messages)
