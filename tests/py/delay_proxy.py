"""A userspace TCP proxy that delays every byte by a fixed time in each direction.

This machine kind has no `netem` qdisc, so tests/tests/remote.rs puts this between the remote
actors and the learner to give the link a real round trip. Each direction is a reader that
stamps every chunk with its arrival time and a writer that sends it DELAY later, in order, so
the proxy adds latency without limiting throughput.

    python3 delay_proxy.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_MS

It prints `listening` once bound, and on SIGTERM or SIGINT one JSON line with the bytes it
carried each way (`up`: towards the target, `down`: back) and the connections it accepted.
SIGUSR1 partitions the network for PARTITION_S seconds: nothing is forwarded either way, and
what arrives meanwhile is held and delivered after it, in order, as TCP delivers what it
retransmits once a partition heals.
"""

import asyncio
import json
import signal
import sys
import time

TOTALS = {"up": 0, "down": 0, "connections": 0, "partitions": 0}
PARTITION_S = 5.0
# Until when (time.monotonic()) nothing is forwarded.
PAUSED_UNTIL = [0.0]


async def pump(reader, writer, delay, key):
    queue = asyncio.Queue()

    async def send():
        while True:
            due, chunk = await queue.get()
            if chunk is None:
                break
            wait = due - time.monotonic()
            if wait > 0:
                await asyncio.sleep(wait)
            while time.monotonic() < PAUSED_UNTIL[0]:
                await asyncio.sleep(0.01)
            writer.write(chunk)
            await writer.drain()
        writer.close()

    sender = asyncio.ensure_future(send())
    try:
        while True:
            chunk = await reader.read(65536)
            if not chunk:
                break
            TOTALS[key] += len(chunk)
            queue.put_nowait((time.monotonic() + delay, chunk))
    except (ConnectionError, OSError):
        pass
    queue.put_nowait((0.0, None))
    try:
        await sender
    except (ConnectionError, OSError):
        pass


def split(addr):
    host, _, port = addr.rpartition(":")
    return host, int(port)


async def main():
    if len(sys.argv) != 4:
        sys.exit("usage: delay_proxy.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_MS")
    listen, target, delay = split(sys.argv[1]), split(sys.argv[2]), float(sys.argv[3]) / 1e3

    async def handle(client_r, client_w):
        TOTALS["connections"] += 1
        try:
            server_r, server_w = await asyncio.open_connection(*target)
        except OSError:
            client_w.close()
            return
        await asyncio.gather(
            pump(client_r, server_w, delay, "up"), pump(server_r, client_w, delay, "down")
        )

    server = await asyncio.start_server(handle, *listen)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)

    def partition():
        TOTALS["partitions"] += 1
        PAUSED_UNTIL[0] = time.monotonic() + PARTITION_S

    loop.add_signal_handler(signal.SIGUSR1, partition)
    print("listening", flush=True)
    await stop.wait()
    server.close()
    print(json.dumps(TOTALS), flush=True)


if __name__ == "__main__":
    asyncio.run(main())
