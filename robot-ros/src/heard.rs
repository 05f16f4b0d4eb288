//! What the driver's node hears from the robot: joint states, TF, the
//! head camera's cloud and the planning scene, each kept as its latest
//! message by a subscription; and whether the master still answers.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use roslibrust::ros1::NodeHandle;

use super::msgs::moveit_msgs::PlanningSceneWorld;
use super::msgs::sensor_msgs::{JointState, PointCloud2};
use super::msgs::tf2_msgs::TFMessage;
use super::names;
use super::tf::TfBuffer;
use super::time::ros_time_to_secs;
use super::RosError;

/// What the node has heard, kept by its subscriptions.
#[derive(Default)]
pub(super) struct Heard {
    pub joints: HashMap<String, f64>,
    pub joints_stamp_s: f64,
    pub cloud: Option<Arc<PointCloud2>>,
    pub tf: TfBuffer,
    pub world: Option<(f64, Arc<PlanningSceneWorld>)>,
    /// Why the master is taken for gone, if it is.
    pub master_down: Option<String>,
    /// Messages that did not decode.
    pub malformed: u64,
}

pub(super) type Shared = Arc<Mutex<Heard>>;

pub(super) fn lock(heard: &Shared) -> std::sync::MutexGuard<'_, Heard> {
    heard.lock().unwrap_or_else(|p| p.into_inner())
}

/// Subscribes to `topic` and records each message in what was heard;
/// one that does not decode, or that `record` finds inconsistent, is
/// counted as malformed.
async fn record_each<T: roslibrust::RosMessageType + Send + 'static>(
    nh: &NodeHandle,
    topic: &str,
    queue: usize,
    heard: &Shared,
    record: impl Fn(&mut Heard, T) -> bool + Send + 'static,
) -> Result<(), RosError> {
    let mut sub = nh.subscribe::<T>(topic, queue).await.map_err(|e| RosError::Node(format!("{topic}: {e}")))?;
    let heard = Arc::clone(heard);
    tokio::spawn(async move {
        while let Some(message) = sub.next().await {
            let mut heard = lock(&heard);
            let recorded = match message {
                Ok(m) => record(&mut heard, m),
                Err(_) => false,
            };
            if !recorded {
                heard.malformed += 1;
            }
        }
    });
    Ok(())
}

/// Subscribes to the robot's state: joints, TF, the camera and the
/// planning scene.
pub(super) async fn listen(nh: &NodeHandle, heard: &Shared) -> Result<(), RosError> {
    record_each(nh, names::JOINT_STATES_TOPIC, 50, heard, |heard, m: JointState| {
        if m.name.len() != m.position.len() {
            return false;
        }
        heard.joints_stamp_s = heard.joints_stamp_s.max(ros_time_to_secs(&m.header.stamp));
        heard.joints.extend(m.name.into_iter().zip(m.position));
        true
    })
    .await?;
    for (topic, is_static) in [(names::TF_TOPIC, false), (names::TF_STATIC_TOPIC, true)] {
        record_each(nh, topic, 100, heard, move |heard, m: TFMessage| {
            m.transforms.iter().for_each(|t| heard.tf.insert(t, is_static));
            true
        })
        .await?;
    }
    record_each(nh, names::CLOUD_TOPIC, 2, heard, |heard, m: PointCloud2| {
        heard.cloud = Some(Arc::new(m));
        true
    })
    .await?;
    record_each(nh, names::PLANNING_SCENE_WORLD_TOPIC, 10, heard, |heard, m: PlanningSceneWorld| {
        heard.world = Some((ros_time_to_secs(&m.octomap.header.stamp), Arc::new(m)));
        true
    })
    .await
}

/// Asks the master for its pid every second (XML-RPC `getPid`); two
/// failures in a row mark it gone.
pub(super) async fn watch_master(uri: String, node: String, timeout: Duration, heard: Shared) {
    let mut failures = 0;
    loop {
        tokio::time::sleep(Duration::from_secs(1)).await;
        match tokio::time::timeout(timeout, super::master::get_pid(&uri, &node)).await {
            Ok(Ok(_)) => {
                failures = 0;
                lock(&heard).master_down = None;
            }
            outcome => {
                failures += 1;
                if failures >= 2 {
                    let why = match outcome {
                        Ok(Err(e)) => format!("the ROS master at {uri} does not answer: {e}"),
                        _ => format!("the ROS master at {uri} did not answer within {timeout:?}"),
                    };
                    lock(&heard).master_down = Some(why);
                }
            }
        }
    }
}
