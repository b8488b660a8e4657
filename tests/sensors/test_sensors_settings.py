"""Sensor settings: shipped defaults, user files, overrides, schema errors as ConfigError."""

from __future__ import annotations

import json

import pytest

from voodoo_cli.errors import EXIT_BAD_CONFIG, ConfigError
from voodoo_cli.sensors import DEFAULT_WEIGHTS, default_settings_document, load_sensor_settings
from voodoo_cli.validation import schema_errors


def test_defaults_validate_and_follow_the_paper():
    doc = default_settings_document()
    assert schema_errors(doc, "sensor-config") == []
    s = load_sensor_settings()
    assert (s.weights.tof, s.weights.face, s.weights.hand) == (1.0, 30.0, 20.0)  # paper section 7
    assert s.weights.laser > s.weights.tof > s.weights.stereo  # paper section 6 and docs/sensors.md
    assert s.to_json() == doc


def test_default_weights_have_one_source():
    assert DEFAULT_WEIGHTS == default_settings_document()["weights"]


def test_to_json_round_trip(tmp_path):
    s = load_sensor_settings(overrides={"weights": {"laser": 3.5}, "skin.min_area_px": 50})
    path = tmp_path / "s.json"
    path.write_text(json.dumps(s.to_json()))
    assert load_sensor_settings(path) == s
    assert schema_errors(s.to_json(), "sensor-config") == []


def test_partial_user_file_json_and_toml(tmp_path):
    js = tmp_path / "sensors.json"
    js.write_text(json.dumps({"weights": {"laser": 4.0}, "depth": {"kind": "stereo"}}))
    s = load_sensor_settings(js)
    assert s.weights.laser == 4.0 and s.depth.kind == "stereo" and s.weights.face == 30.0
    toml = tmp_path / "sensors.toml"
    toml.write_text('[weights]\nface = 40.0\n[skin]\nycrcb_min = [0, 140, 80]\n')
    s = load_sensor_settings(toml, overrides={"weights.hand": 10})
    assert (s.weights.face, s.weights.hand, s.skin.ycrcb_min) == (40.0, 10.0, (0, 140, 80))


@pytest.mark.parametrize(("overrides", "message"), [
    ({"weights.face": -1}, r"at /weights/face: -1 is less than or equal to the minimum of 0"),
    ({"weights.sonar": 1.0}, r"at /weights: Additional properties are not allowed \('sonar' was unexpected\)"),
    ({"depth.kind": "lidar"}, r"at /depth/kind: 'lidar' is not one of \['auto', 'tof', 'stereo'\]"),
    ({"skin.ycrcb_min": [0, 300, 0]}, r"at /skin/ycrcb_min/1: 300 is greater than the maximum of 255"),
    ({"skin.ycrcb_min": [0, 180, 0]}, r"ycrcb_min Cr = 180 is above ycrcb_max Cr = 173"),
    ({"depth.range_weighting.min_factor": 5.0}, r"min_factor 5.0 is above max_factor 4.0"),
    ({"keypoints.enabled": "yes"}, r"at /keypoints/enabled: 'yes' is not of type 'boolean'"),
])
def test_bad_values_are_config_errors(overrides, message):
    with pytest.raises(ConfigError, match=message) as info:
        load_sensor_settings(overrides=overrides)
    assert "sensor settings overrides" in str(info.value)
    assert info.value.exit_code == EXIT_BAD_CONFIG


def test_bad_files_name_the_file(tmp_path):
    with pytest.raises(ConfigError, match=r"missing\.json: sensor settings file does not exist"):
        load_sensor_settings(tmp_path / "missing.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{ not json")
    with pytest.raises(ConfigError, match=r"broken\.json: is not valid JSON"):
        load_sensor_settings(broken)
    arr = tmp_path / "array.json"
    arr.write_text("[1, 2]")
    with pytest.raises(ConfigError, match=r"array\.json: sensor settings must be an object, got list"):
        load_sensor_settings(arr)
    bad = tmp_path / "bad.toml"
    bad.write_text("[weights]\nlaser = 0\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: does not match sensor-config\.schema\.json at /weights/laser"):
        load_sensor_settings(bad)
