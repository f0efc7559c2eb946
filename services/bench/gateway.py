"""`fleetsight bench gateway`: the gateway's WebSocket fan-out under load.

A Zenoh router and a publisher run here; the gateway runs as its own process (`fleetsight run
gateway`, the production path) on private loopback ports. The publisher sends one camera's
TrackSet of ``robots`` tracks at ``rate_hz``, stamped with capture_ns = the publish time;
``clients`` live WebSocket clients read every message and note when it arrived. Three phases of
``seconds`` each: the live clients alone, then with ``stalled`` more clients that connect and
never read (the gateway's latest-only queues must keep them from slowing the others or growing its
memory), then alone again once the stalled clients are gone; the "without stalled" figures pool
the first and the third, so that a load drifting during the run (a shared machine) moves both
sides of the comparison alike. Until
a stalled client's socket is full the gateway cannot tell it from a live one and writes to it
like to any other; the second phase starts ``stalled_settle_s`` after they connect, once their
sockets are full (gateway.ws_send_buffer_bytes bounds the gateway's side), and
``stalled_messages_sent_with_stalled`` says how many messages the gateway still wrote to them
during it.

Figures:

- ``live_delivered_fraction``: distinct messages each live client received / messages published
  while it listened, all three phases.
- ``added_latency_p99_ms``: what the gateway itself adds, p99 over both phases. The gateway
  stamps (time.time_ns) each sample when its Zenoh callback takes it and observes, once the
  write of that message to one client's socket has returned, the time since then in its
  histogram ``fleetsight_gateway_send_latency_seconds`` (decode, fan-out, the client's
  latest-only queue and rate limit, serialisation, the write). The bench reads the histogram from
  /metrics before and after each phase and takes the p99 of the difference, interpolated inside
  its bucket (0.5 ms buckets up to 10 ms) as Prometheus' histogram_quantile does. Every send
  counts, the stalled clients' few before their sockets fill included.
- ``added_latency_p99_ms_without_stalled`` / ``_with_stalled``: the same without (the first and
  third phases) and with the stalled clients.
- ``client_receipt_p99_ms`` (and ``client_receipt_p50_ms``): receipt at the bench's clients -
  publish (capture_ns = publish time), both phases: the publisher's Zenoh hop to the router and
  on to the gateway, the gateway, the loopback WebSocket and the clients' own scheduling (100
  client sockets in this process, on the same cores). ``live_p99_ms_without_stalled`` /
  ``live_p99_ms_with_stalled`` (and the p50s) are this figure without and with the stalled
  clients, ``live_p99_with_over_without`` their ratio (target <= 1.10),
  ``live_p99_ms_without_stalled_before`` / ``_after`` the first and third phases apart.
- ``rss_mb_start`` / ``rss_mb_end``: the gateway process's resident memory before the clients
  connect and at the end; ``gateway_cpu_per_s_*``: its CPU seconds per second of each phase;
  ``gateway_cpu_us_per_send_*``: its CPU per message written to a client (the figure a busy
  machine moves least), ``gateway_loop_cpu_us_per_send_*`` the same for its event loop's thread
  alone (the fan-out runs there: 100 sends of one message in a row make the last client late).
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import websockets
import yaml
from prometheus_client.parser import text_string_to_metric_families

from fleetsight.common.codec import encode_message, zenoh_encoding_of
from fleetsight.common.errors import FleetSightError
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
from fleetsight.proto import keys
from fleetsight.proto.messages import Track, TrackSet, Transform

_GRACE_S = 0.5
"""Time after a phase's last publication for its messages to arrive before counting."""
_STALL_SETTLE_S = 5.0
"""Time between the stalled clients connecting and the second phase: their sockets fill first
(about gateway.ws_send_buffer_bytes on the gateway's side plus the client kernel's receive
buffer; ~100 messages of 3 KB, 3-4 s at 30 Hz)."""


@dataclass
class _Client:
    received: dict[int, int] = field(default_factory=dict)
    """seq -> receipt time (ns)."""
    capture: dict[int, int] = field(default_factory=dict)


def bench_gateway(
    clients: int = 100,
    stalled: int = 10,
    rate_hz: float = 30.0,
    robots: int = 10,
    seconds: float = 10.0,
    json_path: Path | None = None,
    stalled_settle_s: float = _STALL_SETTLE_S,
) -> dict[str, Any]:
    """``stalled_settle_s``: how long the stalled clients connect before the second phase (their
    sockets fill meanwhile; shorter only in tests, where nothing is timed)."""
    router_port, gateway_port = _free_port(), _free_port()
    router = open_session(
        ZenohSettings(mode="router", listen=[f"tcp/127.0.0.1:{router_port}"], connect=[])
    )
    publisher_session = open_session(ZenohSettings(connect=[f"tcp/127.0.0.1:{router_port}"]))
    with tempfile.TemporaryDirectory() as directory:
        config = Path(directory) / "fleetsight.yaml"
        config.write_text(yaml.safe_dump(_config(router_port, gateway_port, clients + stalled)))
        gateway = subprocess.Popen(
            [sys.executable, "-m", "fleetsight.cli", "run", "gateway", "--config", str(config)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.STDOUT,
            env={k: v for k, v in os.environ.items() if not k.startswith("FLEETSIGHT_")},
        )
        try:
            _wait_for_gateway(gateway, gateway_port)
            rss_start = _rss_mb(gateway.pid)
            result = asyncio.run(
                _phases(
                    publisher_session,
                    gateway,
                    gateway_port,
                    clients,
                    stalled,
                    rate_hz,
                    robots,
                    seconds,
                    stalled_settle_s,
                )
            )
            result["rss_mb_start"] = rss_start
            result["rss_mb_end"] = _rss_mb(gateway.pid)
        finally:
            gateway.terminate()
            gateway.wait(timeout=30)
            publisher_session.close()
            router.close()
    result = {
        "clients": clients,
        "stalled": stalled,
        "rate_hz": rate_hz,
        "robots": robots,
        "seconds_per_phase": seconds,
        **result,
        "cpu_count": os.cpu_count(),
        "load_average_1m": round(os.getloadavg()[0], 2),
    }
    _report(result)
    if json_path is not None:
        json_path.write_text(json.dumps(result, indent=2) + "\n")
    return result


def _config(router_port: int, gateway_port: int, max_clients: int) -> dict[str, Any]:
    return {
        "zenoh": {"connect": [f"tcp/127.0.0.1:{router_port}"]},
        "gateway": {"port": gateway_port, "max_stream_clients": max_clients + 10},
        "cameras": [{"id": "cam0", "source": {"type": "synthetic"}}],
        "detector": {"model": {"type": "colour_blob"}},
        "pose": {"solver": {"type": "planar"}},
    }


async def _phases(
    session: Any,
    gateway: subprocess.Popen[bytes],
    port: int,
    clients: int,
    stalled: int,
    rate_hz: float,
    robots: int,
    seconds: float,
    stalled_settle_s: float,
) -> dict[str, Any]:
    url = f"ws://127.0.0.1:{port}/v1/stream/tracks"
    live = [_Client() for _ in range(clients)]
    readers = [asyncio.create_task(_read(url, c)) for c in live]
    await asyncio.sleep(1.0)  # every client connected before the first phase counts
    publisher = _Publisher(session, rate_hz, robots)
    publisher.start()
    metrics_url = f"http://127.0.0.1:{port}/metrics"
    try:
        before = await _Mark.now(gateway.pid, metrics_url)
        first = await _phase(publisher, seconds)
        first_end = await _Mark.now(gateway.pid, metrics_url)
        sockets = [
            await websockets.connect(url, max_queue=1, max_size=None) for _ in range(stalled)
        ]
        # Until the stalled clients' sockets are full, the gateway cannot tell them from live
        # ones (module docstring): the phase measures what comes after.
        await asyncio.sleep(stalled_settle_s if stalled else 0.0)
        second_start = await _Mark.now(gateway.pid, metrics_url)
        second = await _phase(publisher, seconds)
        second_end = await _Mark.now(gateway.pid, metrics_url)
        for socket in sockets:
            socket.transport.abort()
        await asyncio.sleep(_GRACE_S)  # the gateway forgets them before the third phase
        third_start = await _Mark.now(gateway.pid, metrics_url)
        third = await _phase(publisher, seconds)
        publisher.stop()
        third_end = await _Mark.now(gateway.pid, metrics_url, grace=True)
    finally:
        publisher.stop()
    for task in readers:
        task.cancel()
    phases = (first, second, third)
    without = _latencies(live, *first) + _latencies(live, *third)
    with_stalled = _latencies(live, *second)
    published = sum(last - start + 1 for start, last in phases)
    delivered = sum(_count(c, *phase) for c in live for phase in phases)
    delivered_second = sum(_count(c, *second) for c in live)
    sends_without = _plus(first_end.minus(before), third_end.minus(third_start))
    sends_with = second_end.minus(second_start)
    cpu_without = first_end.cpu_s - before.cpu_s + third_end.cpu_s - third_start.cpu_s
    loop_without = (
        first_end.loop_cpu_s - before.loop_cpu_s + (third_end.loop_cpu_s - third_start.loop_cpu_s)
    )
    cpu_with = second_end.cpu_s - second_start.cpu_s
    loop_with = second_end.loop_cpu_s - second_start.loop_cpu_s
    first_p99, third_p99 = _p99(_latencies(live, *first)), _p99(_latencies(live, *third))
    return {
        "messages_published": published,
        "live_delivered_fraction": round(delivered / (published * clients), 5),
        "added_latency_p99_ms": _bucket_quantile(_plus(sends_without, sends_with), 0.99),
        "added_latency_p50_ms": _bucket_quantile(_plus(sends_without, sends_with), 0.5),
        "added_latency_p99_ms_without_stalled": _bucket_quantile(sends_without, 0.99),
        "added_latency_p99_ms_with_stalled": _bucket_quantile(sends_with, 0.99),
        "gateway_sends_observed": int(_plus(sends_without, sends_with)[-1][1]),
        "stalled_settle_s": stalled_settle_s if stalled else 0.0,
        # Messages the gateway wrote during the second phase beyond what the live clients
        # received: to the stalled clients (and any a live client had not read at the end).
        "stalled_messages_sent_with_stalled": max(
            0, int(second_end.sent - second_start.sent) - delivered_second
        ),
        "client_receipt_p50_ms": round(statistics.median(without + with_stalled), 3),
        "client_receipt_p99_ms": _p99(without + with_stalled),
        # "without" pools the phases before and after the stalled clients: a load that drifts
        # during the run moves both sides of the comparison alike.
        "live_p50_ms_without_stalled": round(statistics.median(without), 3),
        "live_p99_ms_without_stalled": _p99(without),
        "live_p99_ms_without_stalled_before": first_p99,
        "live_p99_ms_without_stalled_after": third_p99,
        "live_p50_ms_with_stalled": round(statistics.median(with_stalled), 3),
        "live_p99_ms_with_stalled": _p99(with_stalled),
        "live_p99_with_over_without": round(_p99(with_stalled) / _p99(without), 3),
        # CPU seconds the gateway process used per second of each phase: a figure a busy
        # machine moves far less than the latencies.
        "gateway_cpu_per_s_without_stalled": round(cpu_without / (2 * seconds), 3),
        "gateway_cpu_per_s_with_stalled": round(cpu_with / seconds, 3),
        # Per send (every message written to a client socket): the whole process, and its event
        # loop's thread alone (the fan-out: what makes the last client of a message late).
        "gateway_cpu_us_per_send_without_stalled": _per_send_us(cpu_without, sends_without),
        "gateway_cpu_us_per_send_with_stalled": _per_send_us(cpu_with, sends_with),
        "gateway_loop_cpu_us_per_send_without_stalled": _per_send_us(loop_without, sends_without),
        "gateway_loop_cpu_us_per_send_with_stalled": _per_send_us(loop_with, sends_with),
    }


@dataclass(frozen=True)
class _Mark:
    """The gateway's counters at one instant: CPU, its event loop's CPU, /metrics' sends."""

    cpu_s: float
    loop_cpu_s: float
    buckets: Buckets
    sent: float

    @classmethod
    async def now(cls, pid: int, metrics_url: str, grace: bool = False) -> _Mark:
        """``grace``: after the last phase, the CPU now, the sends once its last messages are
        out."""
        cpu_s, loop_cpu_s = _cpu_s(pid), _cpu_s(pid, thread=pid)
        if grace:
            await asyncio.sleep(_GRACE_S)
        buckets, sent = await _scrape(metrics_url)
        return cls(cpu_s, loop_cpu_s, buckets, sent)

    def minus(self, earlier: _Mark) -> Buckets:
        return _minus(self.buckets, earlier.buckets)


def _per_send_us(cpu_s: float, sends: Buckets) -> float | None:
    count = sends[-1][1]
    return round(cpu_s / count * 1e6, 1) if count > 0 else None


async def _phase(publisher: _Publisher, seconds: float) -> tuple[int, int]:
    """The first and last seq published during the phase."""
    first = publisher.seq + 1
    await asyncio.sleep(seconds)
    return first, publisher.seq


# seq and capture_ns of a tracks message, read without decoding the whole of it: the bench's own
# CPU is taken from the gateway's on a shared machine.
_STAMPS = re.compile(
    r'"data":\{"schema":"[^"]*","camera_id":"[^"]*","seq":(\d+),"capture_ns":(\d+)'
)


async def _read(url: str, client: _Client) -> None:
    async with websockets.connect(url, max_size=None) as socket:
        async for text in socket:
            at = time.time_ns()
            found = _STAMPS.search(text if isinstance(text, str) else text.decode())
            if found is not None:
                seq = int(found.group(1))
                client.received[seq] = at
                client.capture[seq] = int(found.group(2))


def _latencies(clients: list[_Client], first: int, last: int) -> list[float]:
    return [
        (at - c.capture[seq]) / 1e6
        for c in clients
        for seq, at in c.received.items()
        if first <= seq <= last
    ]


Buckets = list[tuple[float, float]]
"""A cumulative histogram: (upper bound in seconds, count of observations <= it), ascending."""


async def _scrape(metrics_url: str) -> tuple[Buckets, float]:
    """The gateway's fleetsight_gateway_send_latency_seconds for the tracks stream and its
    fleetsight_ws_messages_sent_total, now."""
    async with httpx.AsyncClient() as http:
        text = (await http.get(metrics_url, timeout=10.0)).raise_for_status().text
    buckets: Buckets | None = None
    sent = 0.0
    for family in text_string_to_metric_families(text):
        tracks = [s for s in family.samples if s.labels.get("stream") == "tracks"]
        if family.name == "fleetsight_gateway_send_latency_seconds":
            buckets = sorted(
                (float(s.labels["le"]), s.value) for s in tracks if s.name.endswith("_bucket")
            )
        elif family.name == "fleetsight_ws_messages_sent":
            sent = sum(s.value for s in tracks if s.name.endswith("_total"))
    if buckets is None:
        raise FleetSightError(
            "the gateway's /metrics has no fleetsight_gateway_send_latency_seconds"
        )
    return buckets, sent


def _minus(later: Buckets, earlier: Buckets) -> Buckets:
    return [(le, a - b) for (le, a), (_, b) in zip(later, earlier, strict=True)]


def _plus(one: Buckets, other: Buckets) -> Buckets:
    return [(le, a + b) for (le, a), (_, b) in zip(one, other, strict=True)]


def _bucket_quantile(buckets: Buckets, q: float) -> float:
    """The q-quantile in ms, interpolated linearly inside its bucket (Prometheus'
    histogram_quantile); the last finite bound when it falls in the +Inf bucket."""
    total = buckets[-1][1]
    if total <= 0:
        raise FleetSightError("the gateway observed no sends: is it up?")
    rank = q * total
    lower_le, lower_count = 0.0, 0.0
    for le, count in buckets:
        if count >= rank:
            if le == float("inf"):
                return round(lower_le * 1e3, 3)
            inside = (rank - lower_count) / (count - lower_count) if count > lower_count else 1.0
            return round((lower_le + (le - lower_le) * inside) * 1e3, 3)
        lower_le, lower_count = le, count
    return round(lower_le * 1e3, 3)


def _count(client: _Client, first: int, last: int) -> int:
    return sum(1 for seq in client.received if first <= seq <= last)


def _p99(values: list[float]) -> float:
    if len(values) < 2:
        raise FleetSightError("the live clients received (almost) nothing: is the gateway up?")
    return round(statistics.quantiles(values, n=100)[-1], 3)


class _Publisher:
    """One camera's TrackSet of ``robots`` tracks at ``rate_hz``, on its own thread."""

    def __init__(self, session: Any, rate_hz: float, robots: int) -> None:
        self.seq = 0
        self._period = 1.0 / rate_hz
        self._robots = robots
        self._key = keys.data_key("cam0", "tracks")
        self._publisher = session.declare_publisher(self._key)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-publisher", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def _run(self) -> None:
        next_at = time.monotonic()
        encoding = zenoh_encoding_of(TrackSet)
        while not self._stop.is_set():
            seq = self.seq + 1
            message = _tracks(seq, self._robots)
            self._publisher.put(encode_message(message), encoding=encoding)
            self.seq = seq
            next_at += self._period
            self._stop.wait(max(0.0, next_at - time.monotonic()))


def _tracks(seq: int, robots: int) -> TrackSet:
    return TrackSet(
        camera_id="cam0",
        seq=seq,
        capture_ns=time.time_ns(),
        tracker="bench",
        frame_id="world",
        tracks=[
            Track(
                track_id=i,
                class_id=0,
                class_name="robot",
                state="confirmed",
                pose=Transform(
                    translation_m=[0.01 * seq, float(i), 0.0], rotation_xyzw=[0.0, 0.0, 0.0, 1.0]
                ),
                box_xyxy=[10.0 * i, 20.0, 10.0 * i + 30.0, 60.0],
                age=seq,
                hits=seq,
                time_since_update=0,
            )
            for i in range(robots)
        ],
    )


def _wait_for_gateway(process: subprocess.Popen[bytes], port: int) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise FleetSightError(f"the gateway exited with code {process.returncode}")
        try:
            httpx.get(f"http://127.0.0.1:{port}/v1/health", timeout=1.0)
            return
        except httpx.TransportError:
            time.sleep(0.2)
    raise FleetSightError("the gateway did not answer within 60 s")


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return round(int(line.split()[1]) / 1024, 1)
    raise FleetSightError(f"no VmRSS for process {pid}")


def _cpu_s(pid: int, thread: int | None = None) -> float:
    """User + system CPU seconds so far (clock ticks) of the process, or of one of its threads
    (the main thread's id is the process id: the gateway's event loop)."""
    path = f"/proc/{pid}/stat" if thread is None else f"/proc/{pid}/task/{thread}/stat"
    fields = Path(path).read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _free_port() -> int:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
        return port


def _report(result: dict[str, Any]) -> None:
    print(
        f"{result['clients']} live WebSocket clients at {result['rate_hz']:g} Hz, "
        f"{result['robots']} robots; then {result['stalled']} stalled clients beside them\n"
        f"  delivered to live clients: {100 * result['live_delivered_fraction']:.2f} % "
        f"(target >= 99 %)\n"
        f"  added by the gateway (Zenoh receipt -> socket write done) p99: "
        f"{result['added_latency_p99_ms']:.1f} ms (target <= 10 ms); without stalled "
        f"{result['added_latency_p99_ms_without_stalled']:.1f} ms, with "
        f"{result['added_latency_p99_ms_with_stalled']:.1f} ms\n"
        f"  at the clients (receipt - publish) p99: {result['client_receipt_p99_ms']:.1f} ms; "
        f"without stalled {result['live_p99_ms_without_stalled']:.1f} ms, with "
        f"{result['live_p99_ms_with_stalled']:.1f} ms, ratio "
        f"{result['live_p99_with_over_without']:.3f} (target: within 10 %)\n"
        f"  gateway RSS {result['rss_mb_start']:.0f} MB -> {result['rss_mb_end']:.0f} MB; CPU "
        f"{result['gateway_cpu_per_s_without_stalled']:.2f} s/s without stalled clients, "
        f"{result['gateway_cpu_per_s_with_stalled']:.2f} s/s with; per send "
        f"{result['gateway_cpu_us_per_send_without_stalled']} us (event loop "
        f"{result['gateway_loop_cpu_us_per_send_without_stalled']} us) without, "
        f"{result['gateway_cpu_us_per_send_with_stalled']} us (event loop "
        f"{result['gateway_loop_cpu_us_per_send_with_stalled']} us) with\n"
        f"  {result['cpu_count']} CPUs, load average {result['load_average_1m']} (a contended "
        "machine inflates every latency)"
    )
