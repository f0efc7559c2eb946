"""A stand-in for CoppeliaSim's ZMQ Remote API add-on, for tests: a REP socket speaking protocol
version 2 as coppeliasim_zmqremoteapi_client 2.0.4 sends it (read from that package's source):

* each request is one CBOR map ``{"func": str, "args": [...], "argsL": len(args), "uuid": str}``;
  a client's first request also carries ``"ver": 2, "lang": "python", "timeout": seconds``;
* the answer is ``{"ret": [values...]}`` (the client unpacks one value, or a tuple of several),
  or ``{"err": "message"}``, which the client raises as an Exception;
* ``zmqRemoteApi.require("sim")`` loads a module, ``zmqRemoteApi.info("sim")`` describes it as
  ``{name: {"func": {}} | {"const": value}}``, from which the client builds its ``sim`` object.

It holds a scene (object paths to handles and poses), records every call, and refuses what
CoppeliaSim refuses: an undecodable request, a missing field, a wrong protocol version, an argument
count that does not match argsL, an unknown function or object, a pose that is not 7 finite
numbers, a relativeTo handle that is no object. ``sim.setObjectPose(handle, pose, relativeTo)`` is
CoppeliaSim 4.6's argument order.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any

import cbor2
import zmq

HANDLE_WORLD = -1
SIM_FUNCTIONS = (
    "getObject",
    "setObjectPose",
    "getObjectPose",
    "setStepping",
    "step",
    "startSimulation",
    "stopSimulation",
    "getSimulationState",
)
SIM_CONSTANTS = {
    "handle_world": HANDLE_WORLD,
    "simulation_stopped": 0,
    "simulation_advancing_running": 17,
}


@dataclass
class Call:
    func: str
    args: list[Any]


@dataclass
class FakeCoppeliaSim:
    port: int
    objects: list[str]
    calls: list[Call] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)
    poses: dict[int, list[float]] = field(default_factory=dict)
    steps: int = 0
    stepping: bool = False
    running: bool = False

    def __post_init__(self) -> None:
        self.handles = {path: 10 + i for i, path in enumerate(self.objects)}
        self._clients: set[str] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.hung = threading.Event()
        """Set: requests are no longer read (CoppeliaSim frozen, or its add-on stopped)."""
        self._context = zmq.Context()
        self._socket = self._context.socket(zmq.REP)
        self._socket.bind(f"tcp://127.0.0.1:{self.port}")
        self._thread = threading.Thread(target=self._serve, daemon=True)

    def __enter__(self) -> FakeCoppeliaSim:
        self._thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self._socket.close(linger=0)
        self._context.term()

    def pose_of(self, path: str) -> list[float] | None:
        with self._lock:
            return self.poses.get(self.handles[path])

    def calls_to(self, func: str) -> list[Call]:
        with self._lock:
            return [c for c in self.calls if c.func == func]

    def _serve(self) -> None:
        poller = zmq.Poller()
        poller.register(self._socket, zmq.POLLIN)
        while not self._stop.is_set():
            if not poller.poll(50):
                continue
            if self.hung.is_set():
                # The request stays unread (checked after the poll, so one that arrived during
                # it is not served either).
                self._stop.wait(0.05)
                continue
            raw = self._socket.recv()
            with self._lock:
                reply = self._answer(raw)
            self._socket.send(cbor2.dumps(reply))

    def _answer(self, raw: bytes) -> dict[str, Any]:
        try:
            request = cbor2.loads(raw)
            ret = self._dispatch(request)
        except RemoteError as error:
            self.refused.append(str(error))
            return {"err": str(error)}
        except cbor2.CBORDecodeError as error:
            self.refused.append(f"undecodable request: {error}")
            return {"err": f"undecodable request: {error}"}
        return {"ret": ret}

    def _dispatch(self, request: Any) -> list[Any]:
        if not isinstance(request, dict):
            raise RemoteError("request is not a map")
        for key, kind in (("func", str), ("args", list), ("uuid", str), ("argsL", int)):
            if not isinstance(request.get(key), kind):
                raise RemoteError(f"request field {key!r} missing or not a {kind.__name__}")
        if request["uuid"] not in self._clients:
            if request.get("ver") != 2 or request.get("lang") != "python":
                raise RemoteError(f"unsupported protocol version {request.get('ver')!r}")
            self._clients.add(request["uuid"])
        func, args = request["func"], request["args"]
        if request["argsL"] != len(args):
            raise RemoteError(f"argsL {request['argsL']} but {len(args)} arguments")
        self.calls.append(Call(func, list(args)))
        if func == "zmqRemoteApi.require":
            if args != ["sim"]:
                raise RemoteError(f"module {args[:1]} not found")
            return []
        if func == "zmqRemoteApi.info":
            info: dict[str, Any] = {name: {"func": {}} for name in SIM_FUNCTIONS}
            info.update({name: {"const": value} for name, value in SIM_CONSTANTS.items()})
            return [info]
        if not func.startswith("sim.") or func[4:] not in SIM_FUNCTIONS:
            raise RemoteError(f"function {func!r} not found")
        return getattr(self, f"_sim_{func[4:]}")(args)

    def _handle(self, value: Any, function: str, position: int, world_ok: bool = False) -> int:
        if not isinstance(value, int) or isinstance(value, bool):
            raise RemoteError(f"{function}: argument #{position} is not a handle (got {value!r})")
        if value in self.handles.values() or (world_ok and value == HANDLE_WORLD):
            return value
        raise RemoteError(f"{function}: argument #{position}: object {value} does not exist")

    def _sim_getObject(self, args: list[Any]) -> list[Any]:
        if not args or not isinstance(args[0], str):
            raise RemoteError("sim.getObject: argument #1 is not a string")
        if args[0] not in self.handles:
            raise RemoteError(f"sim.getObject: object does not exist: {args[0]}")
        return [self.handles[args[0]]]

    def _sim_setObjectPose(self, args: list[Any]) -> list[Any]:
        if len(args) not in (2, 3):
            raise RemoteError(f"sim.setObjectPose: takes 2 or 3 arguments, got {len(args)}")
        handle = self._handle(args[0], "sim.setObjectPose", 1)
        pose = args[1]
        if not (
            isinstance(pose, list)
            and len(pose) == 7
            and all(isinstance(v, int | float) and math.isfinite(v) for v in pose)
        ):
            raise RemoteError("sim.setObjectPose: argument #2 is not a table of 7 numbers")
        if len(args) == 3:
            self._handle(args[2], "sim.setObjectPose", 3, world_ok=True)
        self.poses[handle] = [float(v) for v in pose]
        return []

    def _sim_getObjectPose(self, args: list[Any]) -> list[Any]:
        handle = self._handle(args[0] if args else None, "sim.getObjectPose", 1)
        return [self.poses.get(handle, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])]

    def _sim_setStepping(self, args: list[Any]) -> list[Any]:
        if len(args) != 1 or not isinstance(args[0], bool):
            raise RemoteError("sim.setStepping: argument #1 is not a boolean")
        previous, self.stepping = self.stepping, args[0]
        return [previous]

    def _sim_step(self, args: list[Any]) -> list[Any]:
        if not self.stepping:
            raise RemoteError("sim.step: not in stepping mode (call sim.setStepping(true) first)")
        self.steps += 1
        return []

    def _sim_startSimulation(self, args: list[Any]) -> list[Any]:
        self.running = True
        return [1]

    def _sim_stopSimulation(self, args: list[Any]) -> list[Any]:
        self.running = False
        return [1]

    def _sim_getSimulationState(self, args: list[Any]) -> list[Any]:
        return [SIM_CONSTANTS["simulation_advancing_running"] if self.running else 0]


class RemoteError(Exception):
    """What the add-on answers as {"err": ...}."""
