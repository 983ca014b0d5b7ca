"""`/parameter_events` (rcl_interfaces/msg/ParameterEvent), as rclpy's own parameter tools read it: every accepted
parameter change of our nodes is published there (ros2-client's node does it on every accepted set, vendored in
src/vendor/ros2-client), a refused one is not. Against `continuum launch shoulder`, from a plain rclpy node:

- a valid set of `kp` on /shoulder_controller gives one event from node `/shoulder_controller` whose
  `changed_parameters` hold kp with the new value (and no new or deleted parameters);
- an invalid set (kp = -5, out of range) is refused and published nothing: the next event after it is the valid
  sentinel set that follows it.
"""

from rcl_interfaces.msg import ParameterEvent
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from harness import DISCOVERY_TIMEOUT, ParamClient, wait_until

NODE = "/shoulder_controller"
# rclpy's parameter-events QoS (reliable, volatile, keep last 1000)
EVENTS_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                        history=HistoryPolicy.KEEP_LAST)


def _changes(sample):
    """(node, {name: double value}) of the changed parameters of an event."""
    ev = sample.msg
    return ev.node, {p.name: p.value.double_value for p in ev.changed_parameters}


def _ours(events, after):
    return [s for s in events.samples(after=after) if s.msg.node == NODE]


def test_accepted_parameter_changes_are_published_refused_ones_are_not(node, tmp_path, probe):
    from conftest import launch_system

    sut = launch_system(node, tmp_path, "shoulder")
    try:
        events = probe(ParameterEvent, "/parameter_events", qos=EVENTS_QOS)
        pc = ParamClient(node, NODE)
        pc.wait_ready()
        # the events writer is matched once one of our sets shows up (a condition, not a sleep): alternate kp
        # between two valid values until an event arrives
        start = events.seq
        tries = [0]

        def matched():
            tries[0] += 1
            pc.set_ok(kp=38.0 + tries[0] % 2)
            try:
                wait_until(lambda: _ours(events, start), 1.0, "a first parameter event")
                return True
            except Exception:
                return False

        wait_until(matched, DISCOVERY_TIMEOUT, f"any /parameter_events sample from {NODE}", poll=0.0)

        # 1. a valid set: one event, kp changed to the new value, nothing new or deleted
        seq0 = events.seq
        pc.set_ok(kp=41.0)
        got = wait_until(lambda: [s for s in _ours(events, seq0) if "kp" in _changes(s)[1]], 10.0,
                         "the event of kp = 41")
        node_name, changed = _changes(got[0])
        assert node_name == NODE
        assert changed == {"kp": 41.0}, changed
        ev = got[0].msg
        assert not ev.new_parameters and not ev.deleted_parameters, ev
        assert ev.stamp.sec > 0, ev.stamp

        # 2. a refused set publishes nothing: the next event of the node is the valid sentinel set after it
        seq1 = events.seq
        (refused,) = pc.set(kp=-5.0)
        assert not refused.successful, refused
        pc.set_ok(kp=39.5)
        got = wait_until(lambda: [s for s in _ours(events, seq1) if _changes(s)[1].get("kp") == 39.5], 10.0,
                         "the event of the sentinel kp = 39.5")
        between = [_changes(s)[1] for s in _ours(events, seq1) if s.seq <= got[0].seq]
        assert between == [{"kp": 39.5}], f"events between the refused set and the sentinel: {between}"
        assert pc.get("kp")["kp"] == 39.5
    finally:
        sut.stop()
