"""Whether recovered bags hold a prefix of the original's messages, read
with an independent reader (the mcap package): for each recovered bag
directory, the number of messages and whether they are the original's
first ones, topic and bytes alike.

usage: mcap_prefix.py ORIGINAL_DIR RECOVERED_DIR...
"""
import hashlib
import json
import sys
from pathlib import Path

from mcap.reader import make_reader


def messages(bag_dir):
    f = next(p for p in Path(bag_dir).iterdir() if p.suffix == ".mcap")
    with open(f, "rb") as s:
        return [(c.topic, hashlib.sha256(m.data).hexdigest())
                for _, c, m in make_reader(s).iter_messages(log_time_order=False)]


original = messages(sys.argv[1])
out = {}
for d in sys.argv[2:]:
    got = messages(d)
    out[d] = {"kept": len(got), "prefix": got == original[:len(got)]}
print(json.dumps({"original": len(original), "recovered": out}))
