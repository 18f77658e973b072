"""The optional state fields (effort, temperature, fields + units, ack): codecs and validation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cinegen_app.robot.messages import (JointState, MessageError, decode_dynamic, decode_json, decode_ros2,
                                        encode_dynamic, encode_json, encode_ros2, validate)

NAMES = ["a", "b", "c"]


def full_state():
    return JointState(12.25, list(NAMES), np.array([0.1, -0.2, 0.3]), np.array([0.0, 1.0, -1.0]), 9,
                      effort=np.array([1.5, -2.0, 0.25]), temperature=np.array([30.0, 41.5, 25.0]),
                      fields={"current": np.array([0.5, 0.75, 1.0])}, units={"current": "A"}, ack=1234)


def base(**extra):
    obj = {"seq": 1, "stamp": 2.0, "name": NAMES, "position": [0, 0, 0], "velocity": [0, 0, 0]}
    obj.update(extra)
    return json.dumps(obj)


def test_json_round_trip_and_reordering_keep_every_series():
    st = decode_json(encode_json(full_state()))
    assert st.ack == 1234 and st.units == {"current": "A"}
    np.testing.assert_array_equal(st.effort, [1.5, -2.0, 0.25])
    np.testing.assert_array_equal(st.temperature, [30.0, 41.5, 25.0])
    np.testing.assert_array_equal(st.fields["current"], [0.5, 0.75, 1.0])
    v = validate(st, ["c", "a", "b"], [-1] * 3, [1] * 3, 0.0)
    np.testing.assert_array_equal(v.temperature, [25.0, 30.0, 41.5])
    np.testing.assert_array_equal(v.effort, [0.25, 1.5, -2.0])
    np.testing.assert_array_equal(v.fields["current"], [1.0, 0.5, 0.75])
    assert list(v.series()) == ["effort", "temperature", "current"] and v.ack == 1234


def test_missing_fields_are_simply_absent():
    st = decode_json(base())
    assert st.effort is None and st.temperature is None and st.fields == {} and st.ack is None
    assert st.series() == {}
    assert json.loads(encode_json(st)).keys() == {"seq", "stamp", "name", "position", "velocity"}


@pytest.mark.parametrize("extra, text", [
    ({"effort": [1, 2]}, "field 'effort' has 2 values for 3 names"),
    ({"temperature": [1, None, 3]}, "temperature[1] = None is not a finite number"),
    ({"temperature": "hot"}, "field 'temperature' must be a list of numbers"),
    ({"fields": [1, 2, 3]}, "field 'fields' must be an object"),
    ({"fields": {"current": [1, 2, "x"]}}, "current[2] = 'x' is not a finite number"),
    ({"fields": {"current": [1, 2, 3], "units": {"torque": "N"}}}, "fields.units names ['torque']"),
    ({"fields": {"current": [1, 2, 3], "units": {"current": 5}}}, "fields.units must be an object of strings"),
    ({"fields": {"temperature": [1, 2, 3]}}, "fields.temperature: reserved"),
    ({"ack": 1.5}, "field 'ack' must be an integer"),
    ({"ack": True}, "field 'ack' must be an integer"),
])
def test_malformed_optional_fields_are_rejected_with_the_reason(extra, text):
    with pytest.raises(MessageError) as exc:
        decode_json(base(**extra))
    assert text in str(exc.value)


def test_ros2_effort_and_dynamic_joint_state():
    from rosbags.typesys import Stores, get_typestore
    st = full_state()
    back = decode_ros2(encode_ros2(st))
    np.testing.assert_array_equal(back.effort, st.effort)
    assert back.temperature is None and back.ack is None
    # an independent reader sees the effort in the JointState
    msg = get_typestore(Stores.ROS2_HUMBLE).deserialize_cdr(encode_ros2(st), "sensor_msgs/msg/JointState")
    np.testing.assert_array_equal(msg.effort, st.effort)
    names, series, ack = decode_dynamic(encode_dynamic(st))
    assert names == NAMES and ack == 1234 and set(series) == {"temperature", "current"}
    np.testing.assert_array_equal(series["temperature"], st.temperature)
    no_effort = decode_ros2(encode_ros2(JointState(1.0, NAMES, np.zeros(3), np.zeros(3))))
    assert no_effort.effort is None
    with pytest.raises(MessageError, match="not a CDR control_msgs/msg/DynamicJointState"):
        decode_dynamic(b"\x00\x01garbage")
