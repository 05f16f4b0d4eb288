//! The HTTP API through `app()`, without a socket: every route with good
//! and bad input.

mod https;
mod metrics;
mod monitoring;
mod shapes;

use super::*;
use axum::body::Body;
use axum::http::{Method, Request as HttpRequest, StatusCode};
use tower::ServiceExt;

/// The app and the bearer token its requests carry.
struct Api {
    app: axum::Router,
    token: Option<String>,
}

impl Api {
    fn as_(&self, token: Option<&str>) -> Api {
        Api { app: self.app.clone(), token: token.map(str::to_string) }
    }
}

async fn send(api: &Api, method: Method, uri: &str, body: Option<String>) -> (StatusCode, serde_json::Value) {
    let app = &api.app;
    let mut builder = HttpRequest::builder().method(method).uri(uri);
    if let Some(token) = &api.token {
        builder = builder.header("authorization", format!("Bearer {token}"));
    }
    if body.is_some() {
        builder = builder.header("content-type", "application/json");
    }
    let request = builder.body(body.map(Body::from).unwrap_or_else(Body::empty)).unwrap();
    let response = within(10, uri, app.clone().oneshot(request)).await.unwrap();
    let status = response.status();
    let bytes = axum::body::to_bytes(response.into_body(), 16 << 20).await.unwrap();
    let value = serde_json::from_slice(&bytes).unwrap_or_else(|_| serde_json::Value::String(String::from_utf8_lossy(&bytes).into_owned()));
    (status, value)
}

fn spec_json(store: &str, program: &str) -> String {
    let mut s = spec(store, &cans_program(), Quantity::Items(2), 3);
    s.program = ProgramId::new(program).unwrap();
    serde_json::to_string(&s).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_route_answers_good_and_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let app = Api { app: coordinator.app(), token: Some(issue_token(&coordinator, "test-admin", Role::Admin).await) };
    let world = SimWorld::new();

    // Programs: import a bundle, list, one, versions, export; bad input.
    let bundle = coordinator::bundle::ProgramBundle::new(fleet_demo::sample_programs()).to_json();
    let (status, body) = send(&app, Method::POST, "/api/programs/import", Some(bundle.clone())).await;
    assert_eq!((status, body), (StatusCode::OK, serde_json::json!({ "stored": 2, "unchanged": 0 })));
    let (status, body) = send(&app, Method::POST, "/api/programs/import", Some("{nope".into())).await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{body}");
    assert!(body["error"].as_str().unwrap().contains("not a program bundle"));
    let (status, body) = send(&app, Method::GET, "/api/programs", None).await;
    assert_eq!((status, body.as_array().unwrap().len()), (StatusCode::OK, 2));
    let (_, body) = send(&app, Method::GET, "/api/programs?product=CEREAL", None).await;
    assert_eq!(body.as_array().unwrap().len(), 1);
    assert_eq!(send(&app, Method::GET, "/api/programs?store=store-a", None).await.0, StatusCode::BAD_REQUEST);
    let (status, body) = send(&app, Method::GET, "/api/programs/tin-cans", None).await;
    assert_eq!((status, body["version"].clone()), (StatusCode::OK, serde_json::json!(1)));
    assert_eq!(send(&app, Method::GET, "/api/programs/tin-cans?version=9", None).await.0, StatusCode::NOT_FOUND);
    assert_eq!(send(&app, Method::GET, "/api/programs/tin-cans?version=zero", None).await.0, StatusCode::BAD_REQUEST);
    assert_eq!(send(&app, Method::GET, "/api/programs/no-such", None).await.0, StatusCode::NOT_FOUND);
    assert_eq!(send(&app, Method::GET, "/api/programs/bad%2Fid", None).await.0, StatusCode::BAD_REQUEST);
    let (status, body) = send(&app, Method::GET, "/api/programs/cereal-boxes/versions", None).await;
    assert_eq!((status, body.as_array().unwrap().len()), (StatusCode::OK, 1));
    let (status, body) = send(&app, Method::GET, "/api/programs/export", None).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(body["programs"].as_array().unwrap().len(), 2);

    // Jobs: submit (201), bad JSON (400), unknown program (404), list with filters, one, cancel twice (409).
    let (status, body) = send(&app, Method::POST, "/api/jobs", Some(spec_json("store-a", "tin-cans"))).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let first = body["job"].as_str().unwrap().to_string();
    let (status, body) = send(&app, Method::POST, "/api/jobs", Some("{\"store\": 1}".into())).await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{body}");
    assert!(body["error"].as_str().unwrap().contains("invalid JSON body"));
    assert_eq!(send(&app, Method::POST, "/api/jobs", Some(spec_json("store-a", "nope"))).await.0, StatusCode::NOT_FOUND);
    let mut invalid: serde_json::Value = serde_json::from_str(&spec_json("store-a", "tin-cans")).unwrap();
    invalid["priority"] = serde_json::json!(12);
    let (status, body) = send(&app, Method::POST, "/api/jobs", Some(invalid.to_string())).await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{body}");
    let (status, body) = send(&app, Method::POST, "/api/jobs", Some(spec_json("store-b", "cereal-boxes"))).await;
    assert_eq!(status, StatusCode::CREATED);
    let second = body["job"].as_str().unwrap().to_string();
    let (_, body) = send(&app, Method::GET, "/api/jobs?store=store-b", None).await;
    assert_eq!(body["total"], 1);
    assert_eq!(body["jobs"][0]["job"]["id"], second.as_str());
    let (_, body) = send(&app, Method::GET, "/api/jobs?state=queued&limit=1", None).await;
    assert_eq!((body["total"].clone(), body["jobs"].as_array().unwrap().len()), (serde_json::json!(2), 1));
    assert_eq!(send(&app, Method::GET, "/api/jobs?limit=0", None).await.0, StatusCode::BAD_REQUEST);
    assert_eq!(send(&app, Method::GET, "/api/jobs?offset=-1", None).await.0, StatusCode::BAD_REQUEST);
    let (status, body) = send(&app, Method::GET, &format!("/api/jobs/{second}"), None).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(body["waiting"], "no robot in store store-b");
    // Programs addressed by shelf: the one run at the second job's location.
    let shelf = &body["job"]["shelf"];
    let uri = format!("/api/programs?store=store-b&aisle={}&bay={}&board={}", shelf["aisle"], shelf["bay"], shelf["board"]);
    let (status, at_shelf) = send(&app, Method::GET, &uri, None).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(at_shelf.as_array().unwrap().iter().map(|p| p["id"].as_str().unwrap()).collect::<Vec<_>>(), ["cereal-boxes"]);
    assert_eq!(send(&app, Method::GET, "/api/jobs/job-999999", None).await.0, StatusCode::NOT_FOUND);
    assert_eq!(send(&app, Method::POST, &format!("/api/jobs/{second}/cancel"), None).await.0, StatusCode::OK);
    assert_eq!(send(&app, Method::POST, &format!("/api/jobs/{second}/cancel"), None).await.0, StatusCode::CONFLICT);

    // Robots: a real agent completes the first job; list, one, pause, resume, unknown.
    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, PER_ITEM, &world);
    within(20, "job done over http", async {
        loop {
            let (_, body) = send(&app, Method::GET, &format!("/api/jobs/{first}"), None).await;
            if body["state"].get("Completed").is_some() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    // Its shelf's history: made with nothing known, the two items placed,
    // then what the job's final look saw (the simulated shelf held more).
    let (_, record) = send(&app, Method::GET, &format!("/api/jobs/{first}"), None).await;
    let at = &record["job"]["shelf"];
    let shelf_uri = format!("/api/shelves/store-a/{}/{}/{}", at["aisle"], at["bay"], at["board"]);
    let (status, history) = send(&app, Method::GET, &format!("{shelf_uri}/history"), None).await;
    assert_eq!(status, StatusCode::OK, "{history}");
    let points = history["points"].as_array().unwrap();
    let fills: Vec<(u64, &str)> =
        points.iter().map(|p| (p["filled"].as_u64().unwrap(), p["seen_by"].as_object().and_then(|o| o.keys().next()).map_or("", |k| k.as_str()))).collect();
    assert_eq!(fills[..3], [(0, ""), (1, "Job"), (2, "Job")], "{history}");
    assert_eq!((points.len(), fills[3].1, &points[3]["seen_by"]["Audit"]["job"]), (4, "Audit", &serde_json::json!(first)), "{history}");
    assert_eq!(send(&app, Method::GET, "/api/shelves/store-a/x/1/1/history", None).await.0, StatusCode::BAD_REQUEST);
    assert_eq!(send(&app, Method::GET, "/api/shelves/store-a/19/9/3/history", None).await.0, StatusCode::NOT_FOUND);
    // The charts: the store's series and the robot's, on one clock.
    let charts = within(10, "a sample with the robot", async {
        loop {
            let (status, charts) = send(&app, Method::GET, "/api/history?store=store-a", None).await;
            assert_eq!(status, StatusCode::OK, "{charts}");
            if charts["robots"].as_array().is_some_and(|r| !r.is_empty()) {
                break charts;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await;
    let samples = charts["samples"].as_u64().unwrap() as usize;
    assert_eq!(charts["stores"][0]["store"], "store-a");
    assert_eq!(charts["stores"][0]["fill_pct"].as_array().unwrap().len(), samples);
    assert_eq!(charts["robots"][0]["robot"], "fetch-1");
    assert_eq!(send(&app, Method::GET, "/api/history?last=1", None).await.1["samples"], 1);
    assert_eq!(send(&app, Method::GET, "/api/history?last=0", None).await.0, StatusCode::BAD_REQUEST);
    assert_eq!(send(&app, Method::GET, "/api/history?store=store-zzz", None).await.0, StatusCode::NOT_FOUND);
    assert_eq!(send(&app, Method::GET, "/api/history?store=bad%2Fstore", None).await.0, StatusCode::BAD_REQUEST);
    let (status, body) = send(&app, Method::GET, "/api/robots", None).await;
    assert_eq!((status, body[0]["robot"].clone()), (StatusCode::OK, serde_json::json!("fetch-1")));
    assert_eq!(send(&app, Method::GET, "/api/robots/fetch-1", None).await.0, StatusCode::OK);
    assert_eq!(send(&app, Method::GET, "/api/robots/fetch-404", None).await.0, StatusCode::NOT_FOUND);
    assert_eq!(send(&app, Method::POST, "/api/robots/fetch-1/pause", None).await.0, StatusCode::OK);
    assert_eq!(send(&app, Method::POST, "/api/robots/fetch-1/resume", None).await.0, StatusCode::OK);
    assert_eq!(send(&app, Method::POST, "/api/robots/fetch-404/pause", None).await.0, StatusCode::NOT_FOUND);

    // Teaching, hosted by the agent: start, demonstrate, specify, select,
    // unspecify, undo, confirm; every bad step is refused and changes nothing.
    let soda = serde_json::json!({ "name": "soda can", "shape": "Cylinder", "width_m": 0.066, "depth_m": 0.066, "height_m": 0.122 });
    let start = serde_json::json!({ "robot": "fetch-1", "product": soda }).to_string();
    let (status, body) = send(&app, Method::POST, "/api/teach", Some(start.clone())).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let session = body["session"].as_u64().unwrap();
    assert_eq!(body["view"]["suggestions"].as_array().unwrap().len(), 4);
    assert_eq!(body["pictures"].as_array().unwrap().len(), 4);
    let unknown_robot = serde_json::json!({ "robot": "fetch-404", "product": soda }).to_string();
    assert_eq!(send(&app, Method::POST, "/api/teach", Some(unknown_robot)).await.0, StatusCode::NOT_FOUND);
    assert_eq!(send(&app, Method::POST, "/api/teach", Some("{\"robot\": 3}".into())).await.0, StatusCode::BAD_REQUEST);
    let teach = |step: &str| format!("/api/teach/{session}/{step}");
    for x in [0.033, 0.099] {
        let placement = serde_json::json!({ "x": x, "y": 0.033, "theta": 0.0, "stack": 0 }).to_string();
        let (status, body) = send(&app, Method::POST, &teach("demonstrate"), Some(placement)).await;
        assert_eq!(status, StatusCode::OK, "{body}");
    }
    let off_shelf = serde_json::json!({ "x": 3.0, "y": 0.033, "theta": 0.0, "stack": 0 }).to_string();
    let (status, body) = send(&app, Method::POST, &teach("demonstrate"), Some(off_shelf)).await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{body}");
    let wrong_kind = serde_json::json!({ "parameter": "Columns", "value": { "Gap": "Touching" } }).to_string();
    assert_eq!(send(&app, Method::POST, &teach("specify"), Some(wrong_kind)).await.0, StatusCode::BAD_REQUEST);
    let stacks = serde_json::json!({ "parameter": "Stacks", "value": { "Count": 2 } }).to_string();
    let (status, body) = send(&app, Method::POST, &teach("specify"), Some(stacks)).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert!(body["view"]["suggestions"].as_array().unwrap().iter().all(|s| s["arrangement"]["stacks"] == 2));
    assert_eq!(body["view"]["placements"].as_array().unwrap().len(), 2, "the refused placement changed nothing");
    assert_eq!(send(&app, Method::POST, &teach("select"), Some("{\"index\": 7}".into())).await.0, StatusCode::BAD_REQUEST);
    let (status, body) = send(&app, Method::POST, &teach("select"), Some("{\"index\": 1}".into())).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let selected = body["view"]["suggestions"][0]["arrangement"].clone();
    let (status, _) = send(&app, Method::POST, &teach("unspecify"), Some("{\"parameter\": \"Layout\"}".into())).await;
    assert_eq!(status, StatusCode::OK);
    let (status, body) = send(&app, Method::GET, &format!("/api/teach/{session}"), None).await;
    assert_eq!((status, body["view"]["steps"].clone()), (StatusCode::OK, serde_json::json!(5)));
    // The cereal-box program cannot take a soda-can goal.
    let (status, body) = send(&app, Method::POST, &teach("confirm"), Some("{\"program\": \"cereal-boxes\"}".into())).await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    let (status, body) = send(&app, Method::POST, &teach("confirm"), Some("{\"program\": \"taught-soda\"}".into())).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["program"], serde_json::json!({ "id": "taught-soda", "version": 1 }));
    assert_eq!(body["view"]["confirmed"], selected);
    let (status, program) = send(&app, Method::GET, "/api/programs/taught-soda", None).await;
    assert_eq!((status, program["goal"].clone(), program["provenance"]["robot"].clone()), (StatusCode::OK, selected, serde_json::json!("fetch-1")));
    assert_eq!(send(&app, Method::GET, &format!("/api/teach/{session}"), None).await.0, StatusCode::NOT_FOUND);
    assert_eq!(send(&app, Method::POST, "/api/teach/12/undo", None).await.0, StatusCode::NOT_FOUND);
    assert_eq!(send(&app, Method::POST, "/api/teach/abc/undo", None).await.0, StatusCode::BAD_REQUEST);
    let (status, body) = send(&app, Method::POST, "/api/teach", Some(start)).await;
    assert_eq!(status, StatusCode::CREATED);
    let second_session = body["session"].as_u64().unwrap();
    assert_eq!(send(&app, Method::DELETE, &format!("/api/teach/{second_session}"), None).await.0, StatusCode::NO_CONTENT);
    assert_eq!(send(&app, Method::DELETE, &format!("/api/teach/{second_session}"), None).await.0, StatusCode::NOT_FOUND);
    // "Perceive the shelf" in front of a robot with a camera (a simulated
    // Fetch, sent to the tin cans' shelf by an audit while fetch-1 is
    // paused): said full, the counts it sees become specifications; said
    // partly stocked (or nothing said), it only demonstrates.
    let seeing = Agent::spawn_executor(
        robot_agent::AgentConfig::new(protocol::RobotId::new("fetch-2").unwrap(), protocol::StoreId::new("store-a").unwrap(), coordinator.endpoints.clone()),
        robot_sim::SimulatedRobot::new(Duration::ZERO, world.clone(), 2),
    );
    assert_eq!(send(&app, Method::POST, "/api/robots/fetch-1/pause", None).await.0, StatusCode::OK);
    let scan = serde_json::json!({ "store": "store-a", "aisle": at["aisle"], "bay": at["bay"], "board": at["board"] }).to_string();
    let (status, audit) = send(&app, Method::POST, "/api/scans", Some(scan)).await;
    assert_eq!(status, StatusCode::CREATED, "{audit}");
    let audit = audit["jobs"][0].as_str().unwrap().to_string();
    within(30, "the audit by the robot with a camera", async {
        loop {
            let (_, body) = send(&app, Method::GET, &format!("/api/jobs/{audit}"), None).await;
            if body["state"].get("Completed").is_some() {
                assert_eq!(body["state"]["Completed"]["robot"], "fetch-2", "{body}");
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    assert_eq!(send(&app, Method::POST, "/api/robots/fetch-1/resume", None).await.0, StatusCode::OK);
    // The audit may have queued a fill: the robots finish it first (a
    // robot at work does not teach).
    within(60, "no job open", async {
        loop {
            let mut open = 0;
            for state in ["queued", "assigned", "running"] {
                open += send(&app, Method::GET, &format!("/api/jobs?state={state}"), None).await.1["total"].as_u64().unwrap();
            }
            if open == 0 {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await;
    let (_, tins) = send(&app, Method::GET, "/api/programs/tin-cans", None).await;
    let start_tins = serde_json::json!({ "robot": "fetch-2", "product": tins["product"] }).to_string();
    for (body, specified) in [(Some(r#"{"stocking": "full"}"#), true), (Some(r#"{"stocking": "partial"}"#), false), (None, false)] {
        let (status, started) = send(&app, Method::POST, "/api/teach", Some(start_tins.clone())).await;
        assert_eq!(status, StatusCode::CREATED, "{started}");
        let perceive = format!("/api/teach/{}/perceive", started["session"]);
        let (status, seen) = send(&app, Method::POST, &perceive, body.map(String::from)).await;
        assert_eq!(status, StatusCode::OK, "{body:?}: {seen}");
        assert!(!seen["view"]["placements"].as_array().unwrap().is_empty(), "{seen}");
        assert_eq!(seen["view"]["constraints"]["columns"].is_u64(), specified, "{body:?}: {}", seen["view"]["constraints"]);
        if body.is_none() {
            let (status, refused) = send(&app, Method::POST, &perceive, Some(r#"{"stocking": "sideways"}"#.into())).await;
            assert_eq!(status, StatusCode::BAD_REQUEST, "{refused}");
        }
        send(&app, Method::DELETE, &format!("/api/teach/{}", started["session"]), None).await;
    }
    seeing.stop().await;

    // Layout pictures, the product catalogue, the OpenAPI document.
    let layout = serde_json::json!({ "goal": program["goal"], "product": soda, "shelf": { "width_m": 1.0, "depth_m": 0.4, "clearance_m": 0.35 } });
    let (status, body) = send(&app, Method::POST, "/api/layout", Some(layout.to_string())).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert!(!body["slots"].as_array().unwrap().is_empty());
    let too_small = serde_json::json!({ "goal": program["goal"], "product": soda, "shelf": { "width_m": 0.07, "depth_m": 0.4, "clearance_m": 0.35 } });
    let (status, body) = send(&app, Method::POST, "/api/layout", Some(too_small.to_string())).await;
    assert_eq!(status, StatusCode::OK);
    assert!(body["error"].as_str().is_some_and(|e| e.contains("width")), "{body}");
    let (status, _) = send(&app, Method::POST, "/api/layout", Some("{\"goal\": 1}".into())).await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    let (status, body) = send(&app, Method::GET, "/api/products", None).await;
    let names: Vec<_> = body.as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap().to_string()).collect();
    assert_eq!(status, StatusCode::OK);
    for name in ["tin can", "soda can", "cereal box", "toothpaste", "candy bag"] {
        assert!(names.iter().any(|n| n == name), "{name} missing from {names:?}");
    }
    let (status, doc) = send(&app, Method::GET, "/api/openapi.json", None).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(doc, serde_json::to_value(coordinator::http::openapi()).unwrap());

    // The event stream: robot states arrive as `fleet` events.
    let request =
        HttpRequest::builder().uri("/api/events").header("authorization", format!("Bearer {}", app.token.as_deref().unwrap())).body(Body::empty()).unwrap();
    let response = within(5, "event stream", app.app.clone().oneshot(request)).await.unwrap();
    assert_eq!(response.headers()["content-type"], "text/event-stream");
    let mut stream = response.into_body().into_data_stream();
    let mut text = String::new();
    // An idle robot's periodic state changes nothing visible; pausing it does.
    assert_eq!(send(&app, Method::POST, "/api/robots/fetch-1/pause", None).await.0, StatusCode::OK);
    within(5, "a fleet event with fetch-1 paused", async {
        while !(text.contains("event: fleet") && text.contains("\"robot\":\"fetch-1\",\"store\":\"store-a\",\"status\":\"Paused\"")) {
            let chunk = futures::StreamExt::next(&mut stream).await.expect("stream open").expect("chunk");
            text.push_str(&String::from_utf8_lossy(&chunk));
        }
    })
    .await;
    drop(stream);
    assert_eq!(send(&app, Method::POST, "/api/robots/fetch-1/resume", None).await.0, StatusCode::OK);

    // Priors, the page, unknown routes.
    // The two imported programs and the one taught above.
    let (status, body) = send(&app, Method::GET, "/api/priors", None).await;
    assert_eq!((status, body["programs_learned"].clone()), (StatusCode::OK, serde_json::json!(3)));
    let (status, body) = send(&app, Method::GET, "/", None).await;
    assert_eq!(status, StatusCode::OK);
    assert!(body.as_str().unwrap().contains("<title>shelf-fleet</title>"));
    assert_eq!(send(&app, Method::GET, "/api/nothing", None).await.0, StatusCode::NOT_FOUND);

    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
    // After shutdown the API says so instead of hanging.
    assert_eq!(send(&app, Method::GET, "/api/robots", None).await.0, StatusCode::SERVICE_UNAVAILABLE);
}

/// Who may do what: 401 without a token, 403 with too weak a role, the
/// operator's job accepted; bodies over the limit are 413; the audit log
/// names the token of every change and only admins read it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_mutating_route_wants_a_token_and_a_role_that_allows_it() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let app = coordinator.app();
    let admin = issue_token(&coordinator, "ops-admin", Role::Admin).await;
    let operator = issue_token(&coordinator, "night-shift", Role::Operator).await;
    let viewer = issue_token(&coordinator, "store-manager", Role::Viewer).await;
    let api = Api { app, token: None };
    let bundle = coordinator::bundle::ProgramBundle::new(fleet_demo::sample_programs()).to_json();
    assert_eq!(send(&api.as_(Some(&admin)), Method::POST, "/api/programs/import", Some(bundle.clone())).await.0, StatusCode::OK);
    let job = spec_json("store-a", "tin-cans");
    assert_eq!(send(&api, Method::POST, "/api/jobs", Some(job.clone())).await.0, StatusCode::UNAUTHORIZED);
    assert_eq!(send(&api.as_(Some("sft_not-a-token")), Method::POST, "/api/jobs", Some(job.clone())).await.0, StatusCode::UNAUTHORIZED);
    assert_eq!(send(&api.as_(Some(&viewer)), Method::POST, "/api/jobs", Some(job.clone())).await.0, StatusCode::FORBIDDEN);
    let (status, body) = send(&api.as_(Some(&operator)), Method::POST, "/api/jobs", Some(job.clone())).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    // Reading is a viewer's; importing, and the audit log, an admin's.
    assert_eq!(send(&api.as_(Some(&viewer)), Method::GET, "/api/jobs", None).await.0, StatusCode::OK);
    assert_eq!(send(&api, Method::GET, "/api/jobs", None).await.0, StatusCode::UNAUTHORIZED);
    assert_eq!(send(&api.as_(Some(&operator)), Method::POST, "/api/programs/import", Some(bundle.clone())).await.0, StatusCode::FORBIDDEN);
    assert_eq!(send(&api.as_(Some(&operator)), Method::GET, "/api/audit", None).await.0, StatusCode::FORBIDDEN);
    let (status, me) = send(&api.as_(Some(&viewer)), Method::GET, "/api/whoami", None).await;
    assert_eq!((status, me["role"].as_str()), (StatusCode::OK, Some("viewer")));
    // Bodies: 1 MiB for a job, 32 MiB for a bundle.
    let big = format!("{{\"pad\": \"{}\"}}", "x".repeat(2 << 20));
    assert_eq!(send(&api.as_(Some(&operator)), Method::POST, "/api/jobs", Some(big.clone())).await.0, StatusCode::PAYLOAD_TOO_LARGE);
    assert_eq!(
        send(&api.as_(Some(&admin)), Method::POST, "/api/programs/import", Some(big)).await.0,
        StatusCode::BAD_REQUEST,
        "within the bundle limit: parsed, refused"
    );
    let huge = "x".repeat(33 << 20);
    assert_eq!(send(&api.as_(Some(&admin)), Method::POST, "/api/programs/import", Some(huge)).await.0, StatusCode::PAYLOAD_TOO_LARGE);
    // The audit log: the operator's job, the refused import, newest first.
    let (status, audit) = send(&api.as_(Some(&admin)), Method::GET, "/api/audit?limit=50", None).await;
    assert_eq!(status, StatusCode::OK);
    let entries = audit["entries"].as_array().unwrap();
    assert!(entries.iter().any(|e| e["who"] == "night-shift" && e["action"] == "POST /api/jobs" && e["outcome"] == "201"), "{audit}");
    assert!(entries.iter().any(|e| e["who"] == "ops-admin" && e["action"] == "POST /api/programs/import"), "{audit}");
    assert!(entries.windows(2).all(|w| w[0]["seq"].as_u64() > w[1]["seq"].as_u64()), "newest first");
    // A revoked token stops working at once.
    assert_eq!(coordinator.call(Request::RevokeToken(AccessName::new("night-shift").unwrap())).await.unwrap(), Reply::Done);
    assert_eq!(send(&api.as_(Some(&operator)), Method::POST, "/api/jobs", Some(job)).await.0, StatusCode::UNAUTHORIZED);
    // Event streams per token are bounded.
    let open = |token: &str| {
        let request = HttpRequest::builder().uri("/api/events").header("authorization", format!("Bearer {token}")).body(Body::empty()).unwrap();
        api.app.clone().oneshot(request)
    };
    let mut streams = Vec::new();
    for _ in 0..coordinator::http::auth::STREAMS_PER_TOKEN {
        let response = within(5, "event stream", open(&viewer)).await.unwrap();
        assert_eq!(response.status(), StatusCode::OK);
        streams.push(response);
    }
    assert_eq!(within(5, "one stream too many", open(&viewer)).await.unwrap().status(), StatusCode::TOO_MANY_REQUESTS);
    drop(streams);
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}
