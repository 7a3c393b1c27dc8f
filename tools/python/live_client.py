#!/usr/bin/env python3
"""A Foxglove WebSocket client (subprotocol foxglove.websocket.v1) for the tests of
`scour run --live` (tests/live.rs). It speaks the protocol as the viewer does, with
the `websockets` package, and decodes what it receives with Foxglove's official
schemas (foxglove-schemas-protobuf), not with ours.

    live_client.py follow URI --out RESULT.json [--lazy]
        Subscribes to every channel as it is advertised (with --lazy, to none
        until /particles is advertised, as a viewer whose panels show only the
        recording's topics), asks for the parameters,
        and reads until /status says the run has ended and the server closes. Checks
        as it goes and writes what it saw to RESULT.json:
        - serverInfo first, with the capabilities `parameters` and `time`;
        - every advertised schema: protobuf ones parse as a FileDescriptorSet that
          holds the named message, JSON ones keep to the viewer's subset (one type
          per field, see check_recording.py);
        - /particles decodes as foxglove.PointCloud, both with the official class and
          with the class built from the advertised schema, to the same message;
        - /metrics and /status messages validate against their advertised schemas;
        - a `Time` message precedes data of a later time, and data never goes back
          in time on a channel.
    live_client.py stall URI
        Subscribes to everything, then never reads again (a stalled viewer), with
        a small receive buffer. Sleeps until killed.
    live_client.py rude URI --out RESULT.json
        Sends what a viewer must not: raw garbage on a second connection, binary
        garbage, text that is not JSON, an unknown op, a subscription to a channel
        that does not exist, setParameters and a client advertisement; records the
        status replies; then subscribes to /particles, reads one message and drops
        the connection without a close frame, mid-run.
"""

import argparse
import base64
import json
import pathlib
import socket
import struct
import sys
import time
import urllib.parse

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from websockets.sync.client import connect

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from check_recording import message_errors, viewer_subset_errors  # noqa: E402

SUBPROTOCOL = "foxglove.websocket.v1"


def fail(message):
    print(f"FAIL: {message}", file=sys.stderr)
    sys.exit(1)


def protobuf_class(channel):
    """The message class that the advertised FileDescriptorSet defines."""
    data = base64.b64decode(channel["schema"])
    files = descriptor_pb2.FileDescriptorSet.FromString(data)
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    descriptor = pool.FindMessageTypeByName(channel["schemaName"])
    return message_factory.GetMessageClass(descriptor)


def check_advertised(channel):
    if channel["schemaEncoding"] == "protobuf":
        if channel["encoding"] != "protobuf":
            fail(f"{channel['topic']}: protobuf schema on a {channel['encoding']} channel")
        protobuf_class(channel)
    elif channel["schemaEncoding"] == "jsonschema":
        if channel["encoding"] != "json":
            fail(f"{channel['topic']}: JSON schema on a {channel['encoding']} channel")
        problems = viewer_subset_errors(json.loads(channel["schema"]))
        if problems:
            fail(f"{channel['topic']}: schema outside the viewer's subset: {problems}")
    else:
        fail(f"{channel['topic']}: unknown schema encoding {channel['schemaEncoding']}")


def parse_data(frame):
    op = frame[0]
    if op == 1:
        subscription, time_ns = struct.unpack_from("<IQ", frame, 1)
        return ("data", subscription, time_ns, frame[13:])
    if op == 2:
        (time_ns,) = struct.unpack_from("<Q", frame, 1)
        return ("time", None, time_ns, None)
    fail(f"unknown binary opcode {op}")


def follow(uri, out, lazy=False):
    result = {
        "channels": {},
        "particles": [],
        "metrics": [],
        "status": [],
        "status_ops": [],
        "geometry": 0,
        "bed": 0,
        "bed_profile": 0,
        "parameters": None,
        "time_messages": 0,
    }
    channels = {}
    subscriptions = {}
    classes = {}
    last_time = {}
    clock = None
    next_subscription = 0
    waiting = []
    with connect(uri, subprotocols=[SUBPROTOCOL], max_size=None, open_timeout=30) as ws:
        if ws.subprotocol != SUBPROTOCOL:
            fail(f"the server chose subprotocol {ws.subprotocol!r}")
        first = json.loads(ws.recv(timeout=30))
        if first.get("op") != "serverInfo":
            fail(f"first message is {first.get('op')!r}, not serverInfo")
        for capability in ("parameters", "time"):
            if capability not in first.get("capabilities", []):
                fail(f"serverInfo lacks the capability {capability!r}")
        result["server_info"] = first
        ws.send(json.dumps({"op": "getParameters", "parameterNames": [], "id": "all"}))
        ended = False
        while True:
            try:
                message = ws.recv(timeout=120)
            except Exception:  # closed by the server after the end
                break
            if isinstance(message, str):
                value = json.loads(message)
                op = value.get("op")
                if op == "advertise":
                    for channel in value["channels"]:
                        check_advertised(channel)
                        channels[channel["id"]] = channel
                        result["channels"][channel["topic"]] = {
                            "schemaName": channel["schemaName"],
                            "encoding": channel["encoding"],
                        }
                        if channel["encoding"] == "protobuf":
                            classes[channel["id"]] = protobuf_class(channel)
                        waiting.append(channel)
                    if lazy and not any(c["topic"] == "/particles" for c in channels.values()):
                        continue
                    new = []
                    for channel in waiting:
                        subscriptions[next_subscription] = channel
                        new.append({"id": next_subscription, "channelId": channel["id"]})
                        next_subscription += 1
                    waiting = []
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                elif op == "parameterValues":
                    result["parameters"] = {p["name"]: p["value"] for p in value["parameters"]}
                elif op == "status":
                    result["status_ops"].append(value)
                else:
                    fail(f"unexpected op {op!r}")
                continue
            kind, subscription, time_ns, payload = parse_data(message)
            if kind == "time":
                clock = time_ns
                result["time_messages"] += 1
                continue
            channel = subscriptions.get(subscription)
            if channel is None:
                fail(f"data for unknown subscription {subscription}")
            topic = channel["topic"]
            if clock is None or time_ns > clock:
                fail(f"{topic} at {time_ns} ns without a Time message at or after it")
            previous = last_time.get(topic)
            # The latched message a subscription starts with may repeat the last one.
            if previous is not None and time_ns < previous:
                fail(f"{topic} went back in time: {time_ns} after {previous}")
            last_time[topic] = time_ns
            if topic == "/particles":
                official = PointCloud.FromString(payload)
                advertised = classes[channel["id"]].FromString(payload)
                if advertised.SerializeToString() != official.SerializeToString():
                    fail("/particles decodes differently with the advertised schema")
                count = len(official.data) // official.point_stride
                if count * official.point_stride != len(official.data):
                    fail("/particles: data is not a whole number of points")
                result["particles"].append([time_ns, count])
            elif topic in ("/geometry", "/bed"):
                SceneUpdate.FromString(payload)
                result[topic[1:]] += 1
            elif topic in ("/metrics", "/status", "/bed_profile"):
                value = json.loads(payload)
                schema = json.loads(channel["schema"])
                problems = message_errors(schema, value)
                if problems:
                    fail(f"{topic}: message outside its schema: {problems}")
                if topic == "/metrics":
                    result["metrics"].append([time_ns, value])
                elif topic == "/status":
                    result["status"].append([time_ns, value])
                    if value["state"] != "running":
                        ended = True
                else:
                    result["bed_profile"] += 1
            else:
                fail(f"data on unexpected topic {topic}")
        if not ended:
            fail("the connection closed before /status said the run had ended")
    pathlib.Path(out).write_text(json.dumps(result))
    print(
        f"follow: {len(result['particles'])} particle frames, {len(result['metrics'])} metrics, "
        f"final state {result['status'][-1][1]['state']}"
    )


def subscribe_all(ws, seen=()):
    """Reads until /particles is advertised, subscribing to what is advertised:
    first to the advertisements in `seen`, which the caller read before."""
    next_id = 0
    topics = set()
    deadline = time.time() + 60
    pending = list(seen)
    while "/particles" not in topics:
        if time.time() > deadline:
            fail("/particles was never advertised")
        if pending:
            value = pending.pop(0)
        else:
            message = ws.recv(timeout=60)
            if not isinstance(message, str):
                continue
            value = json.loads(message)
        if value.get("op") == "advertise":
            subscriptions = []
            for channel in value["channels"]:
                topics.add(channel["topic"])
                subscriptions.append({"id": next_id, "channelId": channel["id"]})
                next_id += 1
            ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
    return next_id


def stall(uri):
    host, port = urllib.parse.urlsplit(uri).hostname, urllib.parse.urlsplit(uri).port
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect((host, port))
    # One frame of read-ahead: the client library stops reading the socket then.
    with connect(
        uri, sock=sock, subprotocols=[SUBPROTOCOL], max_size=None, max_queue=1, open_timeout=30
    ) as ws:
        subscribe_all(ws)
        print("stall: subscribed; not reading any more", flush=True)
        while True:
            time.sleep(3600)


def rude(uri, out):
    host, port = urllib.parse.urlsplit(uri).hostname, urllib.parse.urlsplit(uri).port
    # Not WebSocket at all.
    raw = socket.create_connection((host, port))
    raw.sendall(b"\x00\xffGARBAGE\r\n\r\n" * 64)
    raw.close()
    with connect(uri, subprotocols=[SUBPROTOCOL], max_size=None, open_timeout=30) as ws:
        json.loads(ws.recv(timeout=30))  # serverInfo
        requests = [
            b"\x07\x00\x01garbage",
            "this is not JSON",
            json.dumps({"op": "frobnicate"}),
            json.dumps({"op": "subscribe", "subscriptions": [{"id": 99, "channelId": 9999}]}),
            json.dumps({"op": "setParameters", "parameters": [{"name": "numerics.time_step_s", "value": 1.0}], "id": "s"}),
            json.dumps({"op": "advertise", "channels": [{"id": 1, "topic": "/x", "encoding": "json", "schemaName": "x"}]}),
        ]
        for request in requests:
            ws.send(request)
        statuses = []
        # The channels may be advertised while the replies come (a run that has
        # already written its first frame advertises /particles at once): kept, to
        # subscribe to them after.
        advertised = []
        deadline = time.time() + 30
        while len(statuses) < len(requests) and time.time() < deadline:
            message = ws.recv(timeout=30)
            if isinstance(message, str):
                value = json.loads(message)
                if value.get("op") == "status":
                    statuses.append(value)
                elif value.get("op") == "advertise":
                    advertised.append(value)
        if len(statuses) < len(requests):
            fail(f"{len(statuses)} status replies to {len(requests)} bad requests")
        subscribe_all(ws, advertised)
        got = None
        deadline = time.time() + 60
        while got is None and time.time() < deadline:
            message = ws.recv(timeout=60)
            if isinstance(message, bytes) and message[0] == 1:
                got = len(message)
        if got is None:
            fail("no data after subscribing")
        # Drop the connection without a close frame.
        ws.socket.shutdown(socket.SHUT_RDWR)
        ws.socket.close()
    pathlib.Path(out).write_text(json.dumps({"statuses": statuses, "data_bytes": got}))
    print(f"rude: {len(statuses)} error statuses, then dropped the connection")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("mode", choices=["follow", "stall", "rude"])
    parser.add_argument("uri")
    parser.add_argument("--out")
    parser.add_argument("--lazy", action="store_true")
    args = parser.parse_args()
    if args.mode == "follow":
        follow(args.uri, args.out, args.lazy)
    elif args.mode == "stall":
        stall(args.uri)
    else:
        rude(args.uri, args.out)


if __name__ == "__main__":
    main()
