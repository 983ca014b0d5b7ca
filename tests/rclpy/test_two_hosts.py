"""Two hosts in CI (issue 12 [hardening] item 3): shoulder_controller and shoulder_hardware in two network
namespaces made by the test, joined by a veth pair (198.18.0.1/30 and .2/30, the benchmarking range; no default
route), `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`, an rclpy observer next to the controller, and random UDP loss each
way from nftables (`numgen random mod 100 < P drop` on each namespace's veth input). The loopback baseline (the same
three processes in one namespace, LOCALHOST discovery) is measured in the same run.

The measurement is launch_scripts/two_hosts.py's (`python3 launch_scripts/two_hosts.py` prints the full figure
table); it runs once per module and the tests below assert on its figures, all from counters and stamps: the
controller's `cycles` and `safe_cycles` in its /diagnostics over their stamps, the observed controller_state
samples (mode, tracking error), the nftables counters, CPU from /proc. Every wait is on a condition (the observer
waits for stamps past the window's end, with a deadline), never a sleep.

Targets (the issue's): at 2 % loss each way, controller_state >= 950 Hz, no SAFE, tracking error p99 <= 0.01 rad;
at 10 % it degrades without SAFE storms; CPU per node across hosts within 1.5x of loopback. Measured here (shared
2-core VM) at 2 %: ~979 Hz, 0 SAFE, p99 ~3e-3 rad (3x margin), CPU ratio 0.9-1.25.

A SAFE cycle is also what the VM gives when it stops a loop thread for more than the 20 ms state timeout (seen
10-30 ms on this kind of machine, loss or not). Such a window is measured again (at most 4 times) when, and only
when, the loop threads' own counters show it — the hardware's loop overran or the controller's guard excused a
late wake-up of its own (`two_hosts.host_stall`); what the network path does (lost, late or held-back states) never
triggers a second measurement. A window still stalled after that skips its rate/SAFE/error targets with the
reason (the host, not the network path, failed), see `judge_or_skip_a_stalled_host`.

Needs root (namespaces, nftables) and `ip` + `nft`: skipped with the reason otherwise; under CI=true (.ci/run runs
as root and installs iproute2 and nftables) a missing tool is a failure, not a skip.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "launch_scripts"))

import two_hosts as th  # noqa: E402

SPAN = float(os.environ.get("CONTINUUM_TWO_HOSTS_SPAN", "10"))  # seconds of stamps per measured window
LOSSES = (0, 2, 10)
# the loopback baseline before and after the two hosts: CPU is compared with their mean (the machine's load drifts)
LAYOUTS = ("loopback", "two_hosts", "loopback")
MAX_REDO = 4  # extra measurements of a window the host stalled in

# The targets at 2 % loss each way
MIN_RATE_HZ = 950.0
MAX_ERROR_P99 = 0.01  # rad
CPU_RATIO = 1.5


def _unsupported() -> tuple[str, bool] | None:
    """None if this process can make the two hosts, else (why not, whether CI must fail on it)."""
    if os.geteuid() != 0:
        return "needs root: the test makes two network namespaces (ip netns) and nftables rules", False
    for tool, pkg in (("ip", "iproute2"), ("nft", "nftables")):
        if shutil.which(tool) is None:
            return f"`{tool}` not found: apt-get install -y {pkg} (.ci/run installs it)", True
    probe = f"{th.NS_PREFIX}_{os.getpid()}_probe"
    r = th.run("ip", "netns", "add", probe, check=False)
    if r.returncode != 0:
        return f"no network namespaces here: `ip netns add` failed: {r.stderr.strip()}", False
    th.run("ip", "netns", "del", probe, check=False)
    return None


@pytest.fixture(scope="module")
def result(tmp_path_factory, metrics):
    why = _unsupported()
    if why:
        reason, ci_must_run = why
        if ci_must_run and os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but {reason}", pytrace=False)
        pytest.skip(reason)
    bin_dir = Path(os.environ.get("CONTINUUM_BIN", REPO / "target" / "release" / "continuum")).parent
    log_dir = tmp_path_factory.mktemp("two_hosts")
    r = th.measure(bin_dir, log_dir, int(os.environ["ROS_DOMAIN_ID"]), LOSSES, span=SPAN,
                   progress=lambda s: print(f"[two_hosts] {s}", flush=True), layouts=LAYOUTS,
                   redo=th.host_stall, max_redo=MAX_REDO)
    r["log_dir"] = str(log_dir)
    print("\n" + th.table(r))
    for w in r["redone"]:
        print(f"(measured again: {w['name']}, {w['redo_reason']}: {th.row_text(w)})")
    metrics["two_hosts"] = {
        w["name"]: {
            "controller_hz": w["diag"][th.CONTROLLER].get("cycles_hz"),
            "safe_cycles": w["diag"][th.CONTROLLER].get("safe_cycles"),
            "safe_samples": w["safe_samples"],
            "error_p50_p99_max": [float(f"{w['error'][k]:.3g}") for k in ("p50", "p99", "max")],
            "udp_loss_ctl_hw_percent": [w["udp"]["ctl"]["loss_percent"], w["udp"]["hw"]["loss_percent"]],
            "cpu_cores": w["cpu_cores"],
            "cpu_per_observer": {n: round(_cpu_per_observer(w, n) or 0, 3) for n in (th.CONTROLLER, th.HARDWARE)},
        }
        for w in r["windows"]
    }
    metrics["two_hosts_windows_measured_again"] = [f"{w['name']}: {w['redo_reason']}" for w in r["redone"]]
    return r


def window(result, name: str) -> dict:
    for w in result["windows"]:
        if w["name"] == name:
            return w
    raise AssertionError(f"no window {name!r} in {[w['name'] for w in result['windows']]}")


def judge_or_skip_a_stalled_host(w: dict) -> None:
    """The network-path targets need a host that ran its loops: a window the host still stalled in after
    1 + MAX_REDO measurements (the hardware's own loop, before any network, did not keep 1 kHz) cannot say anything
    about loss or QoS, so its targets are skipped, with the reason, instead of failed. Seen once in CI: for ~8
    minutes every window, loopback included, had its hardware loop held 10-30 ms (loopback at 610 Hz)."""
    stall = th.host_stall(w)
    if stall:
        pytest.skip(f"{w['name']}: the host stalled in all {1 + MAX_REDO} measurements ({stall}); the targets "
                    f"cannot be judged: {th.row_text(w)}")


def describe(w: dict) -> str:
    stall = th.host_stall(w)
    return (f"{w['name']}: {th.row_text(w)}; observed {w['observed_samples']} samples, modes {w['modes']}, "
            f"max gap {w['observed_max_gap_ms']} ms; udp {w['udp']}; host stall: {stall or 'none seen'}; "
            f"diag {w['diag']}")


def test_hosts_isolated_and_cleaned_up(result):
    """The two hosts reach nothing but each other, every process exited in order, the namespaces are gone."""
    assert result["isolation"] == [], f"traffic could leave the two hosts: {result['isolation']}"
    for ns, routes in result["routes"].items():
        assert not any(r.startswith("default") for r in routes), f"{ns} has a default route: {routes}"
    assert result["namespaces_removed"], "the test's network namespaces were not deleted"
    for layout, codes in result["exit_codes"].items():
        assert codes == {th.CONTROLLER: 0, th.HARDWARE: 0, th.OBSERVER: 0}, (
            f"{layout}: exit codes {codes} (every node exits 0 on SIGINT; logs in {result['log_dir']})")


def test_traffic_crosses_the_veth_only_between_hosts(result):
    """Loopback keeps the veth silent; on two hosts the states and commands cross it (~1000 packets/s each way)."""
    for name in ("loopback", "loopback after"):
        lo = window(result, name)
        for side in ("ctl", "hw"):
            assert lo["udp"][side]["udp_in_per_s"] < 20, f"{name} run used the veth: {lo['udp']}"
    for p in LOSSES:
        w = window(result, f"two hosts {p} %")
        for side in ("ctl", "hw"):
            assert w["udp"][side]["udp_in_per_s"] > 500, f"too little traffic over the veth: {describe(w)}"


def _loss_measured(w: dict, lo: float, hi: float) -> None:
    for side in ("ctl", "hw"):
        got = w["udp"][side]["loss_percent"]
        assert got is not None and lo <= got <= hi, f"measured UDP loss into {side} {got} %: {describe(w)}"


@pytest.mark.parametrize("loss", [0, 2])
def test_targets_at_low_loss(result, loss):
    """The issue's targets: controller_state >= 950 Hz, no SAFE, tracking error p99 <= 0.01 rad (at 2 % and 0 %)."""
    w = window(result, f"two hosts {loss} %")
    judge_or_skip_a_stalled_host(w)
    if loss:
        # ~10 000 packets a window each way: the measured loss is within a few tenths of a percent of the set one
        _loss_measured(w, 0.5 * loss, 1.75 * loss)
    c = w["diag"][th.CONTROLLER]
    # samples received: the observer next to the controller saw its states for the whole window
    assert w["observed_samples"] >= 0.9 * MIN_RATE_HZ * SPAN, f"controller_state samples missing: {describe(w)}"
    assert c["safe_cycles"] == 0 and w["safe_samples"] == 0 and c["watchdog_trips"] == 0, (
        f"SAFE at {loss} % loss: {describe(w)}")
    assert c["cycles_hz"] >= MIN_RATE_HZ, f"controller_state below {MIN_RATE_HZ} Hz: {describe(w)}"
    assert w["error"]["p99"] <= MAX_ERROR_P99, f"tracking error p99 above {MAX_ERROR_P99} rad: {describe(w)}"


def test_ten_percent_loss_degrades_without_safe_storms(result):
    """10 % each way: the rate falls with the lost states (on_state: one cycle per state), the loop stays in
    control and keeps tracking: a SAFE needs 20 consecutive states lost (1e-20 at 10 %), so there is none."""
    w = window(result, "two hosts 10 %")
    judge_or_skip_a_stalled_host(w)
    _loss_measured(w, 6, 15)
    c, h = w["diag"][th.CONTROLLER], w["diag"][th.HARDWARE]
    assert c["cycles_hz"] >= 0.8 * h["states_hz"], f"controller rate collapsed at 10 % loss: {describe(w)}"
    assert c["safe_cycles"] == 0 and w["safe_samples"] == 0 and c["watchdog_trips"] == 0, (
        f"SAFE at 10 % loss: {describe(w)}")
    assert w["error"]["p99"] <= 2 * MAX_ERROR_P99, f"tracking lost at 10 % loss: {describe(w)}"


@pytest.mark.parametrize("loss", [0, 2])
def test_one_packet_per_sample_across_hosts(result, loss):
    """No acknowledgement or repair traffic on the control path: what crosses the veth into each host is one UDP
    packet per state (into the controller's) and per command (into the hardware's), the heartbeat riding in the
    same packet, plus ~10 heartbeats, discovery and diagnostics a second. (Reliable readers would answer every
    heartbeat with an ACKNACK: twice the packets, and repairs that hold newer samples back.)"""
    w = window(result, f"two hosts {loss} %")
    c, h, u = w["diag"][th.CONTROLLER], w["diag"][th.HARDWARE], w["udp"]
    for side, data_hz in (("ctl", h.get("states_hz")), ("hw", c.get("sent:/shoulder/actuator_commands_hz"))):
        assert data_hz, f"no sample rate for the traffic into {side}: {describe(w)}"
        got = u[side]["udp_in_per_s"]
        assert got <= 1.1 * data_hz + 30, (
            f"{got} UDP packets/s into {side} for {data_hz} samples/s: more than one packet per sample: {describe(w)}")


def _cpu_per_observer(w: dict, node: str) -> float | None:
    """`node`'s CPU in window `w` over the observer's in the same window. The observer does the same work on both
    layouts (1000 controller_state/s from its own host, the diagnostics), so the machine's load, which moves a
    1 kHz node's CPU by up to ~1.7x between windows half a minute apart on this shared VM, cancels out."""
    cpu = w["cpu_cores"]
    return cpu[node] / cpu[th.OBSERVER] if cpu.get(node) and cpu.get(th.OBSERVER) else None


@pytest.mark.parametrize("node", [th.CONTROLLER, th.HARDWARE])
def test_cpu_across_hosts_within_1_5x_of_loopback(result, node):
    """Each node's CPU across the hosts is within 1.5x of its CPU on loopback: the baseline is measured before and
    after the two hosts in the same run, and each window's CPU is taken relative to the observer's in it."""
    base = [(_cpu_per_observer(window(result, n), node), window(result, n)["cpu_cores"][node])
            for n in ("loopback", "loopback after")]
    assert all(b for b, _ in base), f"{node}: no loopback CPU figure: {base}"
    lo = sum(b for b, _ in base) / len(base)
    for p in (0, 2):
        w = window(result, f"two hosts {p} %")
        got = _cpu_per_observer(w, node)
        assert got is not None and got <= CPU_RATIO * lo, (
            f"{node}: CPU across hosts at {p} % loss {got} of the observer's vs {lo:.3f} on loopback (> {CPU_RATIO}x; "
            f"cores: {w['cpu_cores'][node]} across hosts, {base[0][1]} / {base[1][1]} on loopback before / after): "
            f"{describe(w)}")
