//! Who is calling: every API route wants a bearer token, and a role that
//! allows the route (viewer reads, operator changes the fleet, admin
//! imports and reads the audit log). Changes are rate-limited per token
//! and written to the audit log with the token's name; event streams are
//! bounded per token.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use axum::extract::{ConnectInfo, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use protocol::{now_ms, AccessName, Role, TokenInfo};

use super::error::ApiError;
use super::AppState;
use crate::security::tokens::TokenBook;
use crate::security::Security;

/// Changes one token may make per second, and in a burst.
pub const CHANGES_PER_SECOND: f64 = 20.0;
pub const CHANGE_BURST: f64 = 40.0;
/// Event streams one token may hold open.
pub const STREAMS_PER_TOKEN: usize = 4;
/// Failed sign-ins one client address may make in a burst, and then per
/// second; past them it is answered 429 with `Retry-After`.
pub const FAILED_SIGN_IN_BURST: f64 = 20.0;
pub const FAILED_SIGN_INS_PER_SECOND: f64 = 1.0;
/// Client addresses the failed sign-in throttle remembers.
const THROTTLED_ADDRESSES: usize = 10_000;

/// The caller of a request, for handlers that need it.
#[derive(Debug, Clone)]
pub struct Caller(pub TokenInfo);

struct Bucket {
    tokens: f64,
    at: Instant,
}

/// The tokens, the per-token limits and the audit log.
pub struct Access {
    pub tokens: Arc<TokenBook>,
    security: Arc<Security>,
    buckets: Mutex<HashMap<AccessName, Bucket>>,
    streams: Arc<Mutex<HashMap<AccessName, usize>>>,
    /// Failed sign-ins per client address.
    failures: Mutex<HashMap<std::net::IpAddr, Bucket>>,
}

impl Access {
    pub fn new(security: Arc<Security>) -> Self {
        Access { tokens: security.tokens.clone(), security, buckets: Mutex::default(), streams: Arc::default(), failures: Mutex::default() }
    }

    /// Takes one failed sign-in from `client`'s bucket: false when it has
    /// none left (the caller answers 429).
    fn allow_failure(&self, client: std::net::IpAddr) -> bool {
        let mut failures = self.failures.lock().unwrap_or_else(|p| p.into_inner());
        let now = Instant::now();
        let refill = |b: &mut Bucket| {
            b.tokens = (b.tokens + now.duration_since(b.at).as_secs_f64() * FAILED_SIGN_INS_PER_SECOND).min(FAILED_SIGN_IN_BURST);
            b.at = now;
        };
        if failures.len() >= THROTTLED_ADDRESSES && !failures.contains_key(&client) {
            // Forget the addresses whose bucket is full again.
            failures.retain(|_, b| {
                refill(b);
                b.tokens < FAILED_SIGN_IN_BURST
            });
            if failures.len() >= THROTTLED_ADDRESSES {
                return true; // bounded memory first; this address goes untracked
            }
        }
        let bucket = failures.entry(client).or_insert(Bucket { tokens: FAILED_SIGN_IN_BURST, at: now });
        refill(bucket);
        if bucket.tokens < 1.0 {
            return false;
        }
        bucket.tokens -= 1.0;
        true
    }

    /// Takes one change from `name`'s bucket, if there is one left.
    fn allow_change(&self, name: &AccessName) -> bool {
        let mut buckets = self.buckets.lock().unwrap_or_else(|p| p.into_inner());
        let now = Instant::now();
        let bucket = buckets.entry(name.clone()).or_insert(Bucket { tokens: CHANGE_BURST, at: now });
        bucket.tokens = (bucket.tokens + now.duration_since(bucket.at).as_secs_f64() * CHANGES_PER_SECOND).min(CHANGE_BURST);
        bucket.at = now;
        if bucket.tokens < 1.0 {
            return false;
        }
        bucket.tokens -= 1.0;
        true
    }

    /// A slot for one more event stream of `name`, released when dropped.
    pub fn open_stream(&self, name: &AccessName) -> Option<StreamSlot> {
        let mut streams = self.streams.lock().unwrap_or_else(|p| p.into_inner());
        let open = streams.entry(name.clone()).or_insert(0);
        if *open >= STREAMS_PER_TOKEN {
            return None;
        }
        *open += 1;
        Some(StreamSlot { name: name.clone(), streams: self.streams.clone() })
    }
}

/// One open event stream; its slot is given back when the stream ends.
pub struct StreamSlot {
    name: AccessName,
    streams: Arc<Mutex<HashMap<AccessName, usize>>>,
}

impl Drop for StreamSlot {
    fn drop(&mut self) {
        let mut streams = self.streams.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(open) = streams.get_mut(&self.name) {
            *open = open.saturating_sub(1);
        }
    }
}

/// Routes that take a body but change nothing: they compute (the
/// arrangement pictures of the teach and shelves pages).
const COMPUTING_ROUTES: [&str; 1] = ["/api/layout"];

/// Whether a request to `path` may change something (and is audited).
pub fn changes_state(method: &Method, path: &str) -> bool {
    method != Method::GET && method != Method::HEAD && !COMPUTING_ROUTES.contains(&path)
}

/// The role a route needs.
pub fn required_role(method: &Method, path: &str) -> Role {
    let reading = method == Method::GET || method == Method::HEAD;
    let store_layout = path.starts_with("/api/stores/") && path.ends_with("/layout");
    if path.starts_with("/api/audit") || path.starts_with("/api/tokens") || (!reading && (path == "/api/programs/import" || store_layout)) {
        Role::Admin
    } else if reading || COMPUTING_ROUTES.contains(&path) {
        Role::Viewer
    } else {
        Role::Operator
    }
}

fn bearer(headers: &HeaderMap) -> Option<&str> {
    headers.get(header::AUTHORIZATION)?.to_str().ok()?.strip_prefix("Bearer ").map(str::trim)
}

fn unauthorized(message: &str) -> Response {
    let mut response = ApiError::with_status(StatusCode::UNAUTHORIZED, message).into_response();
    response.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
    response
}

/// A failed sign-in: 401, or 429 once the client's address has failed too
/// often (requests without the server's `ConnectInfo`, in tests through
/// `app()`, are not throttled). Counted, and logged within the budget.
fn failed_sign_in(s: &AppState, request: &Request, message: &str) -> Response {
    let client = request.extensions().get::<ConnectInfo<std::net::SocketAddr>>().map(|c| c.0.ip());
    let peer = client.map_or_else(|| "-".to_string(), |ip| ip.to_string());
    if let Some(ip) = client.filter(|ip| !s.access.allow_failure(*ip)) {
        s.metrics().refuse(&s.metrics().throttled_sign_ins, &peer, "sign-in throttled", &message);
        let mut response =
            ApiError::with_status(StatusCode::TOO_MANY_REQUESTS, format!("too many failed sign-ins from {ip}: wait a second and try again")).into_response();
        response.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
        return response;
    }
    s.metrics().refuse(&s.metrics().failed_sign_ins, &peer, "sign-in failed", &message);
    unauthorized(message)
}

/// The middleware of every API route.
pub async fn authorize(State(s): State<AppState>, mut request: Request, next: Next) -> Response {
    let (method, path) = (request.method().clone(), request.uri().path().to_string());
    let Some(token) = bearer(request.headers()) else {
        return failed_sign_in(&s, &request, "this route needs a bearer token (Authorization: Bearer ...)");
    };
    let Some(caller) = s.access.tokens.verify(token) else { return failed_sign_in(&s, &request, "unknown or revoked token") };
    let needed = required_role(&method, &path);
    if !caller.role.allows(needed) {
        return ApiError::with_status(
            StatusCode::FORBIDDEN,
            format!("{} {path} needs the {} role; token {} is {}", method, needed.as_str(), caller.name, caller.role.as_str()),
        )
        .into_response();
    }
    let changing = changes_state(&method, &path);
    if changing && !s.access.allow_change(&caller.name) {
        let mut response = ApiError::with_status(StatusCode::TOO_MANY_REQUESTS, format!("token {} makes changes too fast", caller.name)).into_response();
        response.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
        return response;
    }
    request.extensions_mut().insert(Caller(caller.clone()));
    let response = next.run(request).await;
    if changing {
        s.access.security.audit(caller.name.as_str(), &format!("{method} {path}"), response.status().as_str(), now_ms());
    }
    response
}
