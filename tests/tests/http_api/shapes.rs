//! The answers the dashboard reads are the shapes the OpenAPI document
//! gives: Rust's enum tagging (`{"Completed": {...}}`, `"Fill"`,
//! `{"Items": 3}`, `{"Audit": {...}}`) reaches the page only as
//! documented. A fleet with finished, failed and cancelled jobs, audits
//! and shelf histories is read through every route the page uses, and each
//! answer is checked against its route's documented 200 schema, strictly:
//! a field the document does not name fails, as does a missing required
//! one or a value of another type or variant.

use serde_json::Value;

use super::*;

/// Why `value` does not fit `schema` (`None` when it fits). Covers what
/// utoipa writes: `$ref`, `oneOf`/`anyOf`/`allOf`, `enum`, `type` (one or
/// a list, with `null`), `properties`/`required`/`additionalProperties`,
/// `items`.
fn misfit(doc: &Value, schema: &Value, value: &Value, at: &str) -> Option<String> {
    if let Some(reference) = schema["$ref"].as_str() {
        let name = reference.trim_start_matches("#/components/schemas/");
        let target = &doc["components"]["schemas"][name];
        assert!(!target.is_null(), "{at}: {reference} is not in the document");
        return misfit(doc, target, value, &format!("{at}<{name}>"));
    }
    if let Some(all) = schema["allOf"].as_array() {
        return all.iter().find_map(|s| misfit(doc, s, value, at));
    }
    for (key, exactly_one) in [("oneOf", true), ("anyOf", false)] {
        if let Some(options) = schema[key].as_array() {
            let fits = options.iter().filter(|s| misfit(doc, s, value, at).is_none()).count();
            let ok = if exactly_one { fits == 1 } else { fits >= 1 };
            if !ok {
                let why: Vec<String> = options.iter().filter_map(|s| misfit(doc, s, value, at)).collect();
                return Some(format!("{at}: {value} fits {fits} of the {key} options: {why:?}"));
            }
            if schema.get("type").is_none() && schema.get("properties").is_none() {
                return None;
            }
        }
    }
    if let Some(allowed) = schema["enum"].as_array() {
        if !allowed.contains(value) {
            return Some(format!("{at}: {value} is none of {allowed:?}"));
        }
    }
    let types: Vec<&str> = match &schema["type"] {
        Value::String(t) => vec![t.as_str()],
        Value::Array(list) => list.iter().filter_map(Value::as_str).collect(),
        _ => Vec::new(),
    };
    if !types.is_empty() {
        let kind = match value {
            Value::Null => "null",
            Value::Bool(_) => "boolean",
            Value::Number(n) if n.is_i64() || n.is_u64() => "integer",
            Value::Number(_) => "number",
            Value::String(_) => "string",
            Value::Array(_) => "array",
            Value::Object(_) => "object",
        };
        let fits = types.contains(&kind) || (kind == "integer" && types.contains(&"number"));
        if !fits {
            return Some(format!("{at}: {value} is a {kind}, the document says {types:?}"));
        }
        if kind == "null" {
            return None;
        }
    }
    if let (Some(items), Value::Array(list)) = (schema.get("items"), value) {
        return list.iter().enumerate().find_map(|(i, v)| misfit(doc, items, v, &format!("{at}[{i}]")));
    }
    if let Value::Object(fields) = value {
        let properties = schema["properties"].as_object();
        for name in schema["required"].as_array().into_iter().flatten().filter_map(Value::as_str) {
            if !fields.contains_key(name) {
                return Some(format!("{at}: required {name:?} is missing from {value}"));
            }
        }
        for (name, v) in fields {
            let field_at = format!("{at}.{name}");
            match (properties.and_then(|p| p.get(name)), schema.get("additionalProperties")) {
                (Some(s), _) => {
                    if let Some(why) = misfit(doc, s, v, &field_at) {
                        return Some(why);
                    }
                }
                (None, Some(extra)) if extra.is_object() => {
                    if let Some(why) = misfit(doc, extra, v, &field_at) {
                        return Some(why);
                    }
                }
                (None, Some(Value::Bool(true))) => {}
                (None, _) => return Some(format!("{field_at}: not in the document ({:?})", properties.map(|p| p.keys().collect::<Vec<_>>()))),
            }
        }
    }
    None
}

/// `value` against the documented 200 answer of `GET template`.
fn check(doc: &Value, template: &str, uri: &str, value: &Value) {
    let schema = &doc["paths"][template]["get"]["responses"]["200"]["content"]["application/json"]["schema"];
    assert!(!schema.is_null(), "GET {template} documents no JSON answer");
    if let Some(why) = misfit(doc, schema, value, uri) {
        panic!("GET {uri} does not answer as documented: {why}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_answer_the_page_reads_is_the_documented_shape() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let app = Api { app: coordinator.app(), token: Some(issue_token(&coordinator, "shapes", Role::Admin).await) };
    let world = SimWorld::new();
    let bundle = coordinator::bundle::ProgramBundle::new(fleet_demo::sample_programs()).to_json();
    assert_eq!(send(&app, Method::POST, "/api/programs/import", Some(bundle)).await.0, StatusCode::OK);
    let (_, doc) = send(&app, Method::GET, "/api/openapi.json", None).await;

    // Jobs of every end: completed (items), an audit, a cancelled fill.
    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, Duration::from_millis(20), &world);
    let (status, body) = send(&app, Method::POST, "/api/jobs", Some(spec_json("store-a", "tin-cans"))).await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let done = body["job"].as_str().unwrap().to_string();
    let (_, cancelled) = send(&app, Method::POST, "/api/jobs", Some(spec_json("store-b", "cereal-boxes"))).await;
    let cancelled = cancelled["job"].as_str().unwrap().to_string();
    assert_eq!(send(&app, Method::POST, &format!("/api/jobs/{cancelled}/cancel"), None).await.0, StatusCode::OK);
    let finished = |id: String| {
        let app = &app;
        async move {
            within(30, "a job's end", async {
                loop {
                    let (_, body) = send(app, Method::GET, &format!("/api/jobs/{id}"), None).await;
                    if body["state"].get("Completed").is_some() {
                        break body;
                    }
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            })
            .await
        }
    };
    let record = finished(done.clone()).await;
    let at = record["job"]["shelf"].clone();
    let scan = serde_json::json!({ "store": "store-a", "aisle": at["aisle"], "bay": at["bay"], "board": at["board"] }).to_string();
    let (_, audits) = send(&app, Method::POST, "/api/scans", Some(scan)).await;
    finished(audits["jobs"][0].as_str().unwrap().to_string()).await;
    // A sample of the charts with the robot in it.
    tokio::time::sleep(Duration::from_millis(600)).await;

    let shelf = format!("/api/shelves/store-a/{}/{}/{}", at["aisle"], at["bay"], at["board"]);
    let reads: Vec<(&str, String)> = vec![
        ("/api/robots", "/api/robots".into()),
        ("/api/robots/{id}", "/api/robots/fetch-1".into()),
        ("/api/jobs", "/api/jobs?limit=50".into()),
        ("/api/jobs/{id}", format!("/api/jobs/{done}")),
        ("/api/jobs/{id}", format!("/api/jobs/{cancelled}")),
        ("/api/jobs/{id}", format!("/api/jobs/{}", audits["jobs"][0].as_str().unwrap())),
        ("/api/shelves", "/api/shelves?order=urgency".into()),
        ("/api/shelves/{store}/{aisle}/{bay}/{board}", shelf.clone()),
        ("/api/shelves/{store}/{aisle}/{bay}/{board}/history", format!("{shelf}/history")),
        ("/api/stores", "/api/stores".into()),
        ("/api/stores/{store}/layout", "/api/stores/store-a/layout".into()),
        ("/api/history", "/api/history".into()),
        ("/api/programs", "/api/programs".into()),
        ("/api/programs/{id}", "/api/programs/tin-cans".into()),
        ("/api/programs/{id}/versions", "/api/programs/tin-cans/versions".into()),
        ("/api/priors", "/api/priors".into()),
        ("/api/products", "/api/products".into()),
        ("/api/whoami", "/api/whoami".into()),
        ("/api/tokens", "/api/tokens".into()),
    ];
    for (template, uri) in &reads {
        let (status, value) = send(&app, Method::GET, uri, None).await;
        assert_eq!(status, StatusCode::OK, "{uri}: {value}");
        check(&doc, template, uri, &value);
    }
    // The checker itself: a Rust tag the document does not give fails.
    let (_, mut job) = send(&app, Method::GET, &format!("/api/jobs/{done}"), None).await;
    job["state"] = serde_json::json!({ "Finished": { "robot": "fetch-1" } });
    assert!(misfit(&doc, &doc["paths"]["/api/jobs/{id}"]["get"]["responses"]["200"]["content"]["application/json"]["schema"], &job, "job").is_some());
    job["state"] = serde_json::json!("completed");
    assert!(misfit(&doc, &doc["paths"]["/api/jobs/{id}"]["get"]["responses"]["200"]["content"]["application/json"]["schema"], &job, "job").is_some());

    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}
