"""Reads an MCAP file with the `mcap` package from PyPI, apart from the project's writer
(telemetry/src/file.rs), and prints what the tests check as one JSON object: the channels with
their schemas and message counts, the chunks' compression, the metadata and attachments, and
every per-agent, run and HIL message's values. Floats are printed as Python's repr (the shortest
decimal that reads back to the same double), as strings, so the reader compares bits.

    python mcap_read.py FILE
"""
import json
import sys

from mcap.reader import make_reader

from exact import exact


def main(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        counts = summary.statistics.channel_message_counts
        channels = [{
            "topic": c.topic,
            "message_encoding": c.message_encoding,
            "schema": summary.schemas[c.schema_id].name,
            "schema_encoding": summary.schemas[c.schema_id].encoding,
            "count": counts.get(c.id, 0),
        } for c in summary.channels.values()]
        compression = sorted({c.compression for c in summary.chunk_indexes})
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = {a.name: a.media_type for a in reader.iter_attachments()}
        messages = {}
        kept = lambda t: t.startswith("/agent/") or t in ("/run", "/hil", "/log")
        for _schema, channel, message in reader.iter_messages(topics=None, log_time_order=True):
            if not kept(channel.topic):
                continue
            data = json.loads(message.data)
            data["log_time"] = message.log_time
            messages.setdefault(channel.topic, []).append(exact(data))
        # The scene's and the edges' messages are checked for their shape only: the first of
        # each channel.
        firsts = {}
        for _schema, channel, message in reader.iter_messages():
            if channel.topic.startswith(("/arms/", "/edge/")):
                firsts.setdefault(channel.topic, json.loads(message.data))
    json.dump({"channels": channels, "compression": compression, "metadata": metadata,
               "attachments": attachments, "messages": messages, "firsts": firsts}, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
