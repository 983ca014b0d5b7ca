//! The DDS context of a process: which domain (`ROS_DOMAIN_ID`, [`domain_from_env`]), which discovery range
//! (`ROS_AUTOMATIC_DISCOVERY_RANGE` / `ROS_LOCALHOST_ONLY`, [`localhost_only`]), the participant
//! ([`dds_context`]), and the ROS distribution our wire format targets ([`distro_env`]).

use anyhow::anyhow;
use ros2_client::{Context, ContextOptions};

/// `ROS_DOMAIN_ID` (default 0), checked: an integer in [0, 232].
pub fn domain_from_env() -> anyhow::Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(s) if !s.trim().is_empty() => s
            .trim()
            .parse::<u16>()
            .ok()
            .filter(|d| *d <= 232)
            .ok_or_else(|| anyhow!("ROS_DOMAIN_ID = {s:?} is not an integer in [0, 232]")),
        _ => Ok(0),
    }
}

/// Discovery range from the standard ROS 2 variables: `ROS_AUTOMATIC_DISCOVERY_RANGE` = `LOCALHOST` | `SUBNET`
/// (`OFF` is treated as `LOCALHOST`), or the older `ROS_LOCALHOST_ONLY=1`. Unset, our nodes stay on
/// **localhost** — unlike ROS 2's SUBNET default — so a control graph never appears on a LAN by accident; set
/// `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET` to reach other machines.
pub fn localhost_only() -> bool {
    match std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
        .ok()
        .as_deref()
        .map(str::trim)
    {
        Some(r) if r.eq_ignore_ascii_case("SUBNET") => false,
        Some(r) if !r.is_empty() => true,
        _ => !matches!(
            std::env::var("ROS_LOCALHOST_ONLY").ok().as_deref(),
            Some("0")
        ),
    }
}

/// The DDS participant of a node on `domain_id`, on loopback only when [`localhost_only`]. Registers the
/// generated type hashes with ros2-client first ([`ros2_client::set_type_hash_lookup`]), so that the endpoints
/// it creates itself (parameter services, `/parameter_events`, `/rosout`, `ros_discovery_info`) announce theirs.
pub fn dds_context(domain_id: u16) -> anyhow::Result<Context> {
    ros2_client::set_type_hash_lookup(crate::bus::typehash::type_hash);
    let err = |e: &dyn std::fmt::Debug| {
        anyhow!("cannot create the DDS participant on domain {domain_id}: {e:?}")
    };
    if localhost_only() {
        let dp = rustdds::DomainParticipantBuilder::new(domain_id)
            .with_only_networks([std::net::IpAddr::from([127, 0, 0, 1])])
            .build()
            .map_err(|e| err(&e))?;
        Context::from_domain_participant(dp).map_err(|e| err(&e))
    } else {
        Context::with_options(ContextOptions::new().domain_id(domain_id)).map_err(|e| err(&e))
    }
}

/// The ROS distribution our wire format targets: ros2-client warns when `ROS_DISTRO` is unset, and we know
/// which one we were built for.
pub fn distro_env() {
    if std::env::var_os("ROS_DISTRO").is_none() {
        std::env::set_var(
            "ROS_DISTRO",
            if cfg!(feature = "kilted") {
                "kilted"
            } else {
                "jazzy"
            },
        );
    }
}
