"""Tracker settings: shipped defaults, partial user files, overrides, and errors naming the culprit."""

from __future__ import annotations

import json

import pytest

from voodoo_cli.errors import ConfigError
from voodoo_cli.tracking import load_settings, settings_from_json
from voodoo_cli.validation import schema_errors


def test_defaults_validate_and_round_trip():
    s = load_settings()
    doc = s.to_json()
    assert schema_errors(doc, "tracker-config") == []
    assert settings_from_json(doc) == s
    # the paper's 6 (section 7) was its machine's trade-off; 20 converges further within the frame period
    # (docs/tracker.md "Stop rule")
    assert s.icp.max_steps == 20
    assert (s.features.face_weight, s.features.hand_weight) == (30.0, 20.0)  # paper section 7
    assert 0.4 < s.joints.ratio < 0.7  # paper 4.3


def test_partial_user_file_and_overrides(tmp_path):
    path = tmp_path / "mine.json"
    path.write_text(json.dumps({"icp": {"max_steps": 10}, "limb_boxes": {"overlap_policy": "adjacent"}}))
    s = load_settings(path, overrides={"downsampling.factor": 0.25, "joints": {"ratio": 0.6}})
    assert s.icp.max_steps == 10 and s.icp.epsilon_m == load_settings().icp.epsilon_m
    assert s.limb_boxes.overlap_policy == "adjacent"
    assert s.downsampling.factor == 0.25 and s.joints.ratio == 0.6
    assert s.replace({"icp.max_steps": 3}).icp.max_steps == 3


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"icp.max_steps": 0}, "/icp/max_steps"),
        ({"limb_boxes.overlap_policy": "nearest"}, "overlap_policy"),
        ({"joints.ratio_reading": "sideways"}, "ratio_reading"),
        ({"downsampling": {"min_points_per_limb": 500, "max_points_per_limb": 10}}, "exceeds"),
        ({"icp.max_stepz": 3}, "max_stepz"),
    ],
)
def test_bad_values_raise_config_error(override, message):
    with pytest.raises(ConfigError, match=message):
        load_settings(overrides=override)


def test_bad_files_name_the_file(tmp_path):
    with pytest.raises(ConfigError, match=r"none\.json: tracker settings file does not exist"):
        load_settings(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    with pytest.raises(ConfigError, match=r"bad\.json"):
        load_settings(bad)
