#!/usr/bin/env python3
"""Checks a scour recording with Foxglove's own readers (not with our writer).

    check_recording.py RUN_DIR [--status completed|unstable|interrupted]

RUN_DIR holds recording.mcap, metrics.csv and summary.json. Checks that:
- the file has its summary, statistics and chunk indexes, and reads back by index;
- every chunk has message indexes: the viewers' indexed reader (@mcap/core's
  ChunkCursor, in Foxglove and its fork) refuses a chunk whose index has
  message_index_length 0 ("Chunks without message indexes are not currently
  supported"), such as a chunk closed while it held only schemas and channels;
- every channel decodes: /particles, /geometry and /bed (when present) with the official
  foxglove-schemas-protobuf classes (and with the schema stored in the file), /metrics
  and /bed_profile (when present) as JSON against their JSON schemas;
- every JSON schema keeps to the subset that Foxglove's viewer (and its open-source
  fork) parses: an object of named properties, each with exactly one `type` string
  among number, integer, string, boolean, object and array; no type unions, no
  `null`, no `oneOf`/`anyOf`/`allOf`/`$ref` (the viewer takes one type per field and
  drops a channel whose schema has a union, e.g. `Unsupported type ["number","null"]`);
- every /metrics message validates against its schema: known fields only, each of its
  schema's type, and a field is absent exactly where metrics.csv has NaN;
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


VIEWER_TYPES = {"number", "integer", "string", "boolean", "object", "array"}
VIEWER_KEYWORDS = {"type", "properties", "items", "description", "title", "required", "$schema"}


def viewer_subset_errors(schema, where="schema"):
    """What of `schema` lies outside the JSON-schema subset the viewer parses."""
    if not isinstance(schema, dict):
        return [f"{where} is not an object"]
    errors = [f"{where} uses {key!r}" for key in schema if key not in VIEWER_KEYWORDS]
    kind = schema.get("type")
    if not isinstance(kind, str) or kind not in VIEWER_TYPES:
        errors.append(f"{where} has type {json.dumps(kind)}: one of {sorted(VIEWER_TYPES)} expected")
    for name, sub in (schema.get("properties") or {}).items():
        errors += viewer_subset_errors(sub, f"{where}.{name}")
    if "items" in schema:
        errors += viewer_subset_errors(schema["items"], f"{where}.items")
    return errors


def json_type_matches(value, kind):
    if kind == "number":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    return {"string": str, "boolean": bool, "object": dict, "array": list}[kind] is type(value)


def message_errors(schema, value, where="message"):
    """What of `value` does not validate against `schema` (of the viewer's subset):
    a value of another type, or a field the schema does not name."""
    kind = schema["type"]
    if not json_type_matches(value, kind):
        return [f"{where} = {value!r} is not of type {kind}"]
    errors = []
    if kind == "object":
        properties = schema.get("properties", {})
        for name, sub in value.items():
            if name in properties:
                errors += message_errors(properties[name], sub, f"{where}.{name}")
            else:
                errors.append(f"{where}.{name} is not in the schema")
    elif kind == "array" and "items" in schema:
        for k, sub in enumerate(value):
            errors += message_errors(schema["items"], sub, f"{where}[{k}]")
    return errors


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir", type=pathlib.Path, nargs="?")
    parser.add_argument("--status")
    parser.add_argument("--self-test", action="store_true", help="check the schema check itself")
    args = parser.parse_args()
    if args.self_test:
        union = {"type": "object", "properties": {"contact_count": {"type": ["number", "null"]}}}
        nullable = {"type": "object", "properties": {"x": {"type": "null"}}}
        nested = {"type": "object", "properties": {"p": {"type": "object", "properties": {"q": {"anyOf": []}}}}}
        good = {"type": "object", "properties": {"x": {"type": "number"}, "v": {"type": "array", "items": {"type": "number"}}}}
        for name, schema in [("union", union), ("null", nullable), ("nested anyOf", nested)]:
            if not viewer_subset_errors(schema):
                fail(f"the schema check accepts a {name} schema")
            ok(f"refused, {name}: {'; '.join(viewer_subset_errors(schema))}")
        if viewer_subset_errors(good):
            fail(f"the schema check refuses a good schema: {viewer_subset_errors(good)}")
        ok("accepted: one type per field")
        return
    if args.run_dir is None:
        parser.error("RUN_DIR is required")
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
        for chunk in summary.chunk_indexes:
            if chunk.message_index_length == 0 or not chunk.message_index_offsets:
                fail(
                    f"the chunk at byte {chunk.chunk_start_offset} has no message index, "
                    "which the viewer's indexed reader refuses"
                )
        ok("every chunk has message indexes")
        topics = {c.topic: c for c in summary.channels.values()}
        for topic, schema_name in [("/particles", "foxglove.PointCloud"), ("/geometry", "foxglove.SceneUpdate"), ("/metrics", "scour.Metrics")]:
            if topic not in topics:
                fail(f"channel {topic} missing")
            schema = summary.schemas[topics[topic].schema_id]
            if schema.name != schema_name:
                fail(f"{topic} has schema {schema.name}, expected {schema_name}")
        ok("channels /particles, /geometry, /metrics with their schemas")

        last_time = {}
        particle_frames = metrics_messages = bed_messages = profile_messages = 0
        profile_properties = (
            json.loads(summary.schemas[topics["/bed_profile"].schema_id].data)["properties"]
            if "/bed_profile" in topics
            else {}
        )
        metrics_by_time = {}
        for schema in summary.schemas.values():
            if schema.encoding == "jsonschema":
                errors = viewer_subset_errors(json.loads(schema.data), schema.name)
                if errors:
                    fail(f"JSON schema {schema.name} is outside what the viewer parses: {'; '.join(errors)}")
        ok("every JSON schema keeps to the viewer's subset (one type per field, no unions or null)")
        metrics_properties = json.loads(summary.schemas[topics["/metrics"].schema_id].data)["properties"]
        columns = metrics_properties.keys()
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
            elif channel.topic == "/bed_profile":
                values = json.loads(message.data)
                if set(values) != set(profile_properties):
                    fail(f"/bed_profile fields {sorted(values)}, schema {sorted(profile_properties)}")
                lengths = {len(v) for v in values.values()}
                if len(lengths) != 1 or 0 in lengths:
                    fail(f"/bed_profile arrays of lengths {sorted(lengths)}: one length expected")
                for name, array in values.items():
                    kind = profile_properties[name]["items"]["type"]
                    if not all(json_type_matches(v, kind) for v in array):
                        fail(f"/bed_profile {name} holds values that are not of type {kind}")
                profile_messages += 1
            elif channel.topic == "/geometry":
                update = SceneUpdate()
                update.ParseFromString(message.data)
                if not update.entities or not update.entities[0].lines:
                    fail("geometry has no wall lines")
            elif channel.topic == "/metrics":
                values = json.loads(message.data)
                unknown = set(values) - set(columns)
                if unknown:
                    fail(f"metrics message fields {sorted(unknown)} are not in the schema")
                for name, value in values.items():
                    if not json_type_matches(value, metrics_properties[name]["type"]):
                        fail(f"metrics field {name} = {value!r} is not of type {metrics_properties[name]['type']}")
                metrics_by_time[message.log_time] = values
                metrics_messages += 1
        if particle_frames == 0:
            fail("no particle frame")
        ok(f"{particle_frames} particle frames decode with foxglove.PointCloud; counts match metrics.csv")
        if "/bed" in topics:
            if bed_messages != len(rows):
                fail(f"{bed_messages} /bed messages, metrics.csv has {len(rows)} rows")
            ok(f"/bed: {len(rows)} foxglove.SceneUpdate messages with the current and the initial bed")
            if profile_messages != len(rows):
                fail(f"{profile_messages} /bed_profile messages, metrics.csv has {len(rows)} rows")
            ok(f"/bed_profile: {profile_messages} JSON messages valid against their schema, arrays of one length")
        if metrics_messages != len(rows):
            fail(f"{metrics_messages} /metrics messages, metrics.csv has {len(rows)} rows")
        for row in rows:
            t = round(float(row["time_s"]) * 1e9)
            message = metrics_by_time.get(t)
            if message is None:
                fail(f"no /metrics message at {t} ns")
            for column, text in row.items():
                value, recorded = float(text), message.get(column)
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
