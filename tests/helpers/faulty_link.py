"""A TCP proxy that makes a link bad, for the tests (this kernel has no netem qdisc): each chunk of
bytes read is written to the other side ``delay_s`` after it arrived, in order, and a share of
them (``hold``) is held a second longer first, as a retransmitted segment is. One thread with its
own event loop; ``stop`` closes everything."""

from __future__ import annotations

import asyncio
import random
import threading
import time

HOLD_S = 1.0  # a held segment's extra time, as one retransmission's


class FaultyLink:
    def __init__(self, listen: tuple[str, int], upstream: tuple[str, int], delay_s: float = 0.2,
                 hold: float = 0.05, seed: int = 0) -> None:
        self.listen, self.upstream = listen, upstream
        self.delay_s, self.hold = delay_s, hold
        self.rng = random.Random(seed)
        self.chunks = self.held = 0
        self.loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="faulty-link", daemon=True)
        self._thread.start()
        if not self._ready.wait(10):
            raise RuntimeError("the faulty link did not start")

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        self.server = self.loop.run_until_complete(asyncio.start_server(self._client, *self.listen))
        self._ready.set()
        self.loop.run_forever()

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            up_reader, up_writer = await asyncio.open_connection(*self.upstream)
        except OSError:
            writer.close()
            return
        await asyncio.gather(self._pump(reader, up_writer), self._pump(up_reader, writer), return_exceptions=True)

    async def _pump(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        """Read as it comes; write each chunk at its due time, never before the one ahead of it."""
        queue: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue()

        async def deliver() -> None:
            while True:
                due, data = await queue.get()
                if not data:
                    break
                await asyncio.sleep(max(0.0, due - time.monotonic()))
                writer.write(data)
                await writer.drain()

        sender = asyncio.ensure_future(deliver())
        last_due = 0.0
        try:
            while data := await reader.read(65536):
                self.chunks += 1
                due = time.monotonic() + self.delay_s
                if self.rng.random() < self.hold:
                    self.held += 1
                    due += HOLD_S
                last_due = max(last_due, due)  # TCP keeps the order: what follows a held chunk waits
                queue.put_nowait((last_due, data))
        finally:
            queue.put_nowait((0.0, b""))
            await asyncio.gather(sender, return_exceptions=True)
            writer.close()

    def stop(self) -> None:
        def _close() -> None:
            self.server.close()
            self.loop.stop()

        self.loop.call_soon_threadsafe(_close)
        self._thread.join(5)
