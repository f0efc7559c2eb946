"""Frame by frame on an arena sequence: PnP-FT with the ground-plane prior tracks a formation."""

from __future__ import annotations

import numpy as np

from fleetsight.pose.evaluation.scenarios import Scenario, run_sequence
from fleetsight.pose.evaluation.sources import Corruption, TrueKeypointSource
from fleetsight.pose.pnp_ft import PnPFT
from fleetsight.pose.settings import PnPFTSettings

TRAINING_SEED = 7


def test_formation_at_1_5_m_frame_by_frame():
    settings = PnPFTSettings.model_validate({"ground_plane": {"enabled": True}})
    records = list(
        run_sequence(
            Scenario("formation", 1.5, 5),
            TRAINING_SEED,
            TrueKeypointSource(1.0, seed=1),
            PnPFT(settings),
            frames=30,
            stride=5,
        )
    )
    posed = np.array([r.errors for r in records if r.errors is not None])
    assert len(records) >= 20 and len(posed) >= 0.8 * len(records)
    assert posed[:, :3].mean() < 0.005 and posed[:, 3:].mean() < 1.0
    assert {r.frame_index for r in records} == {0, 5, 10, 15, 20, 25}


def test_detector_like_failures_give_reasons_never_garbage():
    source = TrueKeypointSource(
        1.0, Corruption(outlier_probability=0.15, occluded_offset_px=(3.0, 15.0)), seed=2
    )
    records = list(
        run_sequence(
            Scenario("formation", 2.5, 5), TRAINING_SEED, source, PnPFT(), frames=20, stride=5
        )
    )
    for record in records:
        assert (record.errors is None) != (record.reason is None)
    posed = np.array([r.errors for r in records if r.errors is not None])
    assert np.median(posed[:, :3]) < 0.02
