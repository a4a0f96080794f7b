"""Reads a flexcrank bag with two independent readers and prints what they
decoded as JSON: rosbags (metadata.yaml, types built from the definitions
stored in the bag) and mcap with mcap-ros2-support.

usage: read_bag.py BAG_DIR
"""
import json
import math
import sys
from pathlib import Path

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

bag = Path(sys.argv[1])
out = {"rosbags": {}, "mcap": {}}


def plain(v):
    """A decoded message as JSON-able data."""
    if hasattr(v, "__dataclass_fields__"):
        return {k: plain(getattr(v, k)) for k in v.__dataclass_fields__ if k != "__msgtype__"}
    if hasattr(v, "__slots__") and not isinstance(v, (str, bytes)):
        return {k: plain(getattr(v, k)) for k in v.__slots__}
    if hasattr(v, "tolist"):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)
    return v


# rosbags: an empty typestore, filled only from the bag's own definitions.
store = get_typestore(Stores.EMPTY)
with Reader(bag) as r:
    for c in r.connections:
        store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
    counts, samples = {}, {}
    for conn, t, raw in r.messages():
        msg = store.deserialize_cdr(raw, conn.msgtype)
        counts[conn.topic] = counts.get(conn.topic, 0) + 1
        samples.setdefault(conn.topic, []).append(plain(msg))
    out["rosbags"]["counts"] = counts
    out["rosbags"]["metadata_counts"] = {c.topic: c.msgcount for c in r.connections}
    out["rosbags"]["types"] = {c.topic: c.msgtype for c in r.connections}
    out["rosbags"]["samples"] = {k: [v[0], v[len(v) // 2], v[-1]] for k, v in samples.items()}

# mcap + mcap-ros2-support: every message decoded.
mcap_file = next(bag.glob("*.mcap"))
with open(mcap_file, "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    counts = {}
    last = {}
    for schema, channel, message, decoded in reader.iter_decoded_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        last[channel.topic] = decoded
    out["mcap"]["counts"] = counts
    out["mcap"]["profile"] = reader.get_header().profile
    out["mcap"]["type_hashes"] = {c.topic: c.metadata.get("topic_type_hash")
                                  for c in reader.get_summary().channels.values()}
    ms = last.get("/mechanism_state")
    out["mcap"]["last_mechanism_state"] = None if ms is None else {
        "step": ms.step, "crank_angle": ms.crank_angle, "mid_defl": ms.mid_defl,
        "dof_values": list(ms.dof_values), "torque_command": ms.torque_command,
    }
print(json.dumps(out))
