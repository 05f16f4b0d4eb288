//! Teaching sessions opened from the dashboard, forwarded to robots.
//!
//! The robot hosts the session (`robot_agent::teaching`); the coordinator
//! only remembers which robot holds which session, for what product and
//! shelf, and sends each step as a query to the robot's `teach` key. On
//! confirmation the robot answers with the goal and the actions it performs
//! it with; the fleet stores them as a program version
//! (`Request::StoreTaught`), so it lands in the library and reaches the
//! fleet like any other.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use fleet_link::LinkError;
use protocol::keys::{Channel, RobotKey};
use protocol::messages::coordinator_to_robot::TeachRequest;
use protocol::messages::robot_to_coordinator::TeachReply;
use protocol::{wire, Product, RobotId, ShelfGeometry, StoreId, TimestampMs};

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

/// The sessions and the link that reaches robots.
pub struct Teaching {
    /// The link to robots; replaced when the coordinator reopens it.
    link: std::sync::RwLock<Option<zenoh::Session>>,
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
        Teaching { link: std::sync::RwLock::new(link), timeout, sessions: Mutex::new(HashMap::new()), next: AtomicU64::new(protocol::now_us()) }
    }

    /// The session to send steps on from now on.
    pub fn set_link(&self, link: Option<zenoh::Session>) {
        *self.link.write().unwrap_or_else(|p| p.into_inner()) = link;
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
        self.send_with_timeout(meta, request, self.timeout).await
    }

    /// [`Self::send`], waiting at least `timeout` (a confirmation plans
    /// every slot on the robot first).
    pub async fn send_with_timeout(&self, meta: &TeachMeta, request: &TeachRequest, timeout: Duration) -> Result<TeachReply, LinkError> {
        let timeout = timeout.max(self.timeout);
        let link = self.link.read().unwrap_or_else(|p| p.into_inner()).clone();
        let link = link.ok_or_else(|| LinkError::NoResponder("this coordinator has no link to robots".into()))?;
        let key = RobotKey::new(&meta.store, &meta.robot, Channel::Teach).to_string();
        fleet_link::query::<TeachReply>(&link, &key, wire::encode(request), timeout).await
    }
}
