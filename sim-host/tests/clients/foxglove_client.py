"""A Foxglove WebSocket client, written apart from the server it tests (telemetry/src/live.rs).

    python foxglove_client.py URL SECONDS [TOPIC...]   connects (subprotocol
        foxglove.websocket.v1), subscribes to TOPICs by their advertised names (every channel
        when none is given), and for SECONDS (or until the server
        closes) decodes every message; prints one JSON object: the server's info, the advertised
        channels, and per topic the decoded messages.
    python foxglove_client.py --stall URL SECONDS    connects, subscribes to every channel, then
        never reads a byte for SECONDS (a viewer that hangs).
"""
import asyncio
import json
import socket
import struct
import sys
import time

import websockets

from exact import exact

PROTOCOL = "foxglove.websocket.v1"


async def hello(ws):
    """serverInfo and advertise, in either order; the advertised channels by topic."""
    info, channels = None, {}
    while info is None or not channels:
        m = json.loads(await ws.recv())
        if m["op"] == "serverInfo":
            info = m
        elif m["op"] == "advertise":
            channels.update({c["topic"]: c for c in m["channels"]})
    return info, channels


async def watch(url, seconds, topics):
    async with websockets.connect(url, subprotocols=[PROTOCOL], max_size=None) as ws:
        assert ws.subprotocol == PROTOCOL, ws.subprotocol
        info, channels = await hello(ws)
        topics = topics or list(channels)
        subs = {i: channels[t] for i, t in enumerate(topics)}
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": c["id"]} for i, c in subs.items()]}))
        got = {t: [] for t in topics}
        end = time.monotonic() + seconds
        try:
            while time.monotonic() < end:
                try:
                    m = await asyncio.wait_for(ws.recv(), timeout=max(0.01, end - time.monotonic()))
                except asyncio.TimeoutError:
                    break
                if isinstance(m, str):
                    continue
                op, sub, log_time = struct.unpack_from("<BIQ", m)
                assert op == 1, op
                got[subs[sub]["topic"]].append({"log_time": log_time, "data": exact(json.loads(m[13:]))})
        except websockets.ConnectionClosed:
            pass
        return {"info": info, "channels": list(channels.values()), "messages": got}


async def stall(url, seconds):
    host, port = url.removeprefix("ws://").rsplit(":", 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    # A small receive window, set before connecting: a hung viewer's kernel takes little.
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect((host, int(port)))
    async with websockets.connect(url, sock=sock, subprotocols=[PROTOCOL], max_size=None,
                                  max_queue=1) as ws:
        _, channels = await hello(ws)
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": c["id"]} for i, c in enumerate(channels.values())]}))
        # The transport stops reading once a message waits unread (max_queue=1): from here on
        # the server's bytes pile up in the kernel's buffers.
        ws.transport.pause_reading()
        await asyncio.sleep(seconds)
        return {"channels": len(channels)}


def main():
    args = sys.argv[1:]
    if args[0] == "--stall":
        out = asyncio.run(stall(args[1], float(args[2])))
    else:
        out = asyncio.run(watch(args[0], float(args[1]), args[2:]))
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
