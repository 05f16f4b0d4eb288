//! Teaching sessions opened from the dashboard, forwarded to robots.
//!
//! The robot hosts the session (`robot_agent::teaching`); the coordinator
//! only remembers which robot holds which session, for what product and
//! shelf, and sends each step as a query to the robot's `teach` key. On
//! confirmation the coordinator turns the robot's goal into a new program
//! version, so it lands in the library and reaches the fleet like any other.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use protocol::keys::{Channel, RobotKey};
use protocol::messages::coordinator_to_robot::TeachRequest;
use protocol::messages::robot_to_coordinator::TeachReply;
use protocol::{wire, Action, Product, RobotId, ShelfGeometry, StoreId, TimestampMs};

/// Sessions the coordinator tracks at once (over all robots).
pub const MAX_TRACKED: usize = 256;

/// What the coordinator knows of one session.
#[derive(Debug, Clone)]
pub struct TeachMeta {
    pub robot: RobotId,
    pub store: StoreId,
    pub product: Product,
    pub shelf: ShelfGeometry,
    pub started_ms: TimestampMs,
}

/// Why a step could not reach the robot or its answer was unusable.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkError {
    /// No Zenoh link (an HTTP app built without one).
    NoLink,
    /// The robot did not answer in time (offline, or no teach queryable).
    NoAnswer(String),
    /// The robot's answer did not decode.
    BadAnswer(String),
}

impl std::fmt::Display for LinkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkError::NoLink => write!(f, "this coordinator has no link to robots"),
            LinkError::NoAnswer(why) => write!(f, "the robot did not answer: {why}"),
            LinkError::BadAnswer(why) => write!(f, "the robot's answer was malformed: {why}"),
        }
    }
}

/// The sessions and the link that reaches robots.
pub struct Teaching {
    link: Option<zenoh::Session>,
    timeout: Duration,
    sessions: Mutex<HashMap<u64, TeachMeta>>,
    next: AtomicU64,
}

impl Teaching {
    /// `link`: the coordinator's Zenoh session (`None`: teaching answers
    /// "no link", for an app tested without robots).
    pub fn new(link: Option<zenoh::Session>, timeout: Duration) -> Self {
        // Ids start from the clock so a restarted coordinator does not reuse
        // ids robots still hold sessions under.
        Teaching { link, timeout, sessions: Mutex::new(HashMap::new()), next: AtomicU64::new(protocol::now_us()) }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<u64, TeachMeta>> {
        self.sessions.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Reserves a new session id for `meta`. With [`MAX_TRACKED`] open, the
    /// oldest is forgotten: its tab was most likely abandoned.
    pub fn open(&self, meta: TeachMeta) -> u64 {
        let mut sessions = self.lock();
        if sessions.len() >= MAX_TRACKED {
            if let Some(oldest) = sessions.iter().min_by_key(|(_, m)| m.started_ms).map(|(id, _)| *id) {
                sessions.remove(&oldest);
            }
        }
        let id = self.next.fetch_add(1, Ordering::Relaxed);
        sessions.insert(id, meta);
        id
    }

    pub fn get(&self, session: u64) -> Option<TeachMeta> {
        self.lock().get(&session).cloned()
    }

    pub fn forget(&self, session: u64) {
        self.lock().remove(&session);
    }

    /// Sends `request` to the robot of `meta` and waits for its answer.
    pub async fn send(&self, meta: &TeachMeta, request: &TeachRequest) -> Result<TeachReply, LinkError> {
        let link = self.link.as_ref().ok_or(LinkError::NoLink)?;
        let key = RobotKey::new(&meta.store, &meta.robot, Channel::Teach).to_string();
        let replies = link
            .get(&key)
            .payload(wire::encode(request))
            .timeout(self.timeout)
            .await
            .map_err(|e| LinkError::NoAnswer(e.to_string()))?;
        let reply = tokio::time::timeout(self.timeout + Duration::from_millis(200), replies.recv_async())
            .await
            .map_err(|_| LinkError::NoAnswer(format!("no reply within {} ms", self.timeout.as_millis())))?
            .map_err(|_| LinkError::NoAnswer("no teaching session host on that robot".into()))?;
        let sample = reply.into_result().map_err(|_| LinkError::BadAnswer("an error reply".into()))?;
        wire::decode_valid::<TeachReply>(&sample.payload().to_bytes()).map_err(|e| LinkError::BadAnswer(e.to_string()))
    }
}

/// The fleet's standard actions for `product` toward `goal`, demonstrated
/// once and reused by programs taught from the dashboard (which teaches
/// arrangements, not motions): pick from the station, place from the front
/// (from the top for soft packs), and where the goal has columns, place
/// short of the left neighbour and push against it. A taught revision of a
/// program keeps that program's own actions.
pub fn standard_actions(product: &Product, goal: &protocol::Arrangement) -> Vec<Action> {
    robot_agent::motion::actions::standard_actions(product, goal, product.shape == protocol::Shape::SoftPack, goal.columns > 1, goal.layout == protocol::Layout::OffGrid)
}
