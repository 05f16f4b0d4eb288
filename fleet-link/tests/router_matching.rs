//! The patched router (vendor/zenoh/PATCHED.md) must route exactly as
//! upstream does: a message reaches every subscriber whose key expression
//! intersects its key and no other, while the tree holds many literal
//! siblings (robots) beside wildcard ones (the coordinator's subscriptions).

use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use zenoh::key_expr::KeyExpr;

fn free_endpoint() -> String {
    let port = std::net::TcpListener::bind("127.0.0.1:0").expect("a loopback port").local_addr().expect("its address").port();
    format!("tcp/127.0.0.1:{port}")
}

/// Subscriptions that sit at every level the patch touches: literal, `*`,
/// `**`, partial wildcards (`r1$*`, `$*7`), and verbatim chunks.
const PATTERNS: &[&str] = &[
    "shelf/s1/robot/r17/state",
    "shelf/*/robot/*/state",
    "shelf/s1/robot/*/state",
    "shelf/**",
    "shelf/s1/**/state",
    "**/state",
    "shelf/s1/robot/r1$*/state",
    "shelf/s1/robot/$*7/state",
    "shelf/*/robot/r17/**",
    "shelf/s2/robot/r17/state",
    "shelf/s1/@audit/r17",
    "shelf/s1/*/r17",
];

/// Keys published: literal robots among the siblings, one beyond them, a
/// verbatim chunk, and keys of other depths.
const KEYS: &[&str] = &[
    "shelf/s1/robot/r17/state",
    "shelf/s1/robot/r170/state",
    "shelf/s1/robot/r7/state",
    "shelf/s1/robot/x9/state",
    "shelf/s2/robot/r17/state",
    "shelf/s2/robot/r17/command",
    "shelf/s1/robot/r17",
    "shelf/s1/@audit/r17",
    "shelf/s1/audit/r17",
    "other/state",
    "shelf/s3/robot/new/state",
];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_message_reaches_exactly_the_subscriptions_it_intersects() {
    let endpoint = free_endpoint();
    let router = zenoh::open(fleet_link::router_config(std::slice::from_ref(&endpoint), 10_000, None).unwrap()).await.unwrap();
    let client =
        || async { zenoh::open(fleet_link::client_config(std::slice::from_ref(&endpoint), Some(Duration::from_secs(5)), None).unwrap()).await.unwrap() };
    let robots = client().await;
    let watcher = client().await;
    let publisher = client().await;

    // Literal siblings, as robots declare their command keys: the tree then
    // has hundreds of children at the robot level and at the store level.
    let mut siblings = Vec::new();
    for i in 0..300 {
        siblings.push(robots.declare_subscriber(format!("shelf/s1/robot/r{i}/command")).await.unwrap());
        siblings.push(robots.declare_subscriber(format!("shelf/store{i}/robot/r{i}/command")).await.unwrap());
    }

    let received: Arc<Mutex<BTreeSet<(String, String)>>> = Arc::default();
    let mut subscribers = Vec::new();
    for pattern in PATTERNS {
        let received = received.clone();
        let pattern_name = pattern.to_string();
        subscribers.push(
            watcher
                .declare_subscriber(*pattern)
                .callback(move |sample| {
                    received.lock().unwrap().insert((pattern_name.clone(), sample.key_expr().to_string()));
                })
                .await
                .unwrap(),
        );
    }
    // Declarations travel to the router before the first message does.
    tokio::time::sleep(Duration::from_millis(500)).await;
    for key in KEYS {
        publisher.put(*key, "x").await.unwrap();
    }

    let mut expected = BTreeSet::new();
    for pattern in PATTERNS {
        for key in KEYS {
            if KeyExpr::new(*pattern).unwrap().intersects(&KeyExpr::new(*key).unwrap()) {
                expected.insert((pattern.to_string(), key.to_string()));
            }
        }
    }
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    while received.lock().unwrap().len() < expected.len() && tokio::time::Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // A little longer, so that a delivery the router should not make shows.
    tokio::time::sleep(Duration::from_millis(200)).await;
    let received = received.lock().unwrap().clone();
    let missing: Vec<_> = expected.difference(&received).collect();
    let extra: Vec<_> = received.difference(&expected).collect();
    assert!(missing.is_empty() && extra.is_empty(), "missing {missing:?}, extra {extra:?}");
    assert!(expected.len() > 20, "the cases cover too little: {}", expected.len());

    drop(siblings);
    drop(subscribers);
    for session in [robots, watcher, publisher, router] {
        session.close().await.unwrap();
    }
}
