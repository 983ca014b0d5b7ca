//! A passive observer on the bus: one DDS participant and node that only reads, with best-effort keep-last
//! readers, for tools that watch a running graph (the live status of `continuum launch`). A reliable writer never
//! waits for a best-effort reader's acknowledgements, so an observer can never slow a control loop down.
//!
//! The ROS side of such tools lives here (DESIGN.md: `bus/` is the only ROS code); the tool keeps its own logic.

use anyhow::anyhow;
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions};
use std::time::Duration;

use crate::bus::context::{dds_context, distro_env, domain_from_env};
use crate::bus::msgs::RosMessage;
use crate::bus::node::qos;

/// A reader of an [`Observer`].
pub type Reader<M> = ros2_client::Subscription<M>;

/// The observer node with its spinner on a private current-thread tokio runtime.
pub struct Observer {
    rt: tokio::runtime::Runtime,
    context: Option<Context>,
    node: Option<Node>,
    spin: Option<tokio::task::JoinHandle<()>>,
}

impl Observer {
    /// Joins `ROS_DOMAIN_ID` (our discovery range) as node `name` in namespace `/` (no rosout).
    pub fn join(name: &str) -> anyhow::Result<Observer> {
        let domain = domain_from_env()?;
        distro_env();
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let context = dds_context(domain)?;
        let mut node = context
            .new_node(
                NodeName::new("/", name).map_err(|e| anyhow!("node name: {e:?}"))?,
                NodeOptions::new().enable_rosout(false),
            )
            .map_err(|e| anyhow!("cannot create the node {name}: {e}"))?;
        let spinner = node.spinner().map_err(|e| anyhow!("spinner: {e:?}"))?;
        let spin = rt.spawn(async move {
            let _ = spinner.spin().await;
        });
        Ok(Observer {
            rt,
            context: Some(context),
            node: Some(node),
            spin: Some(spin),
        })
    }

    /// A best-effort keep-last-`depth` reader of `topic` (absolute name), our topic QoS otherwise.
    pub fn reader<M: RosMessage>(
        &mut self,
        topic: &str,
        depth: usize,
    ) -> anyhow::Result<Reader<M>> {
        let node = self.node.as_mut().expect("a joined observer");
        let reader_qos = qos()
            .reliability_best_effort()
            .history(ros2_client::qos::History::KeepLast { depth });
        let t = node
            .create_topic(
                &Name::parse(topic).map_err(|e| anyhow!("topic {topic}: {e:?}"))?,
                MessageTypeName::new(M::PACKAGE, M::NAME).with_type_hash(M::TYPE_HASH),
                &qos(),
            )
            .map_err(|e| anyhow!("topic {topic}: {e:?}"))?;
        node.create_subscription::<M>(&t, Some(reader_qos))
            .map_err(|e| anyhow!("subscription {topic}: {e:?}"))
    }

    /// A client of service `service` (absolute name) of type `pkg/srv/ty`, the default service QoS of ROS 2
    /// ([`qos`]: reliable, volatile, keep-last 10). Call it inside [`block_on`](Self::block_on).
    pub fn client<Req, Resp>(
        &mut self,
        service: &str,
        pkg: &str,
        ty: &str,
    ) -> anyhow::Result<ros2_client::Client<Req, Resp>>
    where
        Req: ros2_client::Message + Clone + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let node = self.node.as_mut().expect("a joined observer");
        node.create_client::<Req, Resp>(
            ros2_client::ServiceMapping::Enhanced,
            &Name::parse(service).map_err(|e| anyhow!("service {service}: {e:?}"))?,
            &ros2_client::ServiceTypeName::new(pkg, ty),
            qos(),
            qos(),
        )
        .map_err(|e| anyhow!("client of {service}: {e:?}"))
    }

    /// Runs `f` on the observer's runtime (its timers) until it returns.
    pub fn block_on<F: std::future::Future>(&self, f: F) -> F::Output {
        self.rt.block_on(f)
    }

    /// Leaves the domain: stops the spinner, then drops the node and the participant (peers see it go instead
    /// of waiting for its lease to expire). Drop the readers first.
    pub fn leave(mut self) {
        if let Some(n) = &self.node {
            n.stop_spinner();
        }
        if let Some(spin) = self.spin.take() {
            self.rt.block_on(async {
                let _ = tokio::time::timeout(Duration::from_millis(500), spin).await;
            });
        }
        drop(self.node.take());
        drop(self.context.take());
        self.rt.shutdown_timeout(Duration::from_millis(200));
    }
}
