#!/usr/bin/env python3
"""Checks a scour recording with Foxglove's own readers (not with our writer).

    check_recording.py RUN_DIR [--status completed|unstable|interrupted]

RUN_DIR holds recording.mcap, metrics.csv and summary.json. Checks that:
- the file has its summary, statistics and chunk indexes, and reads back by index;
- every channel decodes: /particles, /geometry and /bed (when present) with the official
  foxglove-schemas-protobuf classes (and with the schema stored in the file), /metrics
  as JSON against its JSON schema's columns;
- log time equals publish time, timestamps never decrease per channel, and /metrics
  times and values equal metrics.csv rows;
- the /particles point count equals the particle count of metrics.csv at that time;
- the scene is attached, the parameters and the run status are metadata records, and
  the status matches summary.json (and --status when given).
Prints one line per check and exits non-zero on the first failure.
"""

import argparse
import csv
import json
import math
import pathlib
import sys

from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate


class JsonDecoderFactory(McapDecoderFactory):
    """Decodes `json` messages, as Foxglove does for JSON channels."""

    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def fail(message):
    print(f"FAIL: {message}")
    sys.exit(1)


def ok(message):
    print(f"ok: {message}")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir", type=pathlib.Path)
    parser.add_argument("--status")
    args = parser.parse_args()
    path = args.run_dir / "recording.mcap"
    rows = list(csv.DictReader(open(args.run_dir / "metrics.csv")))
    summary_json = json.loads((args.run_dir / "summary.json").read_text())

    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        summary = reader.get_summary()
        if summary is None:
            fail("no summary section")
        if not summary.chunk_indexes:
            fail("no chunk indexes")
        if summary.statistics is None or summary.statistics.message_count == 0:
            fail("no statistics")
        ok(f"summary: {summary.statistics.message_count} messages, {len(summary.chunk_indexes)} indexed chunks")
        topics = {c.topic: c for c in summary.channels.values()}
        for topic, schema_name in [("/particles", "foxglove.PointCloud"), ("/geometry", "foxglove.SceneUpdate"), ("/metrics", "scour.Metrics")]:
            if topic not in topics:
                fail(f"channel {topic} missing")
            schema = summary.schemas[topics[topic].schema_id]
            if schema.name != schema_name:
                fail(f"{topic} has schema {schema.name}, expected {schema_name}")
        ok("channels /particles, /geometry, /metrics with their schemas")

        last_time = {}
        particle_frames = metrics_messages = bed_messages = 0
        metrics_by_time = {}
        columns = json.loads(summary.schemas[topics["/metrics"].schema_id].data)["properties"].keys()
        # Read by index (as Foxglove seeks), decoding each message.
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            if message.log_time != message.publish_time:
                fail(f"{channel.topic}: log time {message.log_time} != publish time {message.publish_time}")
            if message.log_time < last_time.get(channel.topic, 0):
                fail(f"{channel.topic}: time goes back at {message.log_time}")
            last_time[channel.topic] = message.log_time
            if channel.topic == "/particles":
                cloud = PointCloud()
                cloud.ParseFromString(message.data)
                if cloud.frame_id != "scour":
                    fail(f"frame id {cloud.frame_id!r}")
                names = [f.name for f in cloud.fields]
                if names[:4] != ["x", "y", "speed", "pressure"] or "phase" not in names or "bed_bound" not in names:
                    fail(f"point fields {names}")
                if decoded.point_stride != cloud.point_stride:
                    fail("the file's schema and the official one disagree")
                points = len(cloud.data) // cloud.point_stride
                if len(cloud.data) % cloud.point_stride:
                    fail("point data is not a whole number of points")
                stamp = cloud.timestamp.seconds * 10**9 + cloud.timestamp.nanos
                if stamp != message.log_time:
                    fail(f"point cloud timestamp {stamp} != log time {message.log_time}")
                row = min(rows, key=lambda r: abs(float(r["time_s"]) * 1e9 - message.log_time))
                if abs(float(row["time_s"]) * 1e9 - message.log_time) > 1.0:
                    fail(f"no metrics row at particle frame {message.log_time} ns")
                expected = sum(int(float(row[c])) for c in ["n_fluid", "n_wall", "n_dummy_wall", "n_solid"])
                if points != expected:
                    fail(f"{points} points at t = {row['time_s']} s, metrics.csv counts {expected}")
                particle_frames += 1
            elif channel.topic == "/bed":
                update = SceneUpdate()
                update.ParseFromString(message.data)
                lines = update.entities[0].lines if update.entities else []
                if len(lines) != 2 or not lines[0].points or len(lines[0].points) != len(lines[1].points):
                    fail("/bed needs the current and the initial surface as two line strips of equal length")
                bed_messages += 1
            elif channel.topic == "/geometry":
                update = SceneUpdate()
                update.ParseFromString(message.data)
                if not update.entities or not update.entities[0].lines:
                    fail("geometry has no wall lines")
            elif channel.topic == "/metrics":
                values = json.loads(message.data)
                if set(values) != set(columns):
                    fail(f"metrics message columns {sorted(values)} != schema {sorted(columns)}")
                metrics_by_time[message.log_time] = values
                metrics_messages += 1
        if particle_frames == 0:
            fail("no particle frame")
        ok(f"{particle_frames} particle frames decode with foxglove.PointCloud; counts match metrics.csv")
        if "/bed" in topics:
            if bed_messages != len(rows):
                fail(f"{bed_messages} /bed messages, metrics.csv has {len(rows)} rows")
            ok(f"/bed: {len(rows)} foxglove.SceneUpdate messages with the current and the initial bed")
        if metrics_messages != len(rows):
            fail(f"{metrics_messages} /metrics messages, metrics.csv has {len(rows)} rows")
        for row in rows:
            t = round(float(row["time_s"]) * 1e9)
            message = metrics_by_time.get(t)
            if message is None:
                fail(f"no /metrics message at {t} ns")
            for column, text in row.items():
                value, recorded = float(text), message[column]
                if math.isnan(value):
                    if recorded is not None:
                        fail(f"{column} at {t} ns: NaN recorded as {recorded}")
                elif recorded is None or abs(recorded - value) > 1e-9 * max(1.0, abs(value)):
                    fail(f"{column} at {t} ns: {recorded} in the recording, {value} in metrics.csv")
        ok(f"{metrics_messages} /metrics messages equal metrics.csv, times monotonic, log = publish time")

        attachments = list(reader.iter_attachments())
        if not attachments or not attachments[0].data:
            fail("the scene is not attached")
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        if "parameters" not in metadata or "numerics.particle_spacing_m" not in metadata["parameters"]:
            fail("no parameters metadata")
        status = metadata.get("run", {}).get("status")
        if status != summary_json["status"]:
            fail(f"run status {status!r} in the recording, {summary_json['status']!r} in summary.json")
        if args.status and status != args.status:
            fail(f"run status {status!r}, expected {args.status!r}")
        ok(f"scene attached ({attachments[0].name}), parameters and run status {status!r} recorded")


if __name__ == "__main__":
    main()
