//! ROS 1 actions (actionlib's wire protocol) over roslibrust topics: a
//! client that sends one goal and waits for its result, and a server that
//! runs one goal at a time. An action `ns` is five topics: `ns/goal`,
//! `ns/cancel` and, from the server, `ns/status`, `ns/feedback`,
//! `ns/result` (actionlib's `ActionClient`/`SimpleActionServer` speak the
//! same).
//!
//! The client republishes its goal until the server lists it in a status
//! message: a goal published before the server's subscription connects
//! would otherwise be lost (actionlib waits for the connection; roslibrust
//! does not expose it). The server ignores a goal id it already has.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use roslibrust::codegen::integral_types::Time;
use roslibrust::ros1::{NodeHandle, Publisher};
use roslibrust::RosMessageType;
use tokio::sync::{broadcast, watch};

use super::msgs::actionlib_msgs::{GoalID, GoalStatus, GoalStatusArray};
use super::msgs::control_msgs as control;
use super::msgs::move_base_msgs as nav;
use super::msgs::std_msgs::Header;
use super::time::{now_stamp, ros_time_to_secs};
use super::RosError;

/// The actionlib goal states (`actionlib_msgs/GoalStatus`).
pub mod status {
    pub const PENDING: u8 = 0;
    pub const ACTIVE: u8 = 1;
    pub const PREEMPTED: u8 = 2;
    pub const SUCCEEDED: u8 = 3;
    pub const ABORTED: u8 = 4;
    pub const REJECTED: u8 = 5;
    pub const RECALLED: u8 = 8;

    /// A state's name, for error messages.
    pub fn name(state: u8) -> &'static str {
        match state {
            PENDING => "pending",
            ACTIVE => "active",
            PREEMPTED => "preempted",
            SUCCEEDED => "succeeded",
            ABORTED => "aborted",
            REJECTED => "rejected",
            RECALLED => "recalled",
            _ => "lost",
        }
    }

    /// Whether the goal is over.
    pub fn terminal(state: u8) -> bool {
        matches!(state, PREEMPTED | SUCCEEDED | ABORTED | REJECTED | RECALLED | 9)
    }
}

/// One action type: its goal, result and feedback, and the wrapped
/// messages actionlib puts on the wire.
pub trait Action: Send + Sync + 'static {
    type Goal: RosMessageType + Clone + Send + Sync;
    type Result: RosMessageType + Clone + Default + Send + Sync;
    type Feedback: RosMessageType + Clone + Default + Send + Sync;
    type ActionGoal: RosMessageType + Send + Sync;
    type ActionResult: RosMessageType + Clone + Send + Sync;
    type ActionFeedback: RosMessageType + Send + Sync;
    fn wrap_goal(header: Header, id: GoalID, goal: Self::Goal) -> Self::ActionGoal;
    fn unwrap_goal(message: Self::ActionGoal) -> (GoalID, Self::Goal);
    fn wrap_result(header: Header, status: GoalStatus, result: Self::Result) -> Self::ActionResult;
    fn unwrap_result(message: Self::ActionResult) -> (Header, GoalStatus, Self::Result);
    fn wrap_feedback(header: Header, status: GoalStatus, feedback: Self::Feedback) -> Self::ActionFeedback;
}

macro_rules! action {
    ($name:ident, $module:ident, $goal:ident, $result:ident, $feedback:ident, $agoal:ident, $aresult:ident, $afeedback:ident) => {
        pub struct $name;
        impl Action for $name {
            type Goal = $module::$goal;
            type Result = $module::$result;
            type Feedback = $module::$feedback;
            type ActionGoal = $module::$agoal;
            type ActionResult = $module::$aresult;
            type ActionFeedback = $module::$afeedback;
            fn wrap_goal(header: Header, goal_id: GoalID, goal: Self::Goal) -> Self::ActionGoal {
                $module::$agoal { header, goal_id, goal }
            }
            fn unwrap_goal(message: Self::ActionGoal) -> (GoalID, Self::Goal) {
                (message.goal_id, message.goal)
            }
            fn wrap_result(header: Header, status: GoalStatus, result: Self::Result) -> Self::ActionResult {
                $module::$aresult { header, status, result }
            }
            fn unwrap_result(message: Self::ActionResult) -> (Header, GoalStatus, Self::Result) {
                (message.header, message.status, message.result)
            }
            fn wrap_feedback(header: Header, status: GoalStatus, feedback: Self::Feedback) -> Self::ActionFeedback {
                $module::$afeedback { header, status, feedback }
            }
        }
    };
}

action!(
    FollowJointTrajectory,
    control,
    FollowJointTrajectoryGoal,
    FollowJointTrajectoryResult,
    FollowJointTrajectoryFeedback,
    FollowJointTrajectoryActionGoal,
    FollowJointTrajectoryActionResult,
    FollowJointTrajectoryActionFeedback
);
action!(
    GripperCommand,
    control,
    GripperCommandGoal,
    GripperCommandResult,
    GripperCommandFeedback,
    GripperCommandActionGoal,
    GripperCommandActionResult,
    GripperCommandActionFeedback
);
action!(PointHead, control, PointHeadGoal, PointHeadResult, PointHeadFeedback, PointHeadActionGoal, PointHeadActionResult, PointHeadActionFeedback);
action!(MoveBase, nav, MoveBaseGoal, MoveBaseResult, MoveBaseFeedback, MoveBaseActionGoal, MoveBaseActionResult, MoveBaseActionFeedback);

/// A goal's end: its final state, the server's text, its result and when
/// the server finished it (the result's stamp, seconds since the epoch).
#[derive(Debug, Clone)]
pub struct Outcome<R> {
    pub state: u8,
    pub text: String,
    pub result: R,
    pub stamp_s: f64,
}

/// The client side of one action.
pub struct ActionClient<A: Action> {
    ns: String,
    node: String,
    goal: Publisher<A::ActionGoal>,
    cancel: Publisher<GoalID>,
    results: broadcast::Sender<A::ActionResult>,
    /// The goal ids in the server's last status message (`None` before
    /// the first: the server is not connected yet).
    listed: watch::Receiver<Option<Vec<String>>>,
    next_id: AtomicU64,
    _tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl<A: Action> ActionClient<A> {
    /// Connects to the action server at `ns`.
    pub async fn new(nh: &NodeHandle, node: &str, ns: &str) -> Result<Self, RosError> {
        let goal = nh.advertise::<A::ActionGoal>(&format!("{ns}/goal"), 10, false).await.map_err(|e| RosError::Node(format!("{ns}/goal: {e}")))?;
        let cancel = nh.advertise::<GoalID>(&format!("{ns}/cancel"), 10, false).await.map_err(|e| RosError::Node(format!("{ns}/cancel: {e}")))?;
        let mut result_sub = nh.subscribe::<A::ActionResult>(&format!("{ns}/result"), 10).await.map_err(|e| RosError::Node(format!("{ns}/result: {e}")))?;
        let mut status_sub = nh.subscribe::<GoalStatusArray>(&format!("{ns}/status"), 10).await.map_err(|e| RosError::Node(format!("{ns}/status: {e}")))?;
        let (results, _) = broadcast::channel(16);
        let (listed_tx, listed) = watch::channel(None);
        let sender = results.clone();
        let result_task = tokio::spawn(async move {
            while let Some(message) = result_sub.next().await {
                match message {
                    Ok(message) => {
                        let _ = sender.send(message);
                    }
                    Err(e) => tracing::warn!(error = %e, "an action result that does not decode"),
                }
            }
        });
        let status_task = tokio::spawn(async move {
            while let Some(message) = status_sub.next().await {
                if let Ok(message) = message {
                    let _ = listed_tx.send(Some(message.status_list.into_iter().map(|s| s.goal_id.id).collect()));
                }
            }
        });
        Ok(ActionClient {
            ns: ns.to_owned(),
            node: node.to_owned(),
            goal,
            cancel,
            results,
            listed,
            next_id: AtomicU64::new(1),
            _tasks: vec![result_task, status_task],
        })
    }

    pub fn ns(&self) -> &str {
        &self.ns
    }

    /// Waits up to `timeout` for the server's first status message.
    pub async fn wait_for_server(&self, timeout: Duration) -> bool {
        let mut listed = self.listed.clone();
        tokio::time::timeout(timeout, listed.wait_for(|l| l.is_some())).await.is_ok_and(|r| r.is_ok())
    }

    /// Sends `goal` and waits for its result. Past `timeout` the goal is
    /// cancelled and the call fails; so it does when the server never
    /// lists the goal (no server, or one that does not answer).
    pub async fn call(&self, goal: A::Goal, timeout: Duration) -> Result<Outcome<A::Result>, RosError> {
        let stamp = now_stamp();
        let id = format!("{}-{}-{}.{:09}", self.node, self.next_id.fetch_add(1, Ordering::Relaxed), stamp.secs, stamp.nsecs);
        let goal_id = GoalID { stamp: stamp.clone(), id: id.clone() };
        let message = A::wrap_goal(Header { seq: 0, stamp, frame_id: String::new() }, goal_id.clone(), goal);
        let mut results = self.results.subscribe();
        let mut listed = self.listed.clone();
        let started = Instant::now();
        let deadline = tokio::time::Instant::now() + timeout;
        // The server's status arriving shows our subscriptions to it (the
        // result's among them) are connected: a result sent before that
        // would be lost.
        if tokio::time::timeout_at(deadline, listed.wait_for(|l| l.is_some())).await.is_err() {
            return Err(RosError::Timeout { what: format!("{}: no action server (no status heard)", self.ns), after: started.elapsed() });
        }
        self.goal.publish(&message).await.map_err(|e| RosError::Node(format!("{}/goal: {e}", self.ns)))?;
        let mut seen = false;
        let mut republish = tokio::time::interval(Duration::from_millis(250));
        republish.tick().await;
        loop {
            tokio::select! {
                received = results.recv() => match received {
                    Ok(result) => {
                        let (header, status, result) = A::unwrap_result(result);
                        if status.goal_id.id == id {
                            return Ok(Outcome { state: status.status, text: status.text, result, stamp_s: ros_time_to_secs(&header.stamp) });
                        }
                    }
                    Err(broadcast::error::RecvError::Lagged(_)) => continue,
                    Err(broadcast::error::RecvError::Closed) => return Err(RosError::Node(format!("{}: the result subscription closed", self.ns))),
                },
                changed = listed.changed() => {
                    if changed.is_ok() && listed.borrow().as_ref().is_some_and(|l| l.iter().any(|g| g == &id)) {
                        seen = true;
                    }
                },
                _ = republish.tick(), if !seen => {
                    self.goal.publish(&message).await.map_err(|e| RosError::Node(format!("{}/goal: {e}", self.ns)))?;
                },
                _ = tokio::time::sleep_until(deadline) => {
                    let _ = self.cancel.publish(&goal_id).await;
                    let what = if seen { "did not finish the goal" } else { "never took the goal (is its controller running?)" };
                    return Err(RosError::Timeout { what: format!("{} {what}", self.ns), after: started.elapsed() });
                },
            }
        }
    }
}

/// What a server's handler gets with each goal.
pub struct GoalHandle {
    /// Turns true when the client cancels the goal.
    pub cancelled: watch::Receiver<bool>,
}

/// A server's answer to one goal: its final state, text and result.
pub struct Finished<R> {
    pub state: u8,
    pub text: String,
    pub result: R,
    /// The result's stamp: when the robot's state (joints, TF, planning
    /// scene) published with this stamp shows the goal's effect. `None`:
    /// now.
    pub stamp: Option<Time>,
}

/// A goal the server has: its status, and when it ended.
type KnownGoal = (GoalStatus, Option<Instant>);

/// Serves action `ns`: runs `handler` on each goal, one at a time, and
/// publishes status (5 Hz), feedback and results. Returns when the node
/// shuts down.
pub async fn serve<A, F, Fut>(nh: NodeHandle, ns: String, mut handler: F) -> Result<(), RosError>
where
    A: Action,
    F: FnMut(A::Goal, GoalHandle) -> Fut + Send + 'static,
    Fut: std::future::Future<Output = Finished<A::Result>> + Send,
{
    let node_err = |topic: &str, e: String| RosError::Node(format!("{ns}/{topic}: {e}"));
    let status_pub = nh.advertise::<GoalStatusArray>(&format!("{ns}/status"), 10, false).await.map_err(|e| node_err("status", e.to_string()))?;
    let result_pub = nh.advertise::<A::ActionResult>(&format!("{ns}/result"), 10, false).await.map_err(|e| node_err("result", e.to_string()))?;
    let _feedback_pub = nh.advertise::<A::ActionFeedback>(&format!("{ns}/feedback"), 10, false).await.map_err(|e| node_err("feedback", e.to_string()))?;
    let mut goals = nh.subscribe::<A::ActionGoal>(&format!("{ns}/goal"), 10).await.map_err(|e| node_err("goal", e.to_string()))?;
    let mut cancels = nh.subscribe::<GoalID>(&format!("{ns}/cancel"), 10).await.map_err(|e| node_err("cancel", e.to_string()))?;
    // The goals known: (status, when it ended) — kept for a few seconds
    // after the end, as actionlib does, so late status readers see them.
    let known: Arc<Mutex<Vec<KnownGoal>>> = Arc::new(Mutex::new(Vec::new()));
    let status_known = Arc::clone(&known);
    let status_task = tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_millis(200));
        loop {
            tick.tick().await;
            let list = {
                let mut known = status_known.lock().unwrap_or_else(|p| p.into_inner());
                known.retain(|(_, ended)| ended.is_none_or(|t| t.elapsed() < Duration::from_secs(5)));
                known.iter().map(|(s, _)| s.clone()).collect()
            };
            if status_pub.publish(&GoalStatusArray { header: Header { seq: 0, stamp: now_stamp(), frame_id: String::new() }, status_list: list }).await.is_err()
            {
                return;
            }
        }
    });
    let (cancel_tx, _) = watch::channel::<Option<String>>(None);
    let cancel_tx = Arc::new(cancel_tx);
    let cancel_sender = Arc::clone(&cancel_tx);
    let cancel_task = tokio::spawn(async move {
        while let Some(message) = cancels.next().await {
            if let Ok(id) = message {
                let _ = cancel_sender.send(Some(id.id));
            }
        }
    });
    let set_state = |id: &str, state: u8, text: &str| {
        let mut known = known.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(entry) = known.iter_mut().find(|(s, _)| s.goal_id.id == id) {
            entry.0.status = state;
            entry.0.text = text.to_owned();
            if status::terminal(state) {
                entry.1 = Some(Instant::now());
            }
        }
    };
    while let Some(message) = goals.next().await {
        let Ok(message) = message else {
            tracing::warn!(action = %ns, "a goal that does not decode");
            continue;
        };
        let (goal_id, goal) = A::unwrap_goal(message);
        {
            let mut known = known.lock().unwrap_or_else(|p| p.into_inner());
            if known.iter().any(|(s, _)| s.goal_id.id == goal_id.id) {
                continue; // a republished goal
            }
            known.push((GoalStatus { goal_id: goal_id.clone(), status: status::ACTIVE, text: String::new() }, None));
        }
        let (cancelled_tx, cancelled) = watch::channel(false);
        let mut cancel_rx = cancel_tx.subscribe();
        let id = goal_id.id.clone();
        let watcher = tokio::spawn(async move {
            while cancel_rx.changed().await.is_ok() {
                let wanted = cancel_rx.borrow().clone();
                // An empty id cancels every goal (actionlib's convention).
                if wanted.as_deref().is_some_and(|w| w.is_empty() || w == id) {
                    let _ = cancelled_tx.send(true);
                    return;
                }
            }
        });
        let finished = handler(goal, GoalHandle { cancelled }).await;
        watcher.abort();
        set_state(&goal_id.id, finished.state, &finished.text);
        let status = GoalStatus { goal_id, status: finished.state, text: finished.text };
        let header = Header { seq: 0, stamp: finished.stamp.unwrap_or_else(now_stamp), frame_id: String::new() };
        if result_pub.publish(&A::wrap_result(header, status, finished.result)).await.is_err() {
            break;
        }
    }
    status_task.abort();
    cancel_task.abort();
    Ok(())
}
