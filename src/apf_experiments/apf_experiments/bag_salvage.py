"""Make what a killed recorder wrote readable again (what ``ros2 bag reindex`` does for a bag).

The recorder (:mod:`apf_msgs_py.recorder`) writes its MCAP file as it records and closes it
(summary, footer, ``metadata.yaml``) when it stops. A recorder killed mid-flight (``kill -9``,
out of memory) leaves an MCAP without its end and no ``metadata.yaml``: ``rosbags`` refuses the
folder. :func:`salvage_bag` keeps every complete record the file holds (schemas, channels,
messages and whole chunks: the records after the last complete one are cut off), appends an
MCAP footer without a summary (readers then scan the records, as ``rosbags`` does) and writes
``metadata.yaml`` from that scan. What the recorder had not yet written to the file (its open
chunk) is lost; everything before it can be read by ``rosbags``
(:func:`apf_experiments.bag_flight.read_flight`).
"""

from __future__ import annotations

from io import StringIO
from pathlib import Path
import struct

from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.storage_mcap import McapReader
from ruamel.yaml import YAML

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
    """Repair the recording in folder ``bag`` in place; return the number of messages kept.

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
    if not data.endswith(MAGIC) or len(data) < 2 * len(MAGIC) + 29:
        end = _complete_records_end(data)
        # DataEnd (crc 0: not checked), then a footer without summary, then the magic.
        tail = bytes([OP_DATA_END]) + struct.pack('<QI', 4, 0)
        tail += bytes([OP_FOOTER]) + struct.pack('<QQQI', 20, 0, 0, 0) + MAGIC
        path.write_bytes(data[:end] + tail)
    reader = McapReader(path)
    reader.open()
    try:
        meta, connections = reader.metadata, list(reader.connections)  # close() clears it
    finally:
        reader.close()
    count = meta.message_count
    start = meta.start_time if count else 0
    duration = max(0, meta.end_time - 1 - start) if count else 0
    info = {
        'version': BAG_VERSION,
        'storage_identifier': 'mcap',
        'relative_file_paths': [path.name],
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': c.topic, 'type': c.msgtype,
                'serialization_format': c.ext.serialization_format,  # type: ignore[union-attr]
                'offered_qos_profiles': dump_qos_v9(
                    c.ext.offered_qos_profiles),  # type: ignore[union-attr]
                'type_description_hash': c.digest},
             'message_count': c.msgcount}
            for c in connections],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': path.name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': count}],
        'custom_data': {'salvaged': 'the recorder did not close this bag'},
        'ros_distro': 'rosbags',
    }
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    text = StringIO()
    yaml.dump({'rosbag2_bagfile_information': info}, text)
    (bag / 'metadata.yaml').write_text(text.getvalue())
    return int(count)
