"""Reads an MCAP file written by `fastumi export mcap` with the `mcap` package and checks
every channel's schema and message count. argv: file, JSON {topic: [schema, count]}."""
import base64, json, sys
from collections import Counter
from mcap.reader import make_reader

path, want = sys.argv[1], json.loads(sys.argv[2])
counts, schemas, last = Counter(), {}, {}
with open(path, "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    for schema, channel, message in reader.iter_messages(log_time_order=True):
        assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
        json.loads(schema.data)
        body = json.loads(message.data)
        ts = body["timestamp"]
        assert abs(ts["sec"] * 1e9 + ts["nsec"] - message.log_time) < 1.5, (ts, message.log_time)
        if schema.name == "foxglove.CompressedImage":
            assert body["format"] == "jpeg" and base64.b64decode(body["data"])[:2] == b"\xff\xd8"
        if schema.name == "foxglove.FrameTransform":
            q = body["rotation"]
            assert abs(q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2 + q["w"] ** 2 - 1) < 1e-6
        counts[channel.topic] += 1
        schemas[channel.topic] = schema.name
got = {t: [schemas[t], counts[t]] for t in counts}
assert got == want, (got, want)
assert summary.statistics.message_count == sum(counts.values())
print("mcap ok:", json.dumps(got, sort_keys=True))
