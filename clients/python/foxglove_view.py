#!/usr/bin/env python3
"""A plain Foxglove WebSocket client of `monitor run|attach --foxglove HOST:PORT`.

    python3 clients/python/foxglove_view.py --url ws://127.0.0.1:8765 --seconds 3
    python3 clients/python/foxglove_view.py --url ws://127.0.0.1:8765 --seconds 3 --out view.json
    python3 clients/python/foxglove_view.py --url ws://127.0.0.1:8765 --seconds 5 --stall

It speaks the protocol itself (subprotocol foxglove.sdk.v1, with the `websockets` and
`protobuf` packages): it waits for the server (up to --wait s), reads `serverInfo` and the
`advertise` of every channel, subscribes to all of them, and decodes each binary message
(opcode 1: subscription id u32, log time u64, payload) with the protobuf schema the channel
advertised. Nothing of this project is imported.

--stall subscribes and then never reads, for --seconds: a viewer that has stopped (the server
must drop for it, and the loop must not notice).

--out writes {"advertised": [{topic, encoding, schemaName, schemaEncoding}], "counts":
{topic: n}, "decode_errors": n, "samples": [[k, q1, ...]], "truth": [[k, q1, ...]],
"commands": [[k, tau1, ...]], "telemetry": [[k, q_ref1, ...]]}.
"""

import argparse
import asyncio
import base64
import json
import struct
import sys
import time

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

try:
    from websockets.asyncio.client import connect
except ImportError:  # websockets < 13
    from websockets import connect

SUBPROTOCOL = "foxglove.sdk.v1"


def message_class(schema_b64: str, name: str, cache: dict):
    """The protobuf class of `name` from a base64 FileDescriptorSet."""
    pool = cache.get(schema_b64)
    if pool is None:
        fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(schema_b64))
        pool = descriptor_pool.DescriptorPool()
        for f in fds.file:
            pool.Add(f)
        cache[schema_b64] = pool
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


async def connect_retrying(url: str, wait: float):
    until = time.monotonic() + wait
    while True:
        try:
            return await connect(url, subprotocols=[SUBPROTOCOL], max_size=None, max_queue=4)
        except OSError:
            if time.monotonic() > until:
                raise
            await asyncio.sleep(0.05)


async def view(a) -> dict:
    ws = await connect_retrying(a.url, a.wait)
    channels, subs, pools = {}, {}, {}
    out = {
        "advertised": [],
        "counts": {},
        "decode_errors": 0,
        "samples": [],
        "truth": [],
        "commands": [],
        "telemetry": [],
    }
    # The advertisements come first, as text.
    deadline = time.monotonic() + 10
    while len(channels) < a.channels and time.monotonic() < deadline:
        msg = await asyncio.wait_for(ws.recv(), timeout=10)
        if isinstance(msg, bytes):
            continue
        j = json.loads(msg)
        if j.get("op") == "advertise":
            for ch in j["channels"]:
                channels[ch["id"]] = ch
                out["advertised"].append({k: ch.get(k) for k in
                                          ("topic", "encoding", "schemaName", "schemaEncoding")})
    subscriptions = []
    for sid, (cid, ch) in enumerate(sorted(channels.items())):
        subs[sid] = (ch["topic"], message_class(ch["schema"], ch["schemaName"], pools))
        subscriptions.append({"id": sid, "channelId": cid})
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
    if a.stall:
        await asyncio.sleep(a.seconds)
        await ws.close()
        return out
    end = time.monotonic() + a.seconds
    while True:
        left = end - time.monotonic()
        if left <= 0:
            break
        try:
            msg = await asyncio.wait_for(ws.recv(), timeout=left)
        except asyncio.TimeoutError:
            break
        if not isinstance(msg, bytes) or len(msg) < 13 or msg[0] != 1:
            continue
        sid, _log_time = struct.unpack_from("<IQ", msg, 1)
        if sid not in subs:
            continue
        topic, cls = subs[sid]
        try:
            m = cls.FromString(msg[13:])
        except Exception:
            out["decode_errors"] += 1
            continue
        out["counts"][topic] = out["counts"].get(topic, 0) + 1
        if topic == "/ramp/samples":
            out["samples"].append([m.k, *m.q])
        elif topic == "/ramp/truth":
            out["truth"].append([m.k, *m.q])
        elif topic == "/ramp/commands":
            out["commands"].append([m.k, *m.tau])
        elif topic == "/ramp/telemetry":
            out["telemetry"].append([m.k, *m.q_ref])
    await ws.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", default="ws://127.0.0.1:8765")
    ap.add_argument("--seconds", type=float, default=3.0, help="how long to receive")
    ap.add_argument("--wait", type=float, default=30.0, help="seconds to wait for the server")
    ap.add_argument("--channels", type=int, default=6, help="channels to wait for")
    ap.add_argument("--stall", action="store_true", help="subscribe, then never read")
    ap.add_argument("--out", help="write what was received as JSON here")
    a = ap.parse_args()
    out = asyncio.run(view(a))
    if a.out:
        with open(a.out, "w") as f:
            json.dump(out, f)
    for ad in out["advertised"]:
        t = ad["topic"]
        print(f"{t:22} {ad['schemaName']:18} {out['counts'].get(t, 0):>7} messages")
    if out["decode_errors"]:
        print(f"{out['decode_errors']} messages did not decode", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
