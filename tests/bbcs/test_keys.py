import pytest

from bbcs import keys
from bbcs.errors import InvalidKeyError


def test_builders_format_every_row_of_the_key_space():
    assert keys.telemetry("demo", "karma") == "comets/demo/uav/karma/telemetry"
    assert keys.state("demo", "karma") == "comets/demo/uav/karma/state"
    assert keys.camera_info("demo", "marvin", "ir") == "comets/demo/uav/marvin/camera/ir/info"
    assert keys.frame("demo", "marvin", "ir") == "comets/demo/uav/marvin/camera/ir/frame"
    assert keys.command("demo", "marvin", "gimbal") == "comets/demo/uav/marvin/cmd/gimbal"
    assert keys.motion("g520", "marvin", "visual") == "comets/g520/aiip/marvin/visual/motion"
    assert keys.stabilised("g520", "marvin", "visual") == "comets/g520/aiip/marvin/visual/stabilised"
    assert keys.tracks("g520", "karma", "visual") == "comets/g520/aiip/karma/visual/tracks"
    assert keys.georef("g520", "karma", "visual") == "comets/g520/aiip/karma/visual/georef"
    assert keys.fire("g520", "karma", "ir") == "comets/g520/aiip/karma/ir/fire"
    assert keys.geolocate("g520", "karma", "ir") == "comets/g520/aiip/karma/ir/geolocate"
    assert keys.alarm("demo", "a-17") == "comets/demo/dacle/alarm/a-17"
    assert keys.front("demo") == "comets/demo/ems/front"
    assert keys.terrain_map("demo") == "comets/demo/tms/map"
    assert keys.plan("demo") == "comets/demo/mission/plan"
    assert keys.status("demo") == "comets/demo/mission/status"
    assert keys.truth("demo", "uav", "karma", "pose") == "comets/demo/truth/uav/karma/pose"
    assert keys.errors("demo", "store") == "comets/demo/errors/store"
    assert keys.alive("demo", "agent", "karma") == "comets/demo/alive/agent/karma"


@pytest.mark.parametrize("key, kind, parts", [
    ("comets/demo/uav/karma/telemetry", keys.KeyKind.TELEMETRY, {"uav": "karma"}),
    ("comets/demo/uav/m_2/camera/ir/frame", keys.KeyKind.FRAME, {"uav": "m_2", "camera": "ir"}),
    ("comets/demo/uav/m/cmd/look_at", keys.KeyKind.COMMAND, {"uav": "m", "verb": "look_at"}),
    ("comets/x/aiip/m/visual/motion", keys.KeyKind.MOTION, {"uav": "m", "camera": "visual"}),
    ("comets/x/dacle/alarm/7", keys.KeyKind.ALARM, {"alarm": "7"}),
    ("comets/x/ems/front", keys.KeyKind.FRONT, {}),
    ("comets/x/errors/store-2", keys.KeyKind.ERRORS, {"component": "store-2"}),
])
def test_parse_recovers_kind_and_segments(key, kind, parts):
    parsed = keys.parse(key)
    assert parsed.kind is kind
    assert parsed.parts == parts
    assert str(parsed) == key


def test_parse_truth_keeps_its_tail():
    parsed = keys.parse("comets/demo/truth/front/line")
    assert parsed.kind is keys.KeyKind.TRUTH and parsed.tail == ("front", "line")
    assert parsed.schema is None


def test_parse_gives_the_schema_expected_under_the_key():
    assert keys.parse("comets/demo/uav/karma/telemetry").schema == "Telemetry"
    assert keys.parse("comets/demo/aiip/k/v/stabilised").schema == "StabilisedFrame"


def test_an_upper_case_segment_is_pointed_at():
    with pytest.raises(InvalidKeyError) as info:
        keys.parse("comets/demo/uav/Karma/telemetry")
    err = info.value
    assert err.start == len("comets/demo/uav/")
    assert "'K'" in err.reason
    line_key, line_caret = str(err).splitlines()[1:3]
    assert line_caret.index("^") == line_key.index("Karma")


def test_unknown_tail_is_pointed_at():
    with pytest.raises(InvalidKeyError) as info:
        keys.parse("comets/demo/uav/karma/temperature")
    assert info.value.start == len("comets/demo/uav/karma/")
    assert "temperature" in info.value.reason


@pytest.mark.parametrize("bad", [
    "", "comets", "comets/demo", "other/demo/ems/front", "comets/demo/ems/front/extra",
    "comets/demo//ems", "comets/demo/uav/a b/telemetry", "comets/demo/uav/*/telemetry", "comets/demo/truth",
])
def test_invalid_keys_are_refused(bad):
    with pytest.raises(InvalidKeyError):
        keys.parse(bad)


def test_builders_refuse_bad_segments_and_accept_wildcards():
    with pytest.raises(InvalidKeyError, match="uav"):
        keys.telemetry("demo", "Karma")
    with pytest.raises(InvalidKeyError, match="mission"):
        keys.front("")
    assert keys.frame("demo", "*", "*") == "comets/demo/uav/*/camera/*/frame"
    assert not keys.is_concrete(keys.frame("demo", "*", "ir"))
    assert keys.is_concrete(keys.front("demo"))


def test_selectors_are_checked_but_may_hold_wildcards_and_parameters():
    assert keys.validate_selector("comets/demo/**?_time=[now(-1m)..]")
    with pytest.raises(InvalidKeyError):
        keys.validate_selector("comets/Demo/**")
    with pytest.raises(InvalidKeyError):
        keys.validate_selector("elsewhere/**")
