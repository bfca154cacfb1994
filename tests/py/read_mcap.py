"""Reads ganglion recordings with Foxglove's own Python reader, an independent check.

Usage: read_mcap.py FILE... ; prints one JSON object: per file the channels, message counts,
and decoded sums that the Rust side can compare. Truncated files are read with
NonSeekingReader(log_time_order=False): the default order buffers and yields nothing there.
"""
import json
import sys

from mcap.reader import NonSeekingReader, make_reader
from mcap_protobuf.decoder import DecoderFactory


def read(path):
    out = {"channels": {}, "counts": {}, "reward_sum": 0.0, "tf_frames": 0, "metadata": []}
    with open(path, "rb") as f:
        try:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            ordered = summary is not None
        except Exception:
            ordered = False
        if not ordered:
            f.seek(0)
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        out["metadata"] = [m.name for m in reader.iter_metadata()] if ordered else []
        if not ordered:
            f.seek(0)
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        kwargs = {} if ordered else {"log_time_order": False}
        factory, decoders = DecoderFactory(), {}
        try:
            for schema, channel, message in reader.iter_messages(**kwargs):
                out["channels"][channel.topic] = [schema.name, channel.message_encoding]
                out["counts"][channel.topic] = out["counts"].get(channel.topic, 0) + 1
                if channel.message_encoding == "json":
                    json.loads(message.data)
                    continue
                if schema.id not in decoders:
                    decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                decoded = decoders[schema.id](message.data)
                if channel.topic == "/step":
                    out["reward_sum"] += decoded.reward
                    out["step_fields"] = sorted(f.name for f, _ in decoded.ListFields())
                elif channel.topic == "/tf":
                    out["tf_frames"] += len(decoded.transforms)
        except Exception as e:  # a truncated file ends in an unreadable chunk
            if ordered:
                raise
            out["error"] = type(e).__name__
    return out


print(json.dumps({p: read(p) for p in sys.argv[1:]}))
