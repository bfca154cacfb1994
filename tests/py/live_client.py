"""A Foxglove WebSocket client (subprotocol foxglove.sdk.v1) for the live-view test.

Usage: live_client.py PORT TIMEOUT_S [--stay] [--garbage]
Connects to ws://127.0.0.1:PORT (retrying while the learner starts), subscribes to /tf and
/metrics, decodes one message of each (/tf with the protobuf schema the server advertises,
/metrics as JSON) and prints one JSON line: {"tf": [child frame ids], "metrics": {...}}.
Exits non-zero if either does not arrive within TIMEOUT_S. With --stay it keeps receiving
until the server closes or TIMEOUT_S passes (to measure what a connected client costs a run),
and also prints how many messages arrived on each topic (`counts`). With --garbage it first
sends, once it has both messages, what a hostile client would: text that is not JSON, client-publish, parameter, service
and asset requests, and binary frames of random bytes; it prints the capabilities the server
advertised (`capabilities`).
"""

import asyncio
import base64
import json
import random
import struct
import sys
import time

import websockets
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory


def protobuf_class(channel):
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


GARBAGE_TEXT = [
    "not json at all {",
    json.dumps({"op": "advertise", "channels": [{"id": 1, "topic": "/x", "encoding": "json", "schemaName": "x"}]}),
    json.dumps({"op": "getParameters", "parameterNames": ["lr"], "id": "a"}),
    json.dumps({"op": "setParameters", "parameters": [{"name": "lr", "value": 1.0}]}),
    json.dumps({"op": "subscribeParameterUpdates", "parameterNames": ["lr"]}),
    json.dumps({"op": "fetchAsset", "uri": "file:///etc/passwd", "requestId": 1}),
    json.dumps({"op": "subscribe", "subscriptions": [{"id": 99, "channelId": 123456}]}),
    json.dumps({"op": "unsubscribe", "subscriptionIds": [42]}),
    json.dumps({"op": 7}),
]


async def send_garbage(ws):
    rng = random.Random(7)
    for t in GARBAGE_TEXT:
        await ws.send(t)
    for op in (1, 2, 3, 255):  # client message data, service call, playback, unknown
        for n in (0, 1, 5, 64, 4096):
            await ws.send(bytes([op]) + bytes(rng.randrange(256) for _ in range(n)))


async def main(port, timeout, stay, garbage):
    deadline = time.time() + timeout
    while True:
        try:
            ws = await websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None
            )
            break
        except OSError:
            if time.time() > deadline:
                sys.exit("no server")
            await asyncio.sleep(0.2)
    subs, got, sid, counts, caps = {}, {}, 1, {}, None
    while time.time() < deadline and (stay or len(got) < 2):
        try:
            m = await asyncio.wait_for(ws.recv(), max(0.1, deadline - time.time()))
        except (asyncio.TimeoutError, websockets.ConnectionClosed):
            break
        if isinstance(m, str):
            j = json.loads(m)
            if j.get("op") == "serverInfo":
                caps = j.get("capabilities", [])
            if j.get("op") != "advertise":
                continue
            for c in j["channels"]:
                if c["topic"] in ("/tf", "/metrics"):
                    subs[sid] = c
                    sub = {"id": sid, "channelId": c["id"]}
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
                    sid += 1
        elif m[0] == 1:
            (s,) = struct.unpack_from("<I", m, 1)
            c = subs.get(s)
            if c is not None:
                counts[c["topic"]] = counts.get(c["topic"], 0) + 1
            if c is None or c["topic"] in got:
                continue
            payload = m[13:]
            if c["topic"] == "/tf":
                tf = protobuf_class(c).FromString(payload)
                got["/tf"] = [t.child_frame_id for t in tf.transforms]
            else:
                got["/metrics"] = json.loads(payload)
    if garbage:
        try:
            await send_garbage(ws)
            end = time.time() + 2.0
            while time.time() < end:
                await asyncio.wait_for(ws.recv(), max(0.1, end - time.time()))
        except (asyncio.TimeoutError, websockets.ConnectionClosed):
            pass
    await ws.close()
    print(json.dumps({"tf": got.get("/tf"), "metrics": got.get("/metrics"), "counts": counts, "capabilities": caps}))
    if len(got) < 2:
        sys.exit(f"within {timeout} s only {sorted(got)} arrived")


asyncio.run(main(int(sys.argv[1]), float(sys.argv[2]), "--stay" in sys.argv[3:], "--garbage" in sys.argv[3:]))
