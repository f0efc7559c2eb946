"""The arena's robot models built from the registry: solid parts the contact test can separate."""

from __future__ import annotations

import pytest


@pytest.mark.parametrize("class_id", [0, 1, 2])
def test_every_part_pair_has_a_separating_plane(models, registry, class_id):
    model = models[registry.by_class_id(class_id).name]
    parts = len(model.part_faces)
    assert len(model.separating.first) == parts * (parts - 1) // 2
