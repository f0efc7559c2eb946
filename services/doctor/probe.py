"""What `fleetsight doctor` gathers: can each router endpoint be reached, and what every service
instance says about itself on Zenoh (ServiceStatus, liveliness) during a short window."""

from __future__ import annotations

import socket
import statistics
import threading
import time
from dataclasses import dataclass, field

import zenoh

from fleetsight.common.codec import decode_message
from fleetsight.common.errors import FleetSightError
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
from fleetsight.proto import keys
from fleetsight.proto.messages import ServiceStatus


@dataclass(frozen=True)
class EndpointCheck:
    endpoint: str
    reachable: bool | None
    """None: not a TCP endpoint, so not probed (Zenoh still tries it)."""
    error: str | None = None


def check_endpoint(endpoint: str, timeout_s: float = 1.0) -> EndpointCheck:
    """A TCP connect to a ``tcp/host:port`` endpoint: reachable, or why not."""
    protocol, _, address = endpoint.partition("/")
    if protocol != "tcp":
        return EndpointCheck(endpoint, None, f"{protocol} endpoints are not probed")
    host, _, port = address.rpartition(":")
    host = host.strip("[]")
    if not host or not port.isdigit():
        return EndpointCheck(endpoint, False, "not host:port")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            return EndpointCheck(endpoint, True)
    except socket.gaierror as error:
        return EndpointCheck(endpoint, False, f"host name {host!r} not resolved ({error})")
    except ConnectionRefusedError:
        return EndpointCheck(endpoint, False, f"connection refused: nothing listens on {port}")
    except TimeoutError:
        return EndpointCheck(endpoint, False, f"no answer within {timeout_s:g} s (firewall?)")
    except OSError as error:
        return EndpointCheck(endpoint, False, str(error))


@dataclass
class Heard:
    """What one instance published during the window."""

    first: ServiceStatus
    last: ServiceStatus
    last_received_ns: int
    offsets_ms: list[float] = field(default_factory=list)
    """receive time (this host's clock) - status time (its host's clock), per status."""

    @property
    def clock_offset_ms(self) -> float:
        """The median offset: transport delay plus how far this host's clock is ahead of the
        instance's host (negative: behind)."""
        return statistics.median(self.offsets_ms)


@dataclass
class Observation:
    window_s: float
    heard: dict[tuple[str, str], Heard]
    alive: set[tuple[str, str]]
    undecodable: int = 0


class _Listener:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.heard: dict[tuple[str, str], Heard] = {}
        self.undecodable = 0

    def on_status(self, sample: zenoh.Sample) -> None:
        received_ns = time.time_ns()
        try:
            status = decode_message(sample.payload.to_bytes(), ServiceStatus)
        except FleetSightError:
            with self.lock:
                self.undecodable += 1
            return
        offset_ms = (received_ns - status.capture_ns) / 1e6
        with self.lock:
            key = (status.service, status.instance)
            heard = self.heard.get(key)
            if heard is None:
                heard = self.heard[key] = Heard(status, status, received_ns)
            heard.last, heard.last_received_ns = status, received_ns
            heard.offsets_ms.append(offset_ms)


def observe(endpoints: list[str], window_s: float) -> Observation:
    """Listen to every status and liveliness token for ``window_s`` seconds (TransportError if no
    session can be opened)."""
    session = open_session(ZenohSettings(connect=endpoints))
    listener = _Listener()
    try:
        subscriber = session.declare_subscriber(keys.ALL_STATUS, listener.on_status)
        time.sleep(window_s)
        alive = set()
        for reply in session.liveliness().get(keys.ALL_ALIVE, timeout=2.0):
            if reply.ok is not None:
                try:
                    alive.add(keys.parse_service_key(str(reply.ok.key_expr)))
                except ValueError:
                    continue
        subscriber.undeclare()
    finally:
        session.close()
    with listener.lock:
        return Observation(window_s, dict(listener.heard), alive, listener.undecodable)
