"""A user's fresh rclpy participant gets data on every 1 kHz topic of `continuum launch all`, with >= 14
participants on the domain: the short CI version of launch_scripts/discovery_check.py (which see; it runs >= 100
starts).

Each start: `continuum launch all` (the container + the launcher's status observer; and, as a second test, the
same graph as seven node processes: 21 participants), a new rclpy participant in a new process subscribing to the
11 topics with the product QoS, 12 idle rclpy participants holding participant ids 0-11 throughout. Before the
fixes in src/vendor/rustdds/PATCHES.md a start missed (some topic without a single sample within 10 s) in roughly
10-35 % of starts on a loaded 2-core machine (the seven-process layout in 17-43 % before patch 5), so five clean
starts make a regression likely (not certain) to show; the Rust side of each fix is pinned deterministically by
tests/dds_loopback.rs. Waits are on conditions (first sample per topic, processes gone), never fixed sleeps.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
STARTS = int(os.environ.get("CONTINUUM_TEST_DISCOVERY_STARTS", "5"))


def _discovery_check():
    spec = importlib.util.spec_from_file_location("discovery_check", REPO / "launch_scripts" / "discovery_check.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["discovery_check"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("layout", ["container", "processes"])
def test_fresh_rclpy_participant_gets_every_1khz_topic(metrics, layout):
    dc = _discovery_check()
    bin_dir = Path(os.environ.get("CONTINUUM_BIN", REPO / "target" / "release" / "continuum")).parent
    if not (bin_dir / "continuum").is_file():
        pytest.fail(f"{bin_dir / 'continuum'} is not built: cargo build --release --bins", pytrace=False)
    s = dc.run_check(starts=STARTS, deadline=10.0, extra=12, domain=int(os.environ["ROS_DOMAIN_ID"]),
                     layout=layout, bin_dir=bin_dir, verbose=False)
    assert s["participants"] >= 14
    a = s["all_topics_from_probe_init_s"]
    metrics[f"discovery_{layout}_starts"] = s["starts"]
    metrics[f"discovery_{layout}_misses"] = s["misses"]
    metrics[f"discovery_{layout}_all_topics_p50_s"] = round(a["p50"], 3)
    metrics[f"discovery_{layout}_all_topics_max_s"] = round(a["max"], 3)
    assert s["starts"] == STARTS
    assert s["misses"] == 0, (
        f"{s['misses']} of {s['starts']} starts ({layout}) missed a 1 kHz topic for 10 s with {s['participants']} "
        f"participants "
        f"on domain {s['domain']}: {s['missed_starts']} (launcher logs in {s['logs']})"
    )
