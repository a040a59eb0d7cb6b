"""A recording cut short (its recorder killed) is made readable by rosbags again
(:func:`apf_experiments.graph.bag_salvage.salvage_bag`), without DDS."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from apf_experiments.graph.bag_salvage import salvage_bag

# 1 kB messages: about six of rosbags' 1 MB chunks, the unit a recorder writes to its file.
COUNT = 6_000


def write_bag(bag: Path) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    string = store.types['std_msgs/msg/String']
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/text', string.__msgtype__, typestore=store)
        for k in range(COUNT):
            msg = string(data=f'{k:08d}' * 125)
            writer.write(conn, k * 1_000_000, store.serialize_cdr(msg, string.__msgtype__))


@pytest.mark.parametrize('keep', [0.3, 0.8])
def test_a_cut_recording_is_readable_up_to_its_last_complete_record(tmp_path, keep):
    bag = tmp_path / 'bag'
    write_bag(bag)
    (mcap,) = bag.glob('*.mcap')
    data = mcap.read_bytes()
    # What a killed recorder leaves: no metadata.yaml, the file cut inside a record.
    (bag / 'metadata.yaml').unlink()
    mcap.write_bytes(data[:int(len(data) * keep)])
    with pytest.raises(Exception):  # noqa: B017 (rosbags' own error types vary)
        Reader(bag).open()
    kept = salvage_bag(bag)
    assert 0 < kept < COUNT
    with Reader(bag) as reader:
        stamps = [t for _, t, _ in reader.messages()]
    assert len(stamps) == kept
    assert stamps == [k * 1_000_000 for k in range(kept)]  # every message before the cut


def test_a_closed_recording_is_left_readable(tmp_path):
    bag = tmp_path / 'bag'
    write_bag(bag)
    assert salvage_bag(bag) == COUNT
    with Reader(bag) as reader:
        assert reader.message_count == COUNT


def test_a_folder_without_a_recording_is_refused(tmp_path):
    with pytest.raises(ValueError, match='expected one .mcap file'):
        salvage_bag(tmp_path)
