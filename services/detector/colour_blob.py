"""The simple detector: robots are saturated orange blobs with a bright front marker.

This is the foundation's stand-in for the keypoint network. It reads pixels only: an HSV colour
threshold finds each robot's top plate, a minimum-area rectangle gives its corners, and the white
marker inside the plate says which end is the front. Robots that touch merge into one blob; the
network replaces this.
"""

from __future__ import annotations

import cv2
import numpy as np

from fleetsight.proto.messages import Detection

from .settings import ColourBlobSettings


class ColourBlobDetector:
    """detect(image) -> detections with 5 keypoints: marker, then the plate's corners
    front-left, front-right, rear-right, rear-left (the SimpleRobotModel's order)."""

    def __init__(self, settings: ColourBlobSettings) -> None:
        self.settings = settings
        self._kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))

    def detect(self, image: np.ndarray) -> list[Detection]:
        """image: (H, W, 3) uint8 BGR."""
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        plates = self._plate_mask(hsv)
        markers = self._marker_mask(hsv)
        contours, _ = cv2.findContours(plates, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        detections = []
        for contour in contours:
            detection = self._detection(contour, markers)
            if detection is not None and detection.score >= self.settings.score_threshold:
                detections.append(detection)
        return detections

    def _plate_mask(self, hsv: np.ndarray) -> np.ndarray:
        low, high = self.settings.hue_range
        mask = cv2.inRange(
            hsv, (low, self.settings.min_saturation, self.settings.min_value), (high, 255, 255)
        )
        # Close the hole the marker leaves, then open away speckle.
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._kernel, iterations=2)
        return cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._kernel)

    def _marker_mask(self, hsv: np.ndarray) -> np.ndarray:
        return cv2.inRange(
            hsv,
            (0, 0, self.settings.marker_min_value),
            (179, self.settings.marker_max_saturation, 255),
        )

    def _detection(self, contour: np.ndarray, markers: np.ndarray) -> Detection | None:
        area = cv2.contourArea(contour)
        if area < self.settings.min_area_px:
            return None
        corners = _plate_corners(contour)
        marker = self._marker_centre(contour, markers)
        fill = min(area / max(cv2.contourArea(corners), 1.0), 1.0)
        if marker is None:
            return None
        ordered = _order_corners(corners, corners.mean(axis=0), marker)
        x1, y1 = corners.min(axis=0)
        x2, y2 = corners.max(axis=0)
        keypoints = [[float(marker[0]), float(marker[1]), 1.0]]
        keypoints += [[float(x), float(y), fill] for x, y in ordered]
        return Detection(
            class_id=self.settings.class_id,
            class_name=self.settings.class_name,
            score=float(fill),
            box_xyxy=[float(x1), float(y1), float(x2), float(y2)],
            keypoints=keypoints,
        )

    def _marker_centre(self, contour: np.ndarray, markers: np.ndarray) -> np.ndarray | None:
        """Centroid (2,) of marker pixels inside the contour, pixels; None if there are none."""
        x, y, w, h = cv2.boundingRect(contour)
        inside = np.zeros((h, w), np.uint8)
        cv2.drawContours(inside, [contour - np.array([x, y])], -1, 255, cv2.FILLED)
        window = cv2.bitwise_and(markers[y : y + h, x : x + w], inside)
        moments = cv2.moments(window, binaryImage=True)
        if moments["m00"] < 4:
            return None
        return np.array([x + moments["m10"] / moments["m00"], y + moments["m01"] / moments["m00"]])


def _plate_corners(contour: np.ndarray) -> np.ndarray:
    """(4, 2) float32 corners of the plate's outline.

    Perspective makes a tilted camera see the plate as a general quadrilateral, so the outline's
    4-vertex polygon is preferred; the minimum-area rectangle is the fallback.
    """
    hull = cv2.convexHull(contour)
    polygon = cv2.approxPolyDP(hull, 0.04 * cv2.arcLength(hull, True), True)
    if len(polygon) == 4:
        return polygon.reshape(4, 2).astype(np.float32)
    return cv2.boxPoints(cv2.minAreaRect(contour))


def _order_corners(corners: np.ndarray, centre: np.ndarray, marker: np.ndarray) -> np.ndarray:
    """(4, 2) corners as front-left, front-right, rear-right, rear-left.

    Forward points from the centre to the marker. Seen from above through a camera looking down,
    the robot's left lies at (forward_v, -forward_u) in image coordinates (v grows downwards).
    """
    forward = marker - centre
    forward /= max(np.linalg.norm(forward), 1e-9)
    left = np.array([forward[1], -forward[0]])
    offsets = corners - centre
    along, across = offsets @ forward, offsets @ left
    front = along > np.median(along)
    order = [
        np.flatnonzero(front & (across == across[front].max()))[0],
        np.flatnonzero(front & (across == across[front].min()))[0],
        np.flatnonzero(~front & (across == across[~front].min()))[0],
        np.flatnonzero(~front & (across == across[~front].max()))[0],
    ]
    return corners[order]
