"""The virtual clock: ordered wake-ups, jumps over idle time, holds while work is busy."""

from __future__ import annotations

import asyncio
import threading
import time

from robotapp.drivers.clock import VirtualClock


async def test_sleepers_wake_in_virtual_time_order_faster_than_real_time() -> None:
    clock = VirtualClock()
    advancer = asyncio.create_task(clock.run())
    woke: list[tuple[str, float]] = []

    async def sleeper(name: str, every: float, times: int) -> None:
        for _ in range(times):
            await clock.sleep(every)
            woke.append((name, clock.now()))

    started = time.monotonic()
    await asyncio.gather(sleeper("a", 1.0, 5), sleeper("b", 2.5, 2))
    advancer.cancel()
    assert time.monotonic() - started < 1.0  # 5 virtual seconds in far less real time
    assert woke == [
        ("a", 1.0),
        ("a", 2.0),
        ("b", 2.5),
        ("a", 3.0),
        ("a", 4.0),
        ("b", 5.0),  # both due at 5.0: b went to sleep first
        ("a", 5.0),
    ]


async def test_time_is_held_while_a_busy_check_is_true() -> None:
    clock = VirtualClock()
    done = threading.Event()
    clock.add_busy_check(lambda: not done.is_set())
    advancer = asyncio.create_task(clock.run())
    observed: list[float] = []

    def work() -> None:
        time.sleep(0.05)  # a worker thread computing; virtual time must not move meanwhile
        observed.append(clock.now())
        done.set()

    threading.Thread(target=work).start()
    await clock.sleep(10.0)
    advancer.cancel()
    assert observed == [0.0]
    assert clock.now() == 10.0


async def test_runs_are_identical() -> None:
    async def run() -> list[tuple[int, float]]:
        clock = VirtualClock()
        advancer = asyncio.create_task(clock.run())
        log: list[tuple[int, float]] = []

        async def task(i: int) -> None:
            for _ in range(4):
                await clock.sleep(0.1 * (i + 1))
                log.append((i, round(clock.now(), 9)))

        await asyncio.gather(*(task(i) for i in range(3)))
        advancer.cancel()
        return log

    assert await run() == await run()


async def test_a_horizon_holds_time_only_at_the_result_due() -> None:
    """Work due at virtual time 2.0 (a frame perceived with latency): sleepers before 2.0
    go on while it runs; time does not reach 2.0 until it is done."""
    clock = VirtualClock()
    done = threading.Event()
    clock.add_horizon(lambda: None if done.is_set() else 2.0)
    advancer = asyncio.create_task(clock.run())
    woke: list[float] = []

    async def ticker() -> None:
        for _ in range(4):
            await clock.sleep(0.75)
            woke.append(clock.now())

    task = asyncio.create_task(ticker())
    await asyncio.sleep(0.05)  # real time: the work is still running
    assert woke == [0.75, 1.5]  # before the horizon: not held
    done.set()
    await task
    advancer.cancel()
    assert woke == [0.75, 1.5, 2.25, 3.0]
