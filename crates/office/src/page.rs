//! The office's page (`cutmap-office page`): the roadways of a site as the store holds
//! them, and any roadway's unrolled map at a date, or the change between two dates, drawn
//! by [`crate::map`] on the roadway's design — served by the operator page's accept loop
//! (`cutmap_page::serve`: its connection cap and header timeout).
//!
//! Read-only: the page commands nothing and writes nothing (give it the reader role's
//! connection string on PostgreSQL). Each request opens the store for itself, on a
//! blocking thread, so a slow draw holds no other request up.
//!
//! - `GET /`: the roadways, their machines and message counts, a form per roadway;
//! - `GET /map.png?roadway=R[&at=T][&since=T0][&threshold=M]`: the picture, or a 400/404
//!   that names the field and what was expected.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;

use anyhow::{Context, Result};
use axum::extract::{Query, State};
use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;

use crate::map::{caption, change, map_at, parse_date, picture, show_date, Grid};
use crate::store::{unix_now, Store};

/// What the page serves.
pub struct OfficePage {
    /// The database (opened per request).
    pub db: String,
    /// The site.
    pub site: String,
    /// Each roadway's design grid (a roadway without one is listed, not drawn).
    pub designs: BTreeMap<String, Grid>,
}

/// Serves `page` on `addr` until the process ends.
pub fn run(addr: SocketAddr, page: OfficePage) -> Result<()> {
    let listener = std::net::TcpListener::bind(addr)
        .with_context(|| format!("--listen {addr}: cannot listen"))?;
    listener.set_nonblocking(true)?;
    tracing::info!(target: "cutmap::office", "the office's page at http://{}/", listener.local_addr()?);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .max_blocking_threads(2)
        .enable_all()
        .build()
        .context("cannot start the page's runtime")?;
    let app = Arc::new(page);
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::from_std(listener)?;
        let router = axum::Router::new()
            .route("/", get(index))
            .route("/map.png", get(map_png))
            .fallback(|| async {
                bad(
                    StatusCode::NOT_FOUND,
                    "no such page: / and /map.png are".into(),
                )
            })
            .with_state(app);
        cutmap_page::serve(listener, router, None).await;
        Ok(())
    })
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn bad(status: StatusCode, why: String) -> Response {
    (
        status,
        [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
        why + "\n",
    )
        .into_response()
}

async fn index(State(app): State<Arc<OfficePage>>) -> Response {
    let a = app.clone();
    let listed = tokio::task::spawn_blocking(move || -> Result<String> {
        let mut store = Store::open_to_read(&a.db)?;
        let mut rows: BTreeMap<String, Vec<String>> = BTreeMap::new();
        for (o, (count, last)) in store.machines()? {
            if o.site == a.site {
                rows.entry(o.roadway.clone())
                    .or_default()
                    .push(format!("{} ({count} messages, last seq {last})", o.machine));
            }
        }
        let mut html = String::new();
        for (roadway, machines) in &rows {
            let r = escape(roadway);
            let drawn = if a.designs.contains_key(roadway) {
                format!(
                    "<form action=\"/map.png\"><input type=\"hidden\" name=\"roadway\" value=\"{r}\">\
                     at <input name=\"at\" placeholder=\"now\" size=\"22\"> since <input name=\"since\" placeholder=\"(a map, not a change)\" size=\"22\"> \
                     <button>draw</button></form><img alt=\"{r} now\" src=\"/map.png?roadway={r}\" width=\"700\">"
                )
            } else {
                "no design given for it (--design ROADWAY=FILE)".into()
            };
            html += &format!(
                "<section><h2>{r}</h2><p>{}</p>{drawn}</section>\n",
                escape(&machines.join(", "))
            );
        }
        if rows.is_empty() {
            html = "<p>No machine of this site in the store yet.</p>".into();
        }
        Ok(html)
    })
    .await;
    match listed {
        Ok(Ok(body)) => Html(format!(
            "<!doctype html><html><head><meta charset=\"utf-8\"><title>cutmap office — {site}</title></head>\
             <body><h1>cutmap office — site {site}</h1><p>As the store holds it at {now}. Dates: seconds since 1970 or UTC, e.g. {now}.</p>\n{body}</body></html>\n",
            site = escape(&app.site),
            now = show_date(unix_now().floor()),
        ))
        .into_response(),
        Ok(Err(e)) => bad(StatusCode::INTERNAL_SERVER_ERROR, cutmap_io::error_text(e.as_ref())),
        Err(e) => bad(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}

/// The fields `/map.png` takes.
const FIELDS: [&str; 4] = ["roadway", "at", "since", "threshold"];

async fn map_png(
    State(app): State<Arc<OfficePage>>,
    Query(pairs): Query<Vec<(String, String)>>,
) -> Response {
    // Every field once, and none other: a misspelt `since` must not draw a plain map.
    let mut q = BTreeMap::new();
    for (k, v) in pairs {
        let shown: String = k.chars().take(40).collect();
        if !FIELDS.contains(&k.as_str()) {
            return bad(
                StatusCode::BAD_REQUEST,
                format!("{shown:?}: not a field of /map.png (expected {FIELDS:?})"),
            );
        }
        if q.insert(k, v).is_some() {
            return bad(StatusCode::BAD_REQUEST, format!("{shown}: given twice"));
        }
    }
    if q.contains_key("threshold") && !q.contains_key("since") {
        return bad(
            StatusCode::BAD_REQUEST,
            "threshold: only with since (a change between two dates)".into(),
        );
    }
    let Some(roadway) = q.get("roadway").cloned() else {
        return bad(
            StatusCode::BAD_REQUEST,
            "roadway: missing (expected ?roadway=R)".into(),
        );
    };
    if !app.designs.contains_key(&roadway) {
        return bad(
            StatusCode::NOT_FOUND,
            format!(
                "roadway {roadway:?}: this page has no design for it (it has {:?})",
                app.designs.keys().collect::<Vec<_>>()
            ),
        );
    }
    let given = |k: &str| q.get(k).map(|v| v.trim()).filter(|v| !v.is_empty());
    let at = match given("at").map(|t| parse_date("at", t)).transpose() {
        Ok(t) => t.unwrap_or_else(unix_now),
        Err(e) => return bad(StatusCode::BAD_REQUEST, e),
    };
    let since = match given("since").map(|t| parse_date("since", t)).transpose() {
        Ok(t) => t,
        Err(e) => return bad(StatusCode::BAD_REQUEST, e),
    };
    let threshold = match given("threshold").map(str::parse::<f64>) {
        None => 0.01,
        Some(Ok(m)) if (0.001..10.0).contains(&m) => m,
        Some(_) => {
            return bad(
                StatusCode::BAD_REQUEST,
                format!(
                    "threshold {:?}: expected a length above 0 and below 10 m",
                    q["threshold"]
                ),
            )
        }
    };
    if since.is_some_and(|t0| t0 >= at) {
        return bad(
            StatusCode::BAD_REQUEST,
            format!(
                "since {:?}: expected a date before at ({})",
                q["since"],
                show_date(at)
            ),
        );
    }
    let a = app.clone();
    let drawn = tokio::task::spawn_blocking(move || -> Result<Result<Vec<u8>, String>> {
        let grid = &a.designs[&roadway];
        let mut store = Store::open_to_read(&a.db)?;
        let key = (a.site.as_str(), roadway.as_str());
        let now = map_at(&mut store, grid, key, at)?;
        match since {
            None if now.columns.is_empty() => Ok(Err(format!(
                "{roadway}: no surface stored at or before {}",
                show_date(at)
            ))),
            None => Ok(Ok(picture(
                grid,
                &now.columns,
                &caption(&roadway, at, None),
                None,
            )?)),
            Some(t0) => {
                let before = map_at(&mut store, grid, key, t0)?;
                let d = change(&before, &now, threshold);
                if d.is_empty() {
                    return Ok(Err(format!(
                        "{roadway}: no column seen both at {} and at {}",
                        show_date(t0),
                        show_date(at)
                    )));
                }
                let caption = caption(&roadway, at, Some(t0));
                Ok(Ok(picture(grid, &d, &caption, Some(threshold))?))
            }
        }
    })
    .await;
    match drawn {
        Ok(Ok(Ok(png))) => ([(header::CONTENT_TYPE, "image/png")], png).into_response(),
        Ok(Ok(Err(nothing))) => bad(StatusCode::NOT_FOUND, nothing),
        Ok(Err(e)) => bad(
            StatusCode::INTERNAL_SERVER_ERROR,
            cutmap_io::error_text(e.as_ref()),
        ),
        Err(e) => bad(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}
