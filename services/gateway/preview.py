"""Camera previews: the gateway takes a camera's frames (and detections, for their keypoints) off
Zenoh only while someone watches its /v1/cameras/{id}/preview.mjpg (and, from a sim camera, its
ground truth: the gateway may read it, perception may not), and keeps the newest of each;
preview_render.py draws the overlays and encodes the JPEG, at the edge, per watched frame.

Frames are large (a 640x480 bgr8 frame is 900 kB): without a watcher the gateway subscribes to
none, and the first watcher of a camera declares its subscribers, the last one undeclares them.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from fleetsight.common.codec import decode_message
from fleetsight.common.errors import MessageRejected
from fleetsight.proto import keys
from fleetsight.proto.messages import DetectionSet, FrameHeader, GroundTruthSet

Unsubscribe = Callable[[], None]
Subscribe = Callable[[str, "PreviewFrames"], Unsubscribe]
"""subscribe(camera_id, frames): start feeding ``frames`` for that camera; returns the undo."""


@dataclass(frozen=True)
class Frame:
    header: FrameHeader
    payload: bytes


class PreviewFrames:
    """Written by Zenoh callbacks, read by preview streams; one lock guards it."""

    def __init__(self, subscribe: Subscribe | None = None) -> None:
        self._subscribe = subscribe
        self._lock = threading.Lock()
        self._frames: dict[str, Frame] = {}
        self._detections: dict[str, DetectionSet] = {}
        self._truth: dict[str, GroundTruthSet] = {}
        self._watchers: Counter[str] = Counter()
        self._unsubscribe: dict[str, Unsubscribe] = {}
        self.rejected = 0
        """Frames or detections that did not decode (counted, never raised into Zenoh)."""

    @contextmanager
    def watching(self, camera_id: str) -> Iterator[None]:
        with self._lock:
            self._watchers[camera_id] += 1
            first = self._watchers[camera_id] == 1
        if first and self._subscribe is not None:
            self._unsubscribe[camera_id] = self._subscribe(camera_id, self)
        try:
            yield
        finally:
            with self._lock:
                self._watchers[camera_id] -= 1
                last = self._watchers[camera_id] == 0
                if last:
                    del self._watchers[camera_id]
                    self._frames.pop(camera_id, None)
                    self._detections.pop(camera_id, None)
                    self._truth.pop(camera_id, None)
            undo = self._unsubscribe.pop(camera_id, None) if last else None
            if undo is not None:
                undo()

    def watchers(self, camera_id: str) -> int:
        with self._lock:
            return self._watchers[camera_id]

    def put_frame(self, header: FrameHeader, payload: bytes) -> None:
        with self._lock:
            if header.camera_id in self._watchers:
                self._frames[header.camera_id] = Frame(header, payload)

    def put_detections(self, detections: DetectionSet) -> None:
        with self._lock:
            if detections.camera_id in self._watchers:
                self._detections[detections.camera_id] = detections

    def put_truth(self, truth: GroundTruthSet) -> None:
        with self._lock:
            if truth.camera_id in self._watchers:
                self._truth[truth.camera_id] = truth

    def latest(self, camera_id: str) -> tuple[Frame | None, DetectionSet | None]:
        with self._lock:
            return self._frames.get(camera_id), self._detections.get(camera_id)

    def truth(self, camera_id: str) -> GroundTruthSet | None:
        with self._lock:
            return self._truth.get(camera_id)


def zenoh_subscriber(session: Any) -> Subscribe:
    """Feeds PreviewFrames from a Zenoh session: the camera's frame and detections keys."""

    def subscribe(camera_id: str, frames: PreviewFrames) -> Unsubscribe:
        def on_frame(sample: Any) -> None:
            try:
                attachment = sample.attachment
                if attachment is None:
                    raise MessageRejected("frame without a FrameHeader", reason="no_header")
                header = decode_message(bytes(attachment.to_bytes()), FrameHeader)
                frames.put_frame(header, bytes(sample.payload.to_bytes()))
            except MessageRejected:
                frames.rejected += 1

        def on_detections(sample: Any) -> None:
            try:
                frames.put_detections(
                    decode_message(bytes(sample.payload.to_bytes()), DetectionSet)
                )
            except MessageRejected:
                frames.rejected += 1

        def on_truth(sample: Any) -> None:
            try:
                frames.put_truth(decode_message(bytes(sample.payload.to_bytes()), GroundTruthSet))
            except MessageRejected:
                frames.rejected += 1

        declared = [
            session.declare_subscriber(keys.data_key(camera_id, "frame"), on_frame),
            session.declare_subscriber(keys.data_key(camera_id, "detections"), on_detections),
            session.declare_subscriber(keys.data_key(camera_id, "groundtruth"), on_truth),
        ]

        def unsubscribe() -> None:
            for subscriber in declared:
                subscriber.undeclare()

        return unsubscribe

    return subscribe
