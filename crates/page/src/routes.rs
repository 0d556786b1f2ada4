//! The page's HTTP interface (docs/page.md): static files, login, the state as server-sent
//! events, the unrolled map, and the operator's plan actions.

use std::convert::Infallible;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::{ConnectInfo, DefaultBodyLimit, Query, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::Deserialize;
use tokio::sync::Semaphore;
use tokio_stream::StreamExt;

use crate::board::Board;
use crate::sessions::{Session, Sessions};
use crate::throttle::{Key, Throttle};
use crate::users::{Role, Users};
use crate::Control;

/// Request bodies larger than this are refused (413): the page sends a few hundred bytes.
pub const BODY_LIMIT: usize = 16 * 1024;
/// The session cookie.
pub const COOKIE: &str = "cutmap_session";
/// The header every request that changes something carries (the session's CSRF token).
pub const CSRF_HEADER: &str = "x-cutmap-csrf";

const INDEX: &str = include_str!("../web/index.html");
const APP_JS: &str = include_str!("../web/app.js");
const STYLE: &str = include_str!("../web/style.css");
/// No script, style or connection from anywhere but the page itself; never framed.
const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; form-action 'self'; frame-ancestors 'none'; base-uri 'none'";

/// What the handlers share.
pub struct App {
    /// The published state and map.
    pub board: Arc<Board>,
    /// Who may log in.
    pub users: Users,
    /// Logins.
    pub sessions: Sessions,
    /// Wrong logins.
    pub throttle: Throttle,
    /// One argon2 verification at a time.
    pub verifying: Semaphore,
    /// The live process's actions.
    pub control: Arc<dyn Control>,
    /// The `Host` headers a request may carry (None: any). On a loopback address only
    /// the address itself and `localhost` with its port: a web page elsewhere that makes
    /// its own name resolve to 127.0.0.1 (DNS rebinding) is refused.
    pub hosts: Option<Vec<String>>,
    /// Served over TLS: the session cookie is `Secure`.
    pub secure: bool,
}

/// The `Host` values a page bound to `addr` answers to.
pub fn allowed_hosts(addr: std::net::SocketAddr) -> Option<Vec<String>> {
    addr.ip().is_loopback().then(|| {
        let p = addr.port();
        vec![
            format!("127.0.0.1:{p}"),
            format!("localhost:{p}"),
            format!("[::1]:{p}"),
            addr.to_string(),
        ]
    })
}

async fn check_host(
    State(app): State<Arc<App>>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    if let Some(hosts) = &app.hosts {
        let host = req
            .headers()
            .get(header::HOST)
            .and_then(|h| h.to_str().ok())
            .unwrap_or("");
        if !hosts.iter().any(|h| h.eq_ignore_ascii_case(host)) {
            tracing::warn!(target: "cutmap::page", "request for host {host:?} refused: this page answers to {hosts:?}");
            return refuse(
                StatusCode::MISDIRECTED_REQUEST,
                format!("Host {host:?} is not this page's ({})", hosts.join(", ")),
            );
        }
    }
    next.run(req).await
}

/// The router.
pub fn router(app: Arc<App>) -> Router {
    Router::new()
        .route(
            "/",
            get(|| async { page(INDEX, "text/html; charset=utf-8") }),
        )
        .route(
            "/app.js",
            get(|| async { page(APP_JS, "text/javascript; charset=utf-8") }),
        )
        .route(
            "/style.css",
            get(|| async { page(STYLE, "text/css; charset=utf-8") }),
        )
        .route("/api/login", post(login))
        .route("/api/logout", post(logout))
        .route("/api/me", get(me))
        .route("/api/geometry", get(geometry))
        .route("/api/state", get(state))
        .route("/api/events", get(events))
        .route("/api/map", get(map))
        .route("/api/plan/approve", post(approve))
        .route("/api/plan/abort", post(abort))
        .layer(axum::middleware::from_fn_with_state(
            app.clone(),
            check_host,
        ))
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        // A body that does not arrive in time is refused (408): a slow sender must not
        // hold a connection slot.
        .layer(tower_http::timeout::RequestBodyTimeoutLayer::new(
            Duration::from_secs(10),
        ))
        .with_state(app)
}

fn page(body: &'static str, ty: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, ty),
            (header::CONTENT_SECURITY_POLICY, CSP),
            (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        body,
    )
        .into_response()
}

fn refuse(code: StatusCode, why: impl Into<String>) -> Response {
    (code, Json(serde_json::json!({ "error": why.into() }))).into_response()
}

fn token_of(headers: &HeaderMap) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == COOKIE)
        .map(|(_, v)| v.to_string())
}

fn session(app: &App, headers: &HeaderMap) -> Result<(String, Session), Response> {
    let token =
        token_of(headers).ok_or_else(|| refuse(StatusCode::UNAUTHORIZED, "not logged in"))?;
    let s = app
        .sessions
        .get(&token)
        .ok_or_else(|| refuse(StatusCode::UNAUTHORIZED, "the session ended: log in again"))?;
    Ok((token, s))
}

/// A session that may command the machine: an operator's, with its CSRF token.
fn operator(app: &App, headers: &HeaderMap, what: &str) -> Result<Session, Response> {
    let (_, s) = session(app, headers)?;
    let csrf = headers.get(CSRF_HEADER).and_then(|v| v.to_str().ok());
    if csrf != Some(s.csrf.as_str()) {
        tracing::warn!(target: "cutmap::page", "{what} by {:?} refused: no or wrong {CSRF_HEADER} header", s.user);
        return Err(refuse(
            StatusCode::FORBIDDEN,
            format!("{what}: the request lacks the session's {CSRF_HEADER} header"),
        ));
    }
    if s.role != Role::Operator {
        tracing::warn!(target: "cutmap::page", "{what} by {:?} refused: role viewer", s.user);
        return Err(refuse(
            StatusCode::FORBIDDEN,
            format!(
                "{what}: user {:?} is a viewer; only an operator may",
                s.user
            ),
        ));
    }
    Ok(s)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LoginReq {
    user: String,
    password: String,
}

async fn login(
    State(app): State<Arc<App>>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    Json(req): Json<LoginReq>,
) -> Response {
    if req.user.len() > 64 || req.password.len() > 1024 {
        return refuse(StatusCode::BAD_REQUEST, "user or password too long");
    }
    let keys = [Key::address(peer.ip()), Key::user(&req.user)];
    if let Some(r) = slowed(&app, &keys, &req.user, peer) {
        return r;
    }
    // One verification at a time, off the async threads.
    let Ok(_permit) = app.verifying.acquire().await else {
        return refuse(StatusCode::SERVICE_UNAVAILABLE, "stopping");
    };
    // Asked again now: guesses sent at once queue here, and those behind the failures
    // that started a wait are refused unchecked.
    if let Some(r) = slowed(&app, &keys, &req.user, peer) {
        return r;
    }
    let checked = {
        let app = app.clone();
        let (u, p) = (req.user.clone(), req.password);
        tokio::task::spawn_blocking(move || {
            app.users.verify(&u, &p).map(|u| (u.name.clone(), u.role))
        })
        .await
        .ok()
        .flatten()
    };
    match checked {
        Some((name, role)) => {
            app.throttle.cleared(&keys);
            let (token, s) = app.sessions.start(&name, role, app.users.session);
            tracing::info!(target: "cutmap::page", "login: {name:?} ({role:?}) from {}", peer.ip());
            let cookie = format!(
                "{COOKIE}={token}; HttpOnly; SameSite=Strict; Path=/; Max-Age={}{}",
                app.users.session.as_secs(),
                if app.secure { "; Secure" } else { "" }
            );
            let mut r = Json(serde_json::json!({ "user": s.user, "role": s.role, "csrf": s.csrf }))
                .into_response();
            if let Ok(v) = HeaderValue::from_str(&cookie) {
                r.headers_mut().insert(header::SET_COOKIE, v);
            }
            r
        }
        None => {
            let n = app.throttle.failed(&keys);
            tracing::warn!(target: "cutmap::page", "login refused: wrong user or password for {:?} from {} ({n} in a row)", req.user, peer.ip());
            refuse(StatusCode::UNAUTHORIZED, "wrong user or password")
        }
    }
}

/// The refusal of a login whose address or name must still wait, if it must.
fn slowed(app: &App, keys: &[Key], user: &str, peer: SocketAddr) -> Option<Response> {
    let wait = app.throttle.wait(keys);
    if wait.is_zero() {
        return None;
    }
    tracing::warn!(target: "cutmap::page", "login for {user:?} from {} refused unchecked: too many wrong passwords, {:.0} s to wait", peer.ip(), wait.as_secs_f64().ceil());
    let mut r = refuse(
        StatusCode::TOO_MANY_REQUESTS,
        format!(
            "too many wrong passwords: try again in {:.0} s",
            wait.as_secs_f64().ceil()
        ),
    );
    if let Ok(v) = HeaderValue::from_str(&format!("{}", wait.as_secs().max(1))) {
        r.headers_mut().insert(header::RETRY_AFTER, v);
    }
    Some(r)
}

async fn logout(State(app): State<Arc<App>>, headers: HeaderMap) -> Response {
    // With the session's CSRF token only: another site cannot log the operator out.
    if let Ok((t, s)) = session(&app, &headers) {
        if headers.get(CSRF_HEADER).and_then(|v| v.to_str().ok()) != Some(s.csrf.as_str()) {
            return refuse(
                StatusCode::FORBIDDEN,
                format!("logging out: the request lacks the session's {CSRF_HEADER} header"),
            );
        }
        app.sessions.end(&t);
    }
    let mut r = StatusCode::NO_CONTENT.into_response();
    r.headers_mut().insert(
        header::SET_COOKIE,
        HeaderValue::from_static("cutmap_session=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0"),
    );
    r
}

/// Who is logged in (`{"user": null}` when nobody is: the page asks this first, and a
/// 401 would be a console error in every browser).
async fn me(State(app): State<Arc<App>>, headers: HeaderMap) -> Response {
    match session(&app, &headers) {
        Ok((_, s)) => Json(serde_json::json!({ "user": s.user, "role": s.role, "csrf": s.csrf }))
            .into_response(),
        Err(_) => Json(serde_json::json!({ "user": null })).into_response(),
    }
}

async fn geometry(State(app): State<Arc<App>>, headers: HeaderMap) -> Response {
    if let Err(r) = session(&app, &headers) {
        return r;
    }
    Json(app.board.geometry()).into_response()
}

fn json_text(text: Arc<str>) -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        text.to_string(),
    )
        .into_response()
}

async fn state(State(app): State<Arc<App>>, headers: HeaderMap) -> Response {
    if let Err(r) = session(&app, &headers) {
        return r;
    }
    json_text(app.board.state())
}

async fn events(State(app): State<Arc<App>>, headers: HeaderMap) -> Response {
    let (token, _) = match session(&app, &headers) {
        Ok(s) => s,
        Err(r) => return r,
    };
    let rx = app.board.subscribe();
    let app2 = app.clone();
    // The stream ends with the session (logout or expiry): checked at every state and
    // every 5 s, so an idle machine does not keep a dead session's stream open.
    let states = tokio_stream::wrappers::WatchStream::new(rx).map(Some);
    let ticks =
        tokio_stream::wrappers::IntervalStream::new(tokio::time::interval(Duration::from_secs(5)))
            .map(|_| None);
    let stream = states
        .merge(ticks)
        .take_while(move |_| app2.sessions.get(&token).is_some())
        .filter_map(|s| s.map(|s| Ok::<_, Infallible>(Event::default().event("state").data(&*s))));
    Sse::new(stream)
        .keep_alive(KeepAlive::new().interval(Duration::from_secs(10)))
        .into_response()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MapQuery {
    since: Option<u32>,
}

async fn map(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
    Query(q): Query<MapQuery>,
) -> Response {
    if let Err(r) = session(&app, &headers) {
        return r;
    }
    (
        [(header::CONTENT_TYPE, "application/octet-stream")],
        app.board.map_since(q.since.unwrap_or(0)),
    )
        .into_response()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ApproveReq {
    plan_id: u64,
}

async fn approve(
    State(app): State<Arc<App>>,
    headers: HeaderMap,
    Json(req): Json<ApproveReq>,
) -> Response {
    let s = match operator(&app, &headers, "approving a plan") {
        Ok(s) => s,
        Err(r) => return r,
    };
    match app.control.approve(&s.user, req.plan_id) {
        Ok(msg) => Json(serde_json::json!({ "message": msg })).into_response(),
        Err(why) => {
            tracing::warn!(target: "cutmap::page", "approval of plan {} by {:?} refused: {why}", req.plan_id, s.user);
            refuse(StatusCode::CONFLICT, why)
        }
    }
}

async fn abort(State(app): State<Arc<App>>, headers: HeaderMap) -> Response {
    let s = match operator(&app, &headers, "aborting the plan") {
        Ok(s) => s,
        Err(r) => return r,
    };
    match app.control.abort(&s.user) {
        Ok(msg) => Json(serde_json::json!({ "message": msg })).into_response(),
        Err(why) => refuse(StatusCode::CONFLICT, why),
    }
}
