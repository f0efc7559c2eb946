"""The constant-velocity Kalman filter: prediction, correction, Mahalanobis distances."""

import numpy as np
import pytest

from fleetsight.tracker.kalman import ConstantVelocityKalman, adapt_noise_scales, wrap_angles

STD = np.array([1.0, 1.0, 0.1, 1.0])


def started(kalman, measurement=(10.0, 20.0, 0.5, 100.0), velocity=(0.0, 0.0, 0.0, 0.0)):
    mean, covariance = kalman.initiate(np.array(measurement), STD, np.full(4, 5.0))
    mean[4:] = velocity
    return mean[None], covariance[None]


def test_prediction_moves_by_velocity_times_dt_and_grows_uncertainty():
    kalman = ConstantVelocityKalman()
    means, covariances = started(kalman, velocity=(3.0, -2.0, 0.0, 1.0))
    predicted, predicted_cov = kalman.predict_many(means, covariances, np.ones((1, 4)), 0.5)
    np.testing.assert_allclose(predicted[0, :4], [11.5, 19.0, 0.5, 100.5])
    assert np.all(np.diag(predicted_cov[0]) > np.diag(covariances[0]))


def test_process_noise_grows_with_the_interval():
    kalman = ConstantVelocityKalman()
    means, covariances = started(kalman)
    short = kalman.predict_many(means, covariances, np.ones((1, 4)), 0.1)[1][0, 0, 0]
    long = kalman.predict_many(means, covariances, np.ones((1, 4)), 1.0)[1][0, 0, 0]
    assert long > short


def test_prediction_matches_the_closed_form_whatever_intervals_came_before():
    """F P F^T + Q by hand for one component pair (q^2 [[dt^3/3, dt^2/2], [dt^2/2, dt]]), after
    predictions at other intervals (the motion matrices are cached per interval)."""
    kalman = ConstantVelocityKalman()
    means, covariances = started(kalman)
    acceleration_std = np.array([[2.0, 1.0, 0.5, 3.0]])
    for dt in (0.1, 1.0 / 30.0, 0.5, 0.1):
        predicted = kalman.predict_many(means, covariances, acceleration_std, dt)[1][0]
        transition = np.array([[1.0, dt], [0.0, 1.0]])
        block = covariances[0][np.ix_([0, 4], [0, 4])]
        expected = transition @ block @ transition.T + 4.0 * np.array(
            [[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]
        )
        np.testing.assert_allclose(predicted[np.ix_([0, 4], [0, 4])], expected, rtol=1e-12)


def test_update_pulls_the_mean_toward_the_measurement_and_shrinks_covariance():
    kalman = ConstantVelocityKalman()
    means, covariances = started(kalman)
    updated, updated_cov = kalman.update_many(
        means, covariances, np.array([[12.0, 20.0, 0.5, 100.0]]), STD[None]
    )
    # A new track: P = diag(STD^2, 5^2) with no position-velocity correlation, and R = STD^2, so
    # each measured component takes gain P / (P + R) = 1/2 and keeps variance P R / (P + R) =
    # STD^2 / 2; the rates, uncorrelated with the positions, stay at rest and as uncertain.
    np.testing.assert_allclose(updated[0], [11.0, 20.0, 0.5, 100.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(
        updated_cov[0], np.diag(np.concatenate([STD**2 / 2, np.full(4, 25.0)])), atol=1e-12
    )


def test_gating_distance_equals_the_explicit_mahalanobis_form():
    kalman = ConstantVelocityKalman()
    means, covariances = started(kalman)
    projected, innovation = kalman.project_many(means, covariances, STD[None])
    measurements = np.array([[11.0, 21.0, 0.6, 98.0], [10.0, 20.0, 0.5, 100.0]])
    distances = kalman.gating_distances(projected, innovation, measurements)
    residual = measurements[0] - projected[0]
    expected = residual @ np.linalg.inv(innovation[0]) @ residual
    assert distances[0, 0] == pytest.approx(expected)
    assert distances[0, 1] == pytest.approx(0.0)


def test_angular_residual_wraps_across_pi():
    kalman = ConstantVelocityKalman(angular=(2,))
    means, covariances = started(kalman, measurement=(0.0, 0.0, np.pi - 0.05, 0.0))
    projected, innovation = kalman.project_many(means, covariances, STD[None])
    across = kalman.gating_distances(
        projected, innovation, np.array([[0.0, 0.0, -np.pi + 0.05, 0.0]])
    )
    assert across[0, 0] < 1.0  # 0.1 rad apart, not 2 pi - 0.1


@pytest.mark.parametrize(
    "angle, wrapped",
    [(0.0, 0.0), (np.pi + 0.1, -np.pi + 0.1), (-np.pi - 0.1, np.pi - 0.1), (4 * np.pi, 0.0)],
)
def test_wrap_angles(angle, wrapped):
    assert wrap_angles(np.array(angle)) == pytest.approx(wrapped)


def test_empty_inputs_give_empty_distance_matrices():
    kalman = ConstantVelocityKalman()
    assert kalman.gating_distances(
        np.zeros((0, 4)), np.zeros((0, 4, 4)), np.zeros((3, 4))
    ).shape == (0, 3)


def test_bad_angular_index_is_refused():
    with pytest.raises(ValueError, match="angular"):
        ConstantVelocityKalman(angular=(4,))


def test_noise_scales_grow_after_surprising_residuals_and_shrink_back():
    scales = np.ones((1, 4))
    grown = []
    for _ in range(3):  # three measurements far outside the filter's expectation
        scales = adapt_noise_scales(scales, np.full((1, 4), 20.0), 0.3, 10.0, 1e4)
        grown.append(scales[0, 0])
    assert grown[0] > 1.0 and grown[1] > grown[0] and grown[2] > grown[1]
    for _ in range(60):  # then calm: residuals well inside the expectation
        scales = adapt_noise_scales(scales, np.full((1, 4), 0.1), 0.3, 10.0, 1e4)
    np.testing.assert_allclose(scales, 1.0)


def test_noise_scales_stay_put_where_the_filter_is_right_and_within_bounds():
    steady = adapt_noise_scales(np.full((1, 4), 3.0), np.ones((1, 4)), 0.3, 10.0, 1e4)
    np.testing.assert_allclose(steady, 3.0)
    capped = adapt_noise_scales(np.full((1, 4), 9e3), np.full((1, 4), 1e6), 0.3, 10.0, 1e4)
    np.testing.assert_allclose(capped, 1e4)


def test_the_planar_position_components_share_their_surprise():
    scales = adapt_noise_scales(np.ones((1, 4)), np.array([[9.0, 1.0, 1.0, 1.0]]), 0.5, 10.0, 1e4)
    np.testing.assert_allclose(scales[0], [3.0, 3.0, 1.0, 1.0])  # x, y: 1 + 0.5 * (5 - 1)


def manoeuvre_case(residual_x: float):
    kalman = ConstantVelocityKalman()
    means, covariances = started(kalman, velocity=(30.0, 0.0, 0.0, 0.0))
    means, covariances = kalman.predict_many(means, covariances, np.ones((1, 4)), 1 / 30)
    residuals = np.array([[residual_x, 0.1, 0.0, 0.0]])
    variances = np.diagonal(covariances[0])[None, :4] + STD[None] ** 2
    inflated = kalman.with_manoeuvre_noise(covariances, residuals, variances, 1 / 30, 0.01)
    return kalman, means, covariances, residuals, inflated


def test_a_jump_far_outside_the_filters_expectation_is_believed_at_once():
    """u = r^2 / S of 400: the manoeuvre's posterior is 1, the innovation variance becomes r^2 and
    the update takes the jump into the velocity; the calm components are untouched."""
    kalman, means, covariances, residuals, inflated = manoeuvre_case(-20.0 * np.sqrt(1.2))
    innovation = covariances[0, 0, 0] + STD[0] ** 2
    np.testing.assert_allclose(inflated[0, 0, 0] + STD[0] ** 2, residuals[0, 0] ** 2, rtol=1e-6)
    assert residuals[0, 0] ** 2 / innovation > 100
    np.testing.assert_allclose(inflated[0, 1:4, 1:4], covariances[0, 1:4, 1:4])
    measurement = means[:, :4] + residuals
    plain = kalman.update_many(means, covariances, measurement, STD[None])[0]
    believed = kalman.update_many(means, inflated, measurement, STD[None])[0]
    assert believed[0, 4] < plain[0, 4] - 100  # px/s: the velocity follows the jump at once
    assert abs(believed[0, 0] - measurement[0, 0]) < abs(plain[0, 0] - measurement[0, 0])


def test_an_expected_residual_leaves_the_covariance_all_but_untouched():
    kalman, means, covariances, residuals, inflated = manoeuvre_case(0.0)
    innovation = covariances[0, 0, 0] + STD[0] ** 2
    _, _, _, _, modest = manoeuvre_case(2.0 * np.sqrt(innovation))  # u = 4
    np.testing.assert_allclose(inflated, covariances)
    assert modest[0, 0, 0] - covariances[0, 0, 0] < 0.1 * innovation


def test_only_the_listed_components_can_manoeuvre():
    kalman, means, covariances, residuals, _ = manoeuvre_case(-50.0)
    variances = np.diagonal(covariances[0])[None, :4] + STD[None] ** 2
    kept = kalman.with_manoeuvre_noise(covariances, residuals, variances, 1 / 30, 0.01, (1, 2, 3))
    np.testing.assert_allclose(kept, covariances)
    eligible = np.array([[False, True, True, True]])
    kept = kalman.with_manoeuvre_noise(
        covariances, residuals, variances, 1 / 30, 0.01, (0, 1, 2, 3), eligible
    )
    np.testing.assert_allclose(kept, covariances)


def test_a_sustained_acceleration_adds_its_piecewise_constant_noise_growing_as_dt_to_the_fourth():
    """Q += s^2 [[dt^4/4, dt^3/2], [dt^3/2, dt^2]] on top of the white noise: negligible at
    30 fps, the larger part at 3 fps (issue 13: real walkers accelerate for longer than a frame)."""
    kalman = ConstantVelocityKalman()
    means, covariances = started(kalman)
    white = np.ones((1, 4))
    sustained = np.array([[2.0, 2.0, 0.0, 1.0]])
    for dt in (1.0 / 30.0, 1.0 / 3.0, 1.0 / 30.0):
        plain = kalman.predict_many(means, covariances, white, dt)[1][0]
        held = kalman.predict_many(means, covariances, white, dt, sustained)[1][0]
        added = (held - plain)[np.ix_([0, 4], [0, 4])]
        np.testing.assert_allclose(
            added, 4.0 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]]), atol=1e-12
        )
        np.testing.assert_allclose((held - plain)[2], 0.0, atol=1e-12)  # aspect: none given
    short_share = (1 / 30) ** 4 / 4 * 4.0 / ((1 / 30) ** 3 / 3)
    long_share = (1 / 3) ** 4 / 4 * 4.0 / ((1 / 3) ** 3 / 3)
    assert long_share == pytest.approx(10 * short_share)
