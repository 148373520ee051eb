#!/usr/bin/env python3
"""Read a run's recording.mcap with the standard `mcap` and `mcap-protobuf-support` packages.

    python3 clients/python/read_recording.py runs/<run>/recording.mcap            # counts per topic
    python3 clients/python/read_recording.py REC --topic /ramp/samples --head 3  # a few messages
    python3 clients/python/read_recording.py REC --dump out.json                 # k and q per cycle

Nothing of this project is imported: the schema (ramp.proto's FileDescriptorSet) travels in the
recording, and mcap-protobuf-support builds the message classes from it. Samples and commands
hold exact doubles; telemetry and truth floats (see monitor/proto/ramp.proto).

--dump writes {"channels": {topic: [schema name, schema encoding, message encoding]},
"counts": {topic: n}, "samples": [[k, q1, ...], ...], "truth": [[k, q1, ...], ...],
"scenario": path or null}, in file order.
"""

import argparse
import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording")
    ap.add_argument("--topic", help="print the messages of this topic")
    ap.add_argument("--head", type=int, default=5, help="how many of them to print")
    ap.add_argument("--dump", help="write channels, counts, and k and q of samples and truth")
    a = ap.parse_args()

    counts, channels, shown = {}, {}, 0
    samples, truth = [], []
    scenario = None
    with open(a.recording, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for m in reader.iter_metadata():
            if m.name == "ramp.scenario":
                scenario = m.metadata.get("path")
        f.seek(0)
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        # in_log_time_order=False: file order, read chunk by chunk without message indexes
        for schema, channel, message, decoded in reader.iter_decoded_messages(
            log_time_order=False
        ):
            t = channel.topic
            counts[t] = counts.get(t, 0) + 1
            channels[t] = [schema.name, schema.encoding, channel.message_encoding]
            if t == "/ramp/samples":
                samples.append([decoded.k, *decoded.q])
            elif t == "/ramp/truth":
                truth.append([decoded.k, *decoded.q])
            if a.topic == t and shown < a.head:
                shown += 1
                print(f"--- {t} log_time {message.log_time}")
                print(decoded)
    if a.dump:
        with open(a.dump, "w") as out:
            json.dump({"channels": channels, "counts": counts, "samples": samples,
                       "truth": truth, "scenario": scenario}, out)
    if not a.topic:
        for t in sorted(counts):
            print(f"{t:22} {counts[t]:>9} messages  ({channels[t][0]}, {channels[t][2]})")
        if scenario:
            print(f"scenario: {scenario}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
