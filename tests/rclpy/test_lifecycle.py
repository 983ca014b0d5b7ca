"""Managed (lifecycle) nodes, driven from rclpy with the `lifecycle_msgs` calls `ros2 lifecycle get|set|list`
makes (src/bus/lifecycle.rs, src/cli/launch/lifecycle.rs):

- the states and the transition graph our nodes serve equal those of rclpy's own `LifecycleNode` (rcl_lifecycle's
  default state machine) — ids, labels, start and goal states, order;
- `continuum launch shoulder --lifecycle manual`: both nodes come up unconfigured; the hardware is braked (its
  joint states keep coming, frozen), the controller keeps writing its safe command and reports MODE_DISABLED;
  a transition that is not valid is refused and publishes no event; configure/activate/deactivate/shutdown move
  the nodes, each publishing its two transition events; a finalized controller goes silent and refuses more;
- `--lifecycle ordered`: the launcher activates the hardware before the controller, brings a killed and
  restarted controller back to active, and on SIGINT deactivates and shuts down the controller before the
  hardware (transition events' stamps).
"""

import os
import signal

from lifecycle_msgs.msg import State, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetAvailableStates, GetAvailableTransitions, GetState
from sensor_msgs.msg import JointState
from diagnostic_msgs.msg import DiagnosticArray
from continuum_msgs.msg import ShoulderControllerState

from harness import RESENDS, call_service, diag_for, wait_until

HW, CTL = "/shoulder_hardware", "/shoulder_controller"
TIMEOUT = 15.0


class Lifecycle:
    """The lifecycle_msgs clients of one node (what `ros2 lifecycle` uses)."""

    def __init__(self, node, name):
        self.node, self.name = node, name
        self.change_c = node.create_client(ChangeState, f"{name}/change_state")
        self.get_c = node.create_client(GetState, f"{name}/get_state")
        self.states_c = node.create_client(GetAvailableStates, f"{name}/get_available_states")
        self.trans_c = node.create_client(GetAvailableTransitions, f"{name}/get_available_transitions")
        self.graph_c = node.create_client(GetAvailableTransitions, f"{name}/get_transition_graph")

    def state(self) -> int:
        return call_service(self.node, self.get_c, GetState.Request(), what=f"{self.name} get_state").current_state.id

    def available(self) -> list[int]:
        r = call_service(self.node, self.trans_c, GetAvailableTransitions.Request(), what="transitions")
        return [d.transition.id for d in r.available_transitions]

    def graph(self):
        r = call_service(self.node, self.graph_c, GetAvailableTransitions.Request(), what="graph")
        return [(d.transition.id, d.transition.label, d.start_state.id, d.start_state.label, d.goal_state.id,
                 d.goal_state.label) for d in r.available_transitions]

    def states(self):
        r = call_service(self.node, self.states_c, GetAvailableStates.Request(), what="states")
        return [(s.id, s.label) for s in r.available_states]

    def change(self, label: str = "", tid: int = 0) -> bool:
        req = ChangeState.Request()
        req.transition.id = tid
        req.transition.label = label
        before = RESENDS.get(self.change_c.srv_name, 0)
        ok = call_service(self.node, self.change_c, req, what=f"{self.name} {label or tid}").success
        if RESENDS.get(self.change_c.srv_name, 0) != before and not ok:
            # a re-sent request (the first reply was lost) is refused once the first was taken: a refusal is then
            # ambiguous and the node's state says what happened (a success is not)
            return None
        return ok

    def destroy(self):
        for c in (self.change_c, self.get_c, self.states_c, self.trans_c, self.graph_c):
            self.node.destroy_client(c)


def _rclpy_reference(context):
    """States and transition graph of an rclpy LifecycleNode (rcl_lifecycle), without its services."""
    from rclpy.lifecycle import LifecycleNode

    ref = LifecycleNode("lifecycle_reference", context=context, enable_communication_interface=False)
    try:
        sm = ref._state_machine
        states = [tuple(s) for s in sm.available_states]
        graph = [tuple(t) for t in sm.transition_graph]
        return states, graph
    finally:
        ref.destroy_node()


def _events(samples):
    return [(s.msg.transition.id, s.msg.transition.label, s.msg.start_state.label, s.msg.goal_state.label)
            for s in samples]


def _diag(diag, name, after, pred, what):
    s = diag.wait_for(lambda m: (d := diag_for(m, name.lstrip("/"))) is not None and pred(d), TIMEOUT, after, what)
    return diag_for(s.msg, name.lstrip("/"))


def _launch(node, tmp_path, probe, mode):
    """`continuum launch shoulder --lifecycle MODE` with the two nodes' event readers made first; returns the
    system, the lifecycle clients of hardware and controller, and the event probes."""
    from conftest import launch_system

    ev_hw = probe(TransitionEvent, f"{HW}/transition_event")
    ev_ctl = probe(TransitionEvent, f"{CTL}/transition_event")
    sut = launch_system(node, tmp_path, "shoulder", extra_args=["--lifecycle", mode])
    return sut, Lifecycle(node, HW), Lifecycle(node, CTL), ev_hw, ev_ctl


def test_manual_lifecycle_of_the_shoulder(node, tmp_path, probe):
    sut, hw, ctl, ev_hw, ev_ctl = _launch(node, tmp_path, probe, "manual")
    try:
        states = probe(JointState, "/shoulder/actuator_states")
        cmds = probe(JointState, "/shoulder/actuator_commands")
        cs = probe(ShoulderControllerState, "/shoulder/controller_state")
        diag = probe(DiagnosticArray, "/diagnostics")

        # 1. the machine is rcl_lifecycle's: same states, same graph, in the same order
        ref_states, ref_graph = _rclpy_reference(node.context)
        assert len(ref_graph) == 25 and len(ref_states) == 11
        for lc in (hw, ctl):
            assert lc.states() == ref_states
            assert lc.graph() == ref_graph

        # 2. unconfigured: braked hardware (frozen states keep coming), the controller's safe command, DISABLED
        assert hw.state() == State.PRIMARY_STATE_UNCONFIGURED and ctl.state() == State.PRIMARY_STATE_UNCONFIGURED
        assert hw.available() == [1, 5] and ctl.available() == [1, 5]
        d = _diag(diag, HW, diag.seq, lambda d: d.get("mode") == "braked", "hardware braked")
        assert d["lifecycle"] == "unconfigured"
        frozen = states.wait_count(200, TIMEOUT, after=states.seq)
        # held: only the sensor noise moves (its sd is ~1e-5 m; the lengths' means of the first and the last 100
        # samples agree to a few noise sd, where an integrating plant under gravity would drift)
        for j in range(4):
            xs = [s.msg.position[j] for s in frozen[:200]]
            first, last = sum(xs[:100]) / 100, sum(xs[100:200]) / 100
            assert abs(first - last) < 2e-5, f"a braked plant's leg {j} moved: {first} -> {last}"
        c0 = cmds.seq
        cmds.wait_count(100, TIMEOUT, after=c0)  # an actuator is never left without commands
        got = cs.wait_for(lambda m: True, TIMEOUT, cs.seq)
        assert got.msg.mode == ShoulderControllerState.MODE_DISABLED

        # 3. invalid transitions are refused and change nothing; no event: the next events are configure's
        # (the event readers matched first: the events checked below cannot go out before they listen)
        for ev in (ev_hw, ev_ctl):
            wait_until(lambda: node.count_publishers(ev.topic) > 0, TIMEOUT, f"a publisher of {ev.topic}")
        e0_hw = ev_hw.seq
        for label, tid in (("activate", 0), ("", 3), ("", 10), ("nonsense", 0)):
            assert hw.change(label, tid) is not True
            assert hw.state() == State.PRIMARY_STATE_UNCONFIGURED
        assert hw.change("configure") in (True, None)
        assert hw.state() == State.PRIMARY_STATE_INACTIVE
        got = ev_hw.wait_count(2, TIMEOUT, after=e0_hw)
        assert _events(got[:2]) == [(1, "configure", "unconfigured", "configuring"),
                                    (10, "transition_success", "configuring", "inactive")]
        assert hw.available() == [2, 3, 6]

        # 4. hardware active: running; the controller still safe
        assert hw.change("activate") in (True, None)
        assert hw.state() == State.PRIMARY_STATE_ACTIVE
        d = _diag(diag, HW, diag.seq, lambda d: d.get("lifecycle") == "active", "hardware active")
        assert d["mode"] == "running"

        # 5. the controller: configure, activate (by id) → it controls
        e0 = ev_ctl.seq
        assert ctl.change("configure") in (True, None)
        assert ctl.change(tid=3) in (True, None)
        assert ctl.state() == State.PRIMARY_STATE_ACTIVE and ctl.available() == [4, 7]
        cs.wait_for(lambda m: m.mode == ShoulderControllerState.MODE_COMPUTED_TORQUE, TIMEOUT, cs.seq,
                    "computed torque once active")
        assert [e[1] for e in _events(ev_ctl.wait_count(4, TIMEOUT, after=e0)[:4])] == [
            "configure", "transition_success", "activate", "transition_success"]

        # 6. deactivate: back to the safe command, still written
        assert ctl.change("deactivate") in (True, None)
        s0 = cs.seq
        cs.wait_for(lambda m: m.mode == ShoulderControllerState.MODE_DISABLED, TIMEOUT, s0, "disabled again")
        cmds.wait_count(100, TIMEOUT, after=cmds.seq)

        # 7. shutdown (by label, from inactive = transition 6): finalized, silent, refuses everything
        e0 = ev_ctl.seq
        assert ctl.change("shutdown") in (True, None)
        assert ctl.state() == State.PRIMARY_STATE_FINALIZED
        assert _events(ev_ctl.wait_count(2, TIMEOUT, after=e0)[:2]) == [
            (6, "shutdown", "inactive", "shuttingdown"), (50, "transition_success", "shuttingdown", "finalized")]
        cmds.wait_silent(0.5, TIMEOUT)
        assert ctl.change("configure") is not True and ctl.available() == []
        assert ctl.state() == State.PRIMARY_STATE_FINALIZED

        # 8. the hardware deactivated: braked again
        assert hw.change("deactivate") in (True, None)
        _diag(diag, HW, diag.seq, lambda d: d.get("mode") == "braked" and d.get("lifecycle") == "inactive",
              "hardware braked when inactive")
        sut.check_alive("after the lifecycle calls")
    finally:
        hw.destroy()
        ctl.destroy()
        sut.stop()


def _child_pid(parent: int, marker: str):
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, ValueError, IndexError):
            continue
        if ppid == parent and marker in cmd:
            return int(d)
    return None


def _age(pid: int) -> float:
    """Seconds since process `pid` started (/proc)."""
    with open(f"/proc/{pid}/stat") as f:
        start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
    with open("/proc/uptime") as f:
        up = float(f.read().split()[0])
    return up - start_ticks / os.sysconf("SC_CLK_TCK")


def test_ordered_bringup_restart_and_reverse_takedown(node, tmp_path, probe):
    sut, hw, ctl, ev_hw, ev_ctl = _launch(node, tmp_path, probe, "ordered")
    try:
        cs = probe(ShoulderControllerState, "/shoulder/controller_state")
        wait_until(lambda: hw.state() == State.PRIMARY_STATE_ACTIVE and ctl.state() == State.PRIMARY_STATE_ACTIVE,
                   TIMEOUT, "both nodes active", poll=0.2)
        # the manager's reports come from one thread in the order its calls succeeded
        def reported():
            t = sut.log_tail(400)
            return t if f"lifecycle: {CTL} active" in t else None

        log = wait_until(reported, TIMEOUT, "the launcher's report of the controller's activation")
        lines = log.splitlines()
        at = {n: next(i for i, l in enumerate(lines) if f"lifecycle: {n} active" in l) for n in (HW, CTL)}
        assert at[HW] < at[CTL], "the hardware must be active before its controller is activated"
        cs.wait_for(lambda m: m.mode == ShoulderControllerState.MODE_COMPUTED_TORQUE, TIMEOUT, cs.seq, "control")

        # a controller killed and restarted by the supervisor comes back unconfigured; the launcher brings it up
        pid = _child_pid(sut.proc.pid, "__node:=shoulder_controller")
        assert pid is not None
        # (past its start-up grace, 2 s: a node that dies sooner is a start-up failure, which stops the launch)
        wait_until(lambda: _age(pid) > 2.5, 30.0, "the controller to run past its start-up grace", poll=0.05)
        n_active = sut.log_tail(10000).count(f"lifecycle: {CTL} active")
        os.kill(pid, signal.SIGKILL)
        new_pid = wait_until(lambda: (p := _child_pid(sut.proc.pid, "__node:=shoulder_controller")) != pid and p,
                             30.0, "the supervisor's restart of the controller", poll=0.05)
        # (the restarted node's events may be over before this reader matched its new writer: ask its state and
        # read the launcher's reports instead)
        wait_until(lambda: sut.log_tail(10000).count(f"lifecycle: {CTL} active") > n_active, 30.0,
                   "the launcher's re-activation of the restarted controller")
        tail = sut.log_tail(10000)
        assert tail.rindex(f"lifecycle: {CTL} unconfigured") < tail.rindex(f"lifecycle: {CTL} active")
        assert ctl.state() == State.PRIMARY_STATE_ACTIVE
        assert _child_pid(sut.proc.pid, "__node:=shoulder_controller") == new_pid
        cs.wait_for(lambda m: m.mode == ShoulderControllerState.MODE_COMPUTED_TORQUE, TIMEOUT, cs.seq, "control")

        # the hardware killed and restarted: its controller is deactivated (its hardware is not active), the
        # hardware brought up again, then the controller
        hpid = _child_pid(sut.proc.pid, "__node:=shoulder_hardware")
        assert hpid is not None
        wait_until(lambda: _age(hpid) > 2.5, 30.0, "the hardware to run past its start-up grace", poll=0.05)
        mark = len(sut.log_tail(100000).splitlines())
        os.kill(hpid, signal.SIGKILL)

        def back_up():
            new = sut.log_tail(100000).splitlines()[mark:]
            idx = lambda text: next((i for i, l in enumerate(new) if text in l), None)  # noqa: E731
            down, hw_up = idx(f"lifecycle: {CTL} inactive"), idx(f"lifecycle: {HW} active")
            ctl_up = next((i for i, l in enumerate(new) if f"lifecycle: {CTL} active" in l and hw_up is not None
                           and i > hw_up), None)
            return (down, hw_up, ctl_up) if None not in (down, hw_up, ctl_up) else None

        down, hw_up, ctl_up = wait_until(back_up, 30.0, "the controller down, the hardware up, then the controller")
        assert down < hw_up < ctl_up
        assert hw.state() == State.PRIMARY_STATE_ACTIVE and ctl.state() == State.PRIMARY_STATE_ACTIVE
        cs.wait_for(lambda m: m.mode == ShoulderControllerState.MODE_COMPUTED_TORQUE, TIMEOUT, cs.seq, "control")

        # SIGINT: controller deactivated and shut down before the hardware
        h0, c0 = ev_hw.seq, ev_ctl.seq
        rc = sut.stop()
        assert rc == 0, sut.log_tail()
        hev = {e.msg.transition.label: e.msg.timestamp for e in ev_hw.samples(after=h0)
               if e.msg.transition.label in ("deactivate", "shutdown")}
        cev = {e.msg.transition.label: e.msg.timestamp for e in ev_ctl.samples(after=c0)
               if e.msg.transition.label in ("deactivate", "shutdown")}
        assert set(hev) == set(cev) == {"deactivate", "shutdown"}, (hev, cev)
        assert cev["deactivate"] < hev["deactivate"] < cev["shutdown"] < hev["shutdown"]
    finally:
        hw.destroy()
        ctl.destroy()
        sut.stop()


def test_lockstep_nodes_end_their_loops_on_shutdown(node, tmp_path, probe):
    """Lock-step (config/launch/shoulder_lockstep.yaml, `--lifecycle ordered`): a finalized lock-step hardware
    stops stepping (no more /clock), and the sim-time controller then shuts down too, without a step to wake it."""
    from pathlib import Path

    from rosgraph_msgs.msg import Clock
    from conftest import launch_system

    launch_file = Path(__file__).resolve().parents[2] / "config" / "launch" / "shoulder_lockstep.yaml"
    clock = probe(Clock, "/clock")
    sut = launch_system(node, tmp_path, "shoulder", command=[
        "continuum", "launch", str(launch_file), "--no-status", "--lifecycle", "ordered"])
    hw, ctl = Lifecycle(node, HW), Lifecycle(node, CTL)
    try:
        cmds = probe(JointState, "/shoulder/actuator_commands")
        wait_until(lambda: hw.state() == State.PRIMARY_STATE_ACTIVE and ctl.state() == State.PRIMARY_STATE_ACTIVE,
                   TIMEOUT, "both nodes active", poll=0.2)
        steps = clock.wait_count(200, TIMEOUT, after=clock.seq)
        assert steps[-1].msg.clock.nanosec != steps[0].msg.clock.nanosec, "sim time advances"

        assert hw.change("shutdown") in (True, None)
        assert hw.state() == State.PRIMARY_STATE_FINALIZED
        clock.wait_silent(0.5, TIMEOUT)  # a finalized lock-step plant publishes no more steps

        assert ctl.change("shutdown") in (True, None)
        assert ctl.state() == State.PRIMARY_STATE_FINALIZED
        cmds.wait_silent(0.5, TIMEOUT)
        sut.check_alive("after both nodes were shut down")
        assert sut.stop() == 0, sut.log_tail()
    finally:
        hw.destroy()
        ctl.destroy()
        sut.stop()
