//! # cutmap-page
//!
//! The operator's page (`cutmap live --http ADDR --users FILE`): a web page served by the
//! live process itself that updates on every scan without reload — the unrolled deviation
//! map with the machine and the working face, the cross-section at a chainage the
//! operator clicks, the counts and volumes of the sections around the machine, the scan
//! checks, the planned re-cut and its approval, the machine's guidance and the latency.
//!
//! The page shows what the live process publishes on its [`Board`] — its own `state.json`
//! and the unrolled map's columns, never a second computation — and passes the operator's
//! actions to it through [`Control`]. It knows nothing of the live process's types: data
//! flows from the live crate into this one.
//!
//! Everything needs a login (users, roles and argon2 hashes in a users file: [`users`]);
//! only an operator approves or aborts. Wrong passwords are slowed ([`throttle`]). The
//! HTML, script and style are compiled into the binary (no CDN, no internet). The default
//! bind is loopback; with a certificate the page speaks TLS only ([`tls`]). Protocol:
//! docs/page.md.
//!
//! ```no_run
//! use std::sync::Arc;
//! use cutmap_page::{Board, Control, Geometry, Page, Users};
//! struct Nothing;
//! impl Control for Nothing {
//!     fn approve(&self, _: &str, id: u64) -> Result<String, String> { Err(format!("no plan {id}")) }
//!     fn abort(&self, _: &str) -> Result<String, String> { Err("no plan".into()) }
//! }
//! let board = Arc::new(Board::new(Geometry {
//!     slices: 100, slice_m: 0.1, u_bins: 160, u_bin_m: 0.1,
//!     foot: vec![[0.0, 0.0]; 160], normal: vec![[0.0, 1.0]; 160],
//!     band_under_m: 0.05, band_over_m: 0.1, name: "example".into(),
//! }));
//! let users = Users::load("users.toml".as_ref()).unwrap();
//! let page = Page::start("127.0.0.1:8080".parse().unwrap(), users, None, board.clone(), Arc::new(Nothing)).unwrap();
//! board.publish_state(r#"{"format":3}"#.into());
//! page.stop();
//! ```
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod board;
pub mod routes;
pub mod sessions;
pub mod tls;

/// The users file and the login throttle (shared with the OPC UA interface).
pub use cutmap_access::{throttle, users};

use std::net::SocketAddr;
use std::sync::Arc;
use std::thread::JoinHandle;

use anyhow::{Context, Result};

pub use board::{Board, Geometry};
pub use rustls;
pub use users::{hash_password, Role, Users};

/// What the operator may ask of the live process. Each returns a line for the operator,
/// or why not.
pub trait Control: Send + Sync + 'static {
    /// Releases plan `plan_id` to the controller (an operator, `user`, saw it).
    fn approve(&self, user: &str, plan_id: u64) -> Result<String, String>;
    /// Withdraws the current plan.
    fn abort(&self, user: &str) -> Result<String, String>;
}

/// Connections open at once at most; one more is closed at accept (logged). Each costs a
/// file descriptor the live process also needs for its recording, state and snapshot, and
/// a request's answer in memory: a flood of held connections must not reach either.
pub const MAX_CONNECTIONS: usize = 64;
/// A request's header must arrive within this (slow or idle connections are closed).
pub const HEADER_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// The accept loop: axum's router over hyper's HTTP/1 connections, capped and timed (the
/// office's page serves with it too).
pub async fn serve(
    listener: tokio::net::TcpListener,
    router: axum::Router,
    tls: Option<tokio_rustls::TlsAcceptor>,
) {
    use hyper_util::rt::{TokioIo, TokioTimer};
    use tower::Service;
    let slots = Arc::new(tokio::sync::Semaphore::new(MAX_CONNECTIONS));
    let mut last_refusal_log: Option<std::time::Instant> = None;
    loop {
        let (stream, peer) = match listener.accept().await {
            Ok(x) => x,
            Err(e) => {
                // Out of descriptors, say: wait, never spin.
                tracing::warn!(target: "cutmap::page", "accept: {e}");
                tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                continue;
            }
        };
        let Ok(slot) = slots.clone().try_acquire_owned() else {
            if last_refusal_log.is_none_or(|t| t.elapsed().as_secs() >= 10) {
                tracing::warn!(target: "cutmap::page", "connection from {peer} closed: {MAX_CONNECTIONS} connections are open (logged once per 10 s)");
                last_refusal_log = Some(std::time::Instant::now());
            }
            drop(stream);
            continue;
        };
        let router = router.clone();
        let tls = tls.clone();
        tokio::spawn(async move {
            let svc = hyper::service::service_fn(
                move |mut req: hyper::Request<hyper::body::Incoming>| {
                    req.extensions_mut()
                        .insert(axum::extract::ConnectInfo(peer));
                    // The router is always ready.
                    router.clone().call(req)
                },
            );
            let mut http = hyper::server::conn::http1::Builder::new();
            http.timer(TokioTimer::new())
                .header_read_timeout(HEADER_TIMEOUT);
            match tls {
                None => {
                    let _ = http.serve_connection(TokioIo::new(stream), svc).await;
                }
                Some(acceptor) => {
                    match tokio::time::timeout(HEADER_TIMEOUT, acceptor.accept(stream)).await {
                        Ok(Ok(s)) => {
                            let _ = http.serve_connection(TokioIo::new(s), svc).await;
                        }
                        Ok(Err(e)) => {
                            tracing::debug!(target: "cutmap::page", "TLS handshake with {peer} failed: {e}")
                        }
                        Err(_) => {
                            tracing::debug!(target: "cutmap::page", "TLS handshake with {peer} timed out")
                        }
                    }
                }
            }
            drop(slot);
        });
    }
}

/// The running page: its own thread and runtime, off the scan loop.
pub struct Page {
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<JoinHandle<()>>,
}

impl Page {
    /// Binds `addr` (refused at once if taken) and serves the page.
    pub fn start(
        addr: SocketAddr,
        users: Users,
        tls: Option<Arc<rustls::ServerConfig>>,
        board: Arc<Board>,
        control: Arc<dyn Control>,
    ) -> Result<Page> {
        let listener = std::net::TcpListener::bind(addr)
            .with_context(|| format!("--http {addr}: cannot listen"))?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        // One async thread and two for argon2 and other blocking work: the scan loop keeps
        // its core.
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .max_blocking_threads(2)
            .thread_name("cutmap-page")
            .enable_all()
            .build()
            .context("cannot start the page's runtime")?;
        let app = Arc::new(routes::App {
            board,
            users,
            sessions: sessions::Sessions::default(),
            throttle: throttle::Throttle::default(),
            verifying: tokio::sync::Semaphore::new(1),
            control,
            hosts: routes::allowed_hosts(addr),
            secure: tls.is_some(),
        });
        let acceptor = tls.map(tokio_rustls::TlsAcceptor::from);
        let app_secure = app.secure;
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("cutmap-page".into())
            .spawn(move || {
                rt.block_on(async move {
                    let listener = match tokio::net::TcpListener::from_std(listener) {
                        Ok(l) => l,
                        Err(e) => {
                            tracing::error!(target: "cutmap::page", "the page cannot listen: {e}");
                            return;
                        }
                    };
                    let router = routes::router(app);
                    // Not a graceful shutdown: open event streams never end by themselves.
                    tokio::select! {
                        _ = serve(listener, router, acceptor) => {}
                        _ = rx => {}
                    }
                });
                rt.shutdown_timeout(std::time::Duration::from_millis(200));
            })?;
        let scheme = if app_secure { "https" } else { "http" };
        tracing::info!(target: "cutmap::page", "operator's page on {scheme}://{addr}/");
        Ok(Page {
            addr,
            stop: Some(tx),
            thread: Some(thread),
        })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stops serving.
    pub fn stop(mut self) {
        self.halt();
    }

    fn halt(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Page {
    fn drop(&mut self) {
        self.halt();
    }
}
