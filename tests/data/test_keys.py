"""The library's feature keys are LeRobot's."""

from __future__ import annotations

from graftbench.data import keys


def test_keys_are_lerobots_constants():
    from lerobot.utils import constants

    assert keys.OBS_STATE == constants.OBS_STATE
    assert keys.OBS_IMAGES == constants.OBS_IMAGES
    assert keys.ACTION == constants.ACTION
    assert keys.LIBERO_CAMERAS == ("observation.images.image", "observation.images.wrist_image")


def test_synthetic_suites_use_them():
    from graftbench.data import synthetic

    feats = synthetic.features(32)
    assert set(feats) == {*keys.LIBERO_CAMERAS, keys.OBS_STATE, keys.ACTION}
