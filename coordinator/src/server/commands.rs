//! Commands to robots, sent without letting one robot hold up the others.
//!
//! Each robot has a small bounded queue, drained by a task of its own that
//! waits on that robot's link alone: a congested or stalled robot fills
//! its own queue, never the event loop. A command that finds its robot's
//! queue full is dropped and counted (`commands_dropped`). Dropping is safe
//! because the fleet makes every command good again: a lost assignment is
//! re-queued once the restart grace has passed, a cancel is repeated on
//! the robot's next state, pause and resume are repeated while the robot's
//! state disagrees, and a charge order every 10 s (see `fleet::robots` and
//! `fleet::dispatch`).
//!
//! The fleet prior goes out the same way: the loop hands over the newest
//! prior, a task publishes it, and a prior superseded before it was sent
//! is simply not sent.

use std::collections::HashMap;
use std::future::Future;
use std::sync::Arc;

use protocol::keys::{Channel, RobotKey, FLEET_PRIOR};
use protocol::messages::coordinator_to_client::{FleetPrior, Reply};
use protocol::wire;
use tokio::sync::mpsc::{self, error::TrySendError};
use zenoh::qos::{CongestionControl, Priority};

use crate::fleet::{Metrics, Outbound};

/// Commands waiting for one robot, at most. A robot is sent a handful of
/// commands per job; sixteen unsent means its link is stalled.
pub const COMMAND_QUEUE: usize = 16;

/// Where a robot's commands go: the fleet link, or a test's recorder.
pub(super) trait CommandSink: Clone + Send + Sync + 'static {
    /// Delivers `bytes` on `key`, waiting as long as that one link needs.
    fn deliver(&self, key: &str, bytes: Vec<u8>) -> impl Future<Output = Result<(), String>> + Send;
}

/// The fleet link as a command sink.
#[derive(Clone)]
pub(super) struct ZenohSink(pub zenoh::Session);

impl CommandSink for ZenohSink {
    async fn deliver(&self, key: &str, bytes: Vec<u8>) -> Result<(), String> {
        // Urgent and few: sent at once, not batched, ahead of bulk traffic.
        // Blocking waits on this robot's link only: the task is the robot's.
        let put = self.0.put(key, bytes).congestion_control(CongestionControl::Block).priority(Priority::InteractiveHigh).express(true);
        put.await.map_err(|e| e.to_string())
    }
}

/// One bounded queue and sender task per robot.
pub(super) struct CommandQueues<S: CommandSink> {
    sink: S,
    metrics: Arc<Metrics>,
    /// By command key; a robot's entry lives as long as the link.
    queues: HashMap<String, mpsc::Sender<Vec<u8>>>,
    /// The newest prior not yet published, for the prior's task.
    prior: tokio::sync::watch::Sender<Option<Arc<Vec<u8>>>>,
}

impl<S: CommandSink> CommandQueues<S> {
    /// Queues on `sink`; must be created inside a tokio runtime.
    pub fn new(sink: S, metrics: Arc<Metrics>) -> Self {
        let (prior, mut newest) = tokio::sync::watch::channel(None::<Arc<Vec<u8>>>);
        let prior_sink = sink.clone();
        tokio::spawn(async move {
            while newest.changed().await.is_ok() {
                let Some(bytes) = newest.borrow_and_update().clone() else { continue };
                if let Err(e) = prior_sink.deliver(FLEET_PRIOR, bytes.to_vec()).await {
                    tracing::warn!(error = %e, "prior not published");
                }
            }
        });
        CommandQueues { sink, metrics, queues: HashMap::new(), prior }
    }

    /// Queues each command on its robot's queue, never waiting.
    pub fn send(&mut self, outbound: Vec<Outbound>) {
        for Outbound { store, robot, command } in outbound {
            let key = RobotKey::new(&store, &robot, Channel::Command).to_string();
            let bytes = wire::encode(&command);
            let queue = self.queues.entry(key.clone()).or_insert_with(|| spawn_sender(self.sink.clone(), key.clone()));
            match queue.try_send(bytes) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    self.metrics.refuse(&self.metrics.commands_dropped, &key, "command queue full (the fleet repeats it)", &COMMAND_QUEUE);
                }
                Err(TrySendError::Closed(bytes)) => {
                    // The robot's task ended (it cannot, short of a panic):
                    // a new one takes the command.
                    let queue = spawn_sender(self.sink.clone(), key.clone());
                    let _ = queue.try_send(bytes);
                    self.queues.insert(key, queue);
                }
            }
        }
    }

    /// Publishes `prior` to every robot, replacing one not yet sent.
    pub fn publish_prior(&self, prior: FleetPrior) {
        self.prior.send_replace(Some(Arc::new(wire::encode(&Reply::Prior(prior)))));
    }

    /// Robots with a queue (for the tests).
    #[cfg(test)]
    fn robots(&self) -> usize {
        self.queues.len()
    }
}

/// The task that drains one robot's queue, in order.
fn spawn_sender<S: CommandSink>(sink: S, key: String) -> mpsc::Sender<Vec<u8>> {
    let (queue, mut commands) = mpsc::channel::<Vec<u8>>(COMMAND_QUEUE);
    tokio::spawn(async move {
        while let Some(bytes) = commands.recv().await {
            if let Err(e) = sink.deliver(&key, bytes).await {
                // The link closed (reopened or shutting down): the fleet
                // repeats what matters once the robot is back.
                tracing::debug!(%key, error = %e, "command not sent");
            }
        }
    });
    queue
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;
    use std::time::Duration;

    use protocol::messages::coordinator_to_robot::Command;

    use super::*;

    /// Records deliveries; the robot `stuck` never completes one.
    #[derive(Clone, Default)]
    struct Recorder {
        delivered: Arc<Mutex<Vec<String>>>,
        stuck: Option<String>,
    }

    impl CommandSink for Recorder {
        async fn deliver(&self, key: &str, _bytes: Vec<u8>) -> Result<(), String> {
            if self.stuck.as_deref().is_some_and(|s| key.contains(s)) {
                std::future::pending::<()>().await;
            }
            self.delivered.lock().unwrap().push(key.to_string());
            Ok(())
        }
    }

    fn command(robot: &str) -> Outbound {
        Outbound { store: "store-a".parse().unwrap(), robot: robot.parse().unwrap(), command: Command::Pause }
    }

    #[tokio::test]
    async fn a_stalled_robot_fills_its_own_queue_and_the_others_are_served() {
        let metrics = Arc::new(Metrics::default());
        let sink = Recorder { stuck: Some("fetch-1/".into()), ..Default::default() };
        let mut queues = CommandQueues::new(sink.clone(), metrics.clone());
        // Far more than a queue holds for the stalled robot, interleaved
        // with one command for each of 100 others.
        for i in 0..100 {
            queues.send(vec![command("fetch-1"), command(&format!("other-{i}"))]);
        }
        let served = async {
            while sink.delivered.lock().unwrap().len() < 100 {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        };
        tokio::time::timeout(Duration::from_secs(10), served).await.expect("the other robots got their commands");
        // One taken by the stalled task, COMMAND_QUEUE waiting, the rest
        // dropped and counted.
        let dropped = Metrics::get(&metrics.commands_dropped);
        assert!((100 - COMMAND_QUEUE as u64 - 1..=100 - COMMAND_QUEUE as u64).contains(&dropped), "dropped {dropped}");
        assert!(sink.delivered.lock().unwrap().iter().all(|k| !k.contains("fetch-1/")));
        assert_eq!(queues.robots(), 101);
    }

    #[tokio::test]
    async fn one_robots_commands_arrive_in_order() {
        #[derive(Clone, Default)]
        struct Ordered(Arc<Mutex<Vec<Vec<u8>>>>);
        impl CommandSink for Ordered {
            async fn deliver(&self, _key: &str, bytes: Vec<u8>) -> Result<(), String> {
                tokio::time::sleep(Duration::from_millis(1)).await;
                self.0.lock().unwrap().push(bytes);
                Ok(())
            }
        }
        let sink = Ordered::default();
        let mut queues = CommandQueues::new(sink.clone(), Arc::new(Metrics::default()));
        let sent: Vec<Command> = vec![Command::Pause, Command::Resume, Command::Charge, Command::Pause];
        for c in &sent {
            queues.send(vec![Outbound { command: c.clone(), ..command("fetch-1") }]);
        }
        tokio::time::timeout(Duration::from_secs(5), async {
            while sink.0.lock().unwrap().len() < sent.len() {
                tokio::time::sleep(Duration::from_millis(2)).await;
            }
        })
        .await
        .expect("all delivered");
        let got: Vec<Command> = sink.0.lock().unwrap().iter().map(|b| wire::decode(b).unwrap()).collect();
        assert_eq!(got, sent);
    }
}
