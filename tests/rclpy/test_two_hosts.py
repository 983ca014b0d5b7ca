"""Two hosts in CI (issue 12 [hardening] item 3): shoulder_controller and shoulder_hardware in two network
namespaces made by the test, joined by a veth pair (198.18.0.1/30 and .2/30, the benchmarking range; no default
route), `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`, an rclpy observer next to the controller, and random UDP loss each
way from nftables (`numgen random mod 100 < P drop` on each namespace's veth input). The loopback baseline (the same
three processes in one namespace, LOCALHOST discovery) is measured in the same run.

The measurement is launch_scripts/two_hosts.py's (`python3 launch_scripts/two_hosts.py` prints the full figure
table); it runs once per module and the tests below assert on its figures, all from counters and stamps: the
controller's `cycles` and `safe_cycles` in its /diagnostics over their stamps, the observed controller_state
samples (mode, tracking error), the nftables counters, CPU from /proc.

Targets asserted (the issue's): at 2 % loss each way, controller_state >= 950 Hz, no SAFE, tracking error
p99 <= 0.01 rad; at 10 % it degrades without SAFE storms; CPU per node across hosts within 1.5x of loopback.
Needs root (namespaces, nftables): skipped with a message otherwise, or when the kernel has no network namespaces;
nftables missing is a failure (.ci/run installs it).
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

# The targets at 2 % loss each way
MIN_RATE_HZ = 950.0
MAX_ERROR_P99 = 0.01  # rad
CPU_RATIO = 1.5


def _netns_support() -> str | None:
    """None if this process can make network namespaces, else why not."""
    if os.geteuid() != 0:
        return "needs root: the test makes two network namespaces (ip netns) and nftables rules"
    if shutil.which("ip") is None:
        return "no `ip` (iproute2): cannot make network namespaces"
    probe = f"{th.NS_PREFIX}_{os.getpid()}_probe"
    r = th.run("ip", "netns", "add", probe, check=False)
    if r.returncode != 0:
        return f"no network namespace support here: `ip netns add` failed: {r.stderr.strip()}"
    th.run("ip", "netns", "del", probe, check=False)
    return None


@pytest.fixture(scope="module")
def result(tmp_path_factory, metrics):
    why = _netns_support()
    if why:
        pytest.skip(why)
    if shutil.which("nft") is None:
        pytest.fail("nft not found: `apt-get install -y nftables` (.ci/run installs it when missing)", pytrace=False)
    bin_dir = Path(os.environ.get("CONTINUUM_BIN", REPO / "target" / "release" / "continuum")).parent
    log_dir = tmp_path_factory.mktemp("two_hosts")
    r = th.measure(bin_dir, log_dir, int(os.environ["ROS_DOMAIN_ID"]), LOSSES, span=SPAN,
                   progress=lambda s: print(f"[two_hosts] {s}", flush=True))
    r["log_dir"] = str(log_dir)
    table = th.table(r)
    print("\n" + table)
    metrics["two_hosts"] = {
        w["name"]: {
            "controller_hz": w["diag"][th.CONTROLLER].get("cycles_hz"),
            "safe_cycles": w["diag"][th.CONTROLLER].get("safe_cycles"),
            "safe_samples": w["safe_samples"],
            "error_p50_p99_max": [float(f"{w['error'][k]:.3g}") for k in ("p50", "p99", "max")],
            "udp_loss_ctl_hw_percent": [w["udp"]["ctl"]["loss_percent"], w["udp"]["hw"]["loss_percent"]],
            "cpu_cores": w["cpu_cores"],
        }
        for w in r["windows"]
    }
    return r


def window(result, name: str) -> dict:
    for w in result["windows"]:
        if w["name"] == name:
            return w
    raise AssertionError(f"no window {name!r} in {[w['name'] for w in result['windows']]}")


def describe(w: dict) -> str:
    return f"{w['name']}: {th.row_text(w)}; observed modes {w['modes']}; udp {w['udp']}; diag {w['diag']}"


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
    lo = window(result, "loopback")
    for side in ("ctl", "hw"):
        assert lo["udp"][side]["udp_in_per_s"] < 20, f"loopback run used the veth: {lo['udp']}"
    for p in LOSSES:
        w = window(result, f"two hosts {p} %")
        for side in ("ctl", "hw"):
            assert w["udp"][side]["udp_in_per_s"] > 500, f"too little traffic over the veth: {describe(w)}"


@pytest.mark.parametrize("loss", [0, 2])
def test_targets_at_low_loss(result, loss):
    """The issue's targets: controller_state >= 950 Hz, no SAFE, tracking error p99 <= 0.01 rad (at 2 % and 0 %)."""
    w = window(result, f"two hosts {loss} %")
    if loss:
        for side in ("ctl", "hw"):
            got = w["udp"][side]["loss_percent"]
            assert got is not None and 0.5 * loss <= got <= 1.75 * loss, (
                f"measured UDP loss into {side} {got} % for {loss} % set: {describe(w)}")
    c = w["diag"][th.CONTROLLER]
    assert c["cycles_hz"] >= MIN_RATE_HZ, f"controller_state below {MIN_RATE_HZ} Hz: {describe(w)}"
    assert c["safe_cycles"] == 0 and w["safe_samples"] == 0, f"SAFE at {loss} % loss: {describe(w)}"
    assert w["error"]["p99"] <= MAX_ERROR_P99, f"tracking error p99 above {MAX_ERROR_P99} rad: {describe(w)}"


def test_ten_percent_loss_degrades_without_safe_storms(result):
    """10 % each way: the rate falls with the lost states (on_state), the loop stays in control: SAFE only as
    isolated cycles, never a storm; the tracking error stays bounded."""
    w = window(result, "two hosts 10 %")
    for side in ("ctl", "hw"):
        got = w["udp"][side]["loss_percent"]
        assert got is not None and 6 <= got <= 15, f"measured UDP loss into {side} {got} %: {describe(w)}"
    c = w["diag"][th.CONTROLLER]
    assert c["cycles_hz"] >= 800, f"controller rate collapsed at 10 % loss: {describe(w)}"
    # a SAFE needs 20 ms without a state: 20 consecutive losses at 10 % (1e-20) — only a stall makes one
    assert c["safe_cycles"] <= 40 and c["watchdog_trips"] <= 2, f"SAFE storm at 10 % loss: {describe(w)}"
    assert w["error"]["p99"] <= 2 * MAX_ERROR_P99, f"tracking lost at 10 % loss: {describe(w)}"


@pytest.mark.parametrize("node", [th.CONTROLLER, th.HARDWARE])
def test_cpu_across_hosts_within_1_5x_of_loopback(result, node):
    lo = window(result, "loopback")["cpu_cores"][node]
    for p in (0, 2):
        w = window(result, f"two hosts {p} %")
        got = w["cpu_cores"][node]
        assert lo and got is not None and got <= CPU_RATIO * lo, (
            f"{node}: {got} cores across hosts at {p} % loss vs {lo} on loopback (> {CPU_RATIO}x): {describe(w)}")
