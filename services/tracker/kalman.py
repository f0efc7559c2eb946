"""Constant-velocity Kalman filter over a 4-vector measurement and its rates.

State x = (m1, m2, m3, m4, v1, v2, v3, v4): four measured quantities and their rates per second.
The measured quantities are (cx, cy, aspect, height) for image boxes and (x, y, yaw, z) for the
world ground plane; the filter does not care which, except that angular components (yaw) have
their residuals wrapped to (-pi, pi].

Time is continuous: prediction takes the elapsed seconds, and the process noise is white
acceleration integrated over that interval (Q = q^2 [[dt^3/3, dt^2/2], [dt^2/2, dt]] per
component). That keeps one set of noise figures valid at 30 fps and at 3 fps, which is what the
low-frame-rate benchmarks ask of the tracker.

The arrays are batched where the tracker needs speed: ``predict_many`` and ``gating_distances``
take every track at once.
"""

from __future__ import annotations

import numpy as np

MEASUREMENT_DIM = 4
STATE_DIM = 2 * MEASUREMENT_DIM


def adapt_noise_scales(
    scales: np.ndarray,
    surprise: np.ndarray,
    rate: float,
    max_surprise: float,
    max_scale: float,
) -> np.ndarray:
    """New process-noise scales (K, 4) from scales (K, 4) and normalised squared residuals
    surprise u = r^2 / S (K, 4), S the predicted innovation variance: each scale becomes
    m * (1 + rate * (min(u, max_surprise) - 1)), kept in [1, max_scale]. The planar position
    components 0 and 1 share their mean u (one motion, and half the noise of either estimate),
    taken before the cap."""
    u = surprise.copy()
    u[:, 0] = u[:, 1] = 0.5 * (surprise[:, 0] + surprise[:, 1])
    # np.minimum / np.maximum rather than np.clip: plain ufunc calls, cheaper at tracker sizes.
    step = 1.0 + rate * (np.minimum(u, max_surprise) - 1.0)
    adapted: np.ndarray = np.minimum(np.maximum(scales * step, 1.0), max_scale)
    return adapted


def wrap_angles(values: np.ndarray) -> np.ndarray:
    """Angles (any shape, radians) wrapped to [-pi, pi)."""
    return (values + np.pi) % (2.0 * np.pi) - np.pi


class ConstantVelocityKalman:
    """Linear Kalman filter with a constant-velocity motion model.

    ``angular`` lists measurement components (0..3) that are angles in radians.
    """

    def __init__(self, angular: tuple[int, ...] = ()) -> None:
        if any(not 0 <= index < MEASUREMENT_DIM for index in angular):
            raise ValueError(
                f"angular components must lie in 0..{MEASUREMENT_DIM - 1}, got {angular}"
            )
        self._angular = np.array(angular, dtype=int)
        # The interval the cached motion matrices below are for.
        self._motion_dt_s: float | None = None
        self._transition = np.eye(STATE_DIM)
        self._noise_templates = np.zeros((MEASUREMENT_DIM, STATE_DIM * STATE_DIM))
        self._sustained_templates = np.zeros((MEASUREMENT_DIM, STATE_DIM * STATE_DIM))

    def initiate(
        self, measurement: np.ndarray, measurement_std: np.ndarray, velocity_std: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Mean (8,) and covariance (8, 8) of a track born at ``measurement`` (4,), at rest."""
        mean = np.concatenate([measurement, np.zeros(MEASUREMENT_DIM)])
        covariance = np.diag(np.concatenate([measurement_std, velocity_std]) ** 2)
        return mean, covariance

    def predict_many(
        self,
        means: np.ndarray,
        covariances: np.ndarray,
        acceleration_std: np.ndarray,
        dt_s: float,
        sustained_std: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Every track moved forward by dt_s seconds.

        means (N, 8), covariances (N, 8, 8), acceleration_std (N, 4) of the white acceleration
        (units per s^1.5). sustained_std (N, 4), units per s^2: an acceleration held over the
        whole interval (piecewise constant), Q += s^2 [[dt^4/4, dt^3/2], [dt^3/2, dt^2]]: its
        position variance grows as dt^4 where the white noise's grows as dt^3, so it matters at
        long intervals (low frame rates) and hardly at 30 fps.
        """
        predicted_means = means.copy()
        predicted_means[:, :MEASUREMENT_DIM] += dt_s * means[:, MEASUREMENT_DIM:]
        if self._angular.size:
            predicted_means[:, self._angular] = wrap_angles(predicted_means[:, self._angular])
        transition, templates = self._motion_matrices(dt_s)
        variances = (acceleration_std**2) @ templates
        if sustained_std is not None:
            variances += (sustained_std**2) @ self._sustained_templates
        noise = variances.reshape(-1, STATE_DIM, STATE_DIM)
        return predicted_means, transition @ covariances @ transition.T + noise

    def project_many(
        self, means: np.ndarray, covariances: np.ndarray, measurement_std: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Predicted measurements (N, 4) and innovation covariances (N, 4, 4)."""
        projected = means[:, :MEASUREMENT_DIM]
        innovation = _plus_diagonal(
            covariances[:, :MEASUREMENT_DIM, :MEASUREMENT_DIM], measurement_std**2
        )
        return projected, innovation

    def update_many(
        self,
        means: np.ndarray,
        covariances: np.ndarray,
        measurements: np.ndarray,
        measurement_std: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """K tracks (K, 8), (K, 8, 8) each corrected by its measurement (K, 4) with std (K, 4)."""
        innovation = _plus_diagonal(
            covariances[:, :MEASUREMENT_DIM, :MEASUREMENT_DIM], measurement_std**2
        )
        cross = covariances[:, :, :MEASUREMENT_DIM]  # P H^T, (K, 8, 4)
        # K = P H^T S^-1. S = H P H^T + R is 4x4, symmetric and kept well conditioned by R, so the
        # batched inverse is as exact here as a solve, and cheaper at tracker sizes.
        gain = cross @ np.linalg.inv(innovation)
        residual = self.residuals(measurements, means[:, :MEASUREMENT_DIM])
        new_means = means + (gain @ residual[:, :, None])[:, :, 0]
        if self._angular.size:
            new_means[:, self._angular] = wrap_angles(new_means[:, self._angular])
        new_covariances = covariances - gain @ np.swapaxes(cross, 1, 2)  # K S K^T = K (P H^T)^T
        # Keep it symmetric: round-off accumulates over thousands of frames otherwise.
        return new_means, 0.5 * (new_covariances + np.swapaxes(new_covariances, 1, 2))

    def with_manoeuvre_noise(
        self,
        covariances: np.ndarray,
        residuals: np.ndarray,
        innovation_variances: np.ndarray,
        dt_s: float,
        prior: float | np.ndarray,
        components: tuple[int, ...] = (0, 1, 2, 3),
        eligible: np.ndarray | None = None,
    ) -> np.ndarray:
        """Predicted covariances (K, 8, 8) plus the white-acceleration noise of a manoeuvre in
        this step, weighted by how likely one is given the residuals (K, 4) and their predicted
        variances S (K, 4) (the innovation covariance's diagonal): per component, the
        acceleration that explains the residual, q^2 dt^3 / 3 = r^2 - S (its maximum-likelihood
        value), is added with weight p, the posterior of
        "manoeuvre" (residual ~ N(0, r^2)) against "constant velocity" (N(0, S)) under the prior
        probability ``prior`` of a manoeuvre per step. A residual the filter expected leaves the
        covariance all but untouched (u = r^2 / S = 4: p = 0.02 at prior 0.01); a jump far
        outside it (u = 25: p = 1) is believed, and the update takes it into the velocity at once.
        prior: one for all, or one per track (K,). Only the listed measurement components can
        manoeuvre, and where eligible (K, 4) is given only the components it marks.
        """
        innovation = innovation_variances
        u = residuals**2 / innovation
        surprising = u > 1.0
        surprising[:, [i for i in range(MEASUREMENT_DIM) if i not in components]] = False
        if eligible is not None:
            surprising &= eligible
        if not surprising.any():
            return covariances
        safe = np.where(surprising, u, 1.0)
        # log of N(r; 0, r^2) / N(r; 0, S) = (u - 1) / 2 - log(u) / 2; clipped before exp.
        log_ratio = np.minimum(0.5 * (safe - 1.0) - 0.5 * np.log(safe), 50.0)
        prior_odds = np.reshape(np.asarray(prior) / (1.0 - np.asarray(prior)), (-1, 1))
        odds = prior_odds * np.exp(log_ratio)
        weight = np.where(surprising, odds / (1.0 + odds), 0.0)
        excess = weight * (residuals**2 - innovation)
        _, templates = self._motion_matrices(dt_s)
        noise = ((3.0 * np.maximum(excess, 0.0) / dt_s**3) @ templates).reshape(
            -1, STATE_DIM, STATE_DIM
        )
        return covariances + noise

    def gating_distances(
        self, projected: np.ndarray, innovation: np.ndarray, measurements: np.ndarray
    ) -> np.ndarray:
        """Squared Mahalanobis distances (N, M) of measurements (M, 4) to N predicted measurements.

        projected (N, 4) and innovation (N, 4, 4) come from ``project_many``.
        """
        if projected.shape[0] == 0 or measurements.shape[0] == 0:
            return np.zeros((projected.shape[0], measurements.shape[0]))
        # Laid out (N, 4, M) so one batched (4, 4) @ (4, M) product per track whitens all M
        # residuals.
        residuals = measurements.T[None, :, :] - projected[:, :, None]
        if self._angular.size:
            residuals[:, self._angular, :] = wrap_angles(residuals[:, self._angular, :])
        # One 4x4 inverse per track serves all M detections; S is well conditioned by R.
        distances: np.ndarray = np.sum((np.linalg.inv(innovation) @ residuals) * residuals, axis=1)
        return distances

    def residuals(self, measurements: np.ndarray, predicted: np.ndarray) -> np.ndarray:
        """measurement - predicted, broadcast, with angular components wrapped."""
        difference: np.ndarray = measurements - predicted
        if self._angular.size:
            difference[..., self._angular] = wrap_angles(difference[..., self._angular])
        return difference

    def _motion_matrices(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The transition F (8, 8) and the process-noise templates (4, 64) for an interval of dt_s,
        rebuilt only when the interval changes (a stream's frames mostly come at one rate).

        Q is linear in the per-component acceleration variances: one (8, 8) template per
        component, weighted by each track's variances in one matrix product (cheaper than filling
        N matrices)."""
        if dt_s != self._motion_dt_s:
            index = np.arange(MEASUREMENT_DIM)
            transition = np.eye(STATE_DIM)
            transition[index, index + MEASUREMENT_DIM] = dt_s
            templates = np.zeros((MEASUREMENT_DIM, STATE_DIM, STATE_DIM))
            templates[index, index, index] = dt_s**3 / 3.0
            templates[index, index, index + MEASUREMENT_DIM] = dt_s**2 / 2.0
            templates[index, index + MEASUREMENT_DIM, index] = dt_s**2 / 2.0
            templates[index, index + MEASUREMENT_DIM, index + MEASUREMENT_DIM] = dt_s
            sustained = np.zeros((MEASUREMENT_DIM, STATE_DIM, STATE_DIM))
            sustained[index, index, index] = dt_s**4 / 4.0
            sustained[index, index, index + MEASUREMENT_DIM] = dt_s**3 / 2.0
            sustained[index, index + MEASUREMENT_DIM, index] = dt_s**3 / 2.0
            sustained[index, index + MEASUREMENT_DIM, index + MEASUREMENT_DIM] = dt_s**2
            self._transition, self._noise_templates = (
                transition,
                templates.reshape(MEASUREMENT_DIM, -1),
            )
            self._sustained_templates = sustained.reshape(MEASUREMENT_DIM, -1)
            self._motion_dt_s = dt_s
        return self._transition, self._noise_templates


_IDENTITY = np.eye(MEASUREMENT_DIM)


def _plus_diagonal(matrices: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(N, 4, 4) matrices + diag(values (N, 4)), as a new array (broadcast against the identity:
    two ufunc calls, cheaper than a copy and a fancy-indexed add)."""
    return matrices + values[:, :, None] * _IDENTITY
