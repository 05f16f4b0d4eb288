//! The coordinator's router session and everything declared on it. The
//! session is reopened, with a new access control, when a link member is
//! enrolled or revoked (Zenoh reads access control only when a session
//! opens); members reconnect on their own.

use protocol::keys::{Channel, COORDINATOR_API};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::query::{Query, Queryable};
use zenoh::sample::Sample;

use crate::config::CoordinatorConfig;
use crate::error::CoordinatorError;
use crate::security::Security;

pub(super) struct Link {
    pub session: zenoh::Session,
    pub states: Subscriber<FifoChannelHandler<Sample>>,
    pub events: Subscriber<FifoChannelHandler<Sample>>,
    pub alive: Subscriber<FifoChannelHandler<Sample>>,
    /// Operator tools' requests.
    pub api: Queryable<FifoChannelHandler<Query>>,
    /// Each robot's own requests, on its key.
    pub robot_api: Queryable<FifoChannelHandler<Query>>,
    /// Job reports, delivered as queries so that each is acknowledged.
    pub reports: Queryable<FifoChannelHandler<Query>>,
}

impl Link {
    /// Opens the router session on `config`'s endpoints with `security`'s
    /// TLS and access control, and declares the coordinator's keys.
    pub async fn open(config: &CoordinatorConfig, security: &Security) -> Result<Self, CoordinatorError> {
        let parts = security.router_security(protocol::now_ms())?;
        let router = parts.as_ref().map(|p| p.borrow());
        let session = zenoh::open(config.zenoh_config(router.as_ref())?).await?;
        Ok(Link {
            states: session.declare_subscriber(Channel::State.all_robots()).await?,
            events: session.declare_subscriber(Channel::Event.all_robots()).await?,
            alive: session.liveliness().declare_subscriber(Channel::Alive.all_robots()).history(true).await?,
            api: session.declare_queryable(COORDINATOR_API).await?,
            robot_api: session.declare_queryable(Channel::Api.all_robots()).await?,
            reports: session.declare_queryable(Channel::Event.all_robots()).await?,
            session,
        })
    }

    pub async fn close(self) {
        let session = self.session.clone();
        drop(self);
        let _ = session.close().await;
    }
}
