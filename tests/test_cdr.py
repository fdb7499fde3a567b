"""Hand-written CDR packers against rclpy's own (de)serialisation (no DDS)."""

import pytest
from rclpy.serialization import deserialize_message

from brake_squeal.sim.cdr import pack_bool, pack_squeal_risk


@pytest.mark.parametrize("reason", ["", "mode coupling", "héllo µ"])
def test_squeal_risk(reason):
    from brake_squeal_msgs.msg import SquealRisk
    vals = (105.1, -0.0023, 7169.5, -0.01, -0.6, 2.5, 100.0)
    m = deserialize_message(pack_squeal_risk(12, 345, True, 2, vals, reason), SquealRisk)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (12, 345, "")
    assert m.squeal is True and m.level == SquealRisk.LEVEL_SQUEAL
    assert (m.max_real_part, m.min_damping_ratio, m.squeal_freq_hz, m.hopf_margin, m.speed_margin,
            m.sliding_speed, m.brake_force) == vals
    assert m.reason == reason
    assert pack_squeal_risk(1, 2, False, 0, vals, reason) == pack_squeal_risk(1, 2, False, 0, vals, reason)


def test_bool():
    from std_msgs.msg import Bool
    assert deserialize_message(pack_bool(True), Bool).data is True
    assert deserialize_message(pack_bool(False), Bool).data is False
