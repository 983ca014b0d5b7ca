"""Writing rosbag2 MCAP bags with rosbags' own writer, with the real message definitions embedded (standard types
from rosbags' ROS 2 store, ours from msg/msg/*.msg): the stand-in for our recorder in the plot tests, and the
writer of launch_scripts/rclpy_bag.py."""

from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

REPO = Path(__file__).resolve().parents[2]


def typestore():
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for p in sorted((REPO / "msg" / "msg").glob("*.msg")):
        types.update(get_types_from_msg(p.read_text(), f"continuum_msgs/msg/{p.stem}"))
    ts.register(types)
    return ts


class BagWriter:
    """`with BagWriter(path) as w: w.write(topic, msgtype, t_ns, msg_or_cdr_bytes)`."""

    def __init__(self, path):
        self.ts = typestore()
        self.writer = Writer(Path(path), version=9, storage_plugin=StoragePlugin.MCAP)
        self.conns = {}

    def __enter__(self):
        self.writer.open()
        return self

    def __exit__(self, *exc):
        self.writer.close()

    def write(self, topic, msgtype, t_ns, msg):
        c = self.conns.get(topic)
        if c is None:
            c = self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.ts)
        data = msg if isinstance(msg, (bytes, bytearray, memoryview)) else self.ts.serialize_cdr(msg, msgtype)
        self.writer.write(c, int(t_ns), bytes(data))
