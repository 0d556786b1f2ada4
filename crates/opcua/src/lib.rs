//! # cutmap-opcua
//!
//! The cutting controller's interface (`cutmap live --opcua ADDR --users FILE`): an OPC
//! UA server, built on `async-opcua`, whose information model ([`model`], docs/opcua.md)
//! carries what the live process publishes — the detection state around the machine, the
//! newest plan and, once an operator released it, its setpoints; guidance; faults — and
//! takes what the PLC writes: the four cylinder strokes (turned into θ1, θ2, d and the
//! head position by the live process's kinematics) and a heartbeat counter. Methods:
//! `RequestPlan`, `ApprovePlan(PlanId)`, `AcknowledgeSetpoint(PlanId, Index)`, `Abort`.
//!
//! Security: endpoints Basic256Sha256 with Sign and with SignAndEncrypt; the server's
//! certificate is made on first start in the PKI folder (`--state DIR/opcua`); a client's
//! certificate is trusted only once it is in `trusted/` of that folder (an unknown one lands
//! in `rejected/`, to be moved by hand). Users log in with the page's users file;
//! anonymous sessions are off or read-only ([`Anonymous`]); only operators write or call
//! ([`auth`]). A stopped heartbeat withdraws the released plan ([`heartbeat`]).
//!
//! The crate knows no live types: the live process implements [`Handler`] and publishes
//! [`Outputs`].
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod auth;
pub mod heartbeat;
pub mod model;
pub mod nodes;
pub mod value;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use opcua::crypto::SecurityPolicy;
use opcua::server::node_manager::memory::{InMemoryNodeManager, InMemoryNodeManagerBuilder};
use opcua::server::{ServerBuilder, ServerEndpoint};
use opcua::types::{MessageSecurityMode, Variant};

pub use auth::Anonymous;
pub use cutmap_access::Users;
pub use value::{Outputs, Value};

use heartbeat::{Change, Heartbeat};
use nodes::{Nodes, NodesBuilder};

/// The boom's state from the four strokes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Boom {
    /// θ1, degrees.
    pub theta1_deg: f64,
    /// θ2, degrees.
    pub theta2_deg: f64,
    /// d, m.
    pub extension_m: f64,
    /// Head ball centre, body frame, m.
    pub head_m: [f64; 3],
}

/// What the controller asks of the live process. Each returns a line for the log and the
/// caller, or why not (the write or call is then refused with that reason).
pub trait Handler: Send + Sync + 'static {
    /// The PLC wrote the strokes `[slew_left, slew_right, lift, telescopic]` (m).
    fn strokes(&self, user: &str, strokes: [f64; 4]) -> Result<Boom, String>;
    /// The PLC wrote the machine's pose: position (m, roadway frame) and the machine
    /// file's three navigation angles (degrees), at `stamp_ns` (ns since 1970).
    fn pose(&self, user: &str, pose: [f64; 6], stamp_ns: i64) -> Result<(), String>;
    /// A new plan from the current map, now.
    fn request_plan(&self, user: &str) -> Result<String, String>;
    /// Release plan `plan_id`.
    fn approve(&self, user: &str, plan_id: u64) -> Result<String, String>;
    /// The controller takes setpoint `index` of the released plan `plan_id`.
    fn acknowledge(&self, user: &str, plan_id: u64, index: u32) -> Result<String, String>;
    /// Withdraw the current plan.
    fn abort(&self, user: &str) -> Result<String, String>;
    /// The heartbeat was lost (`Some(why)`), or is back (`None`).
    fn heartbeat(&self, lost: Option<String>);
}

/// How to run the server.
#[derive(Clone, Debug)]
pub struct Options {
    /// Where it listens (`opc.tcp://ADDR/`).
    pub addr: SocketAddr,
    /// Its PKI folder (own certificate and key, trusted and rejected client certificates).
    pub pki_dir: PathBuf,
    /// Who may log in.
    pub users: Users,
    /// What anonymous sessions may do.
    pub anonymous: Anonymous,
    /// A heartbeat that does not change for this long is lost.
    pub heartbeat_timeout: Duration,
}

/// A running server.
pub struct Controller {
    nodes: Arc<InMemoryNodeManager<Nodes>>,
    handle: opcua::server::ServerHandle,
    thread: Option<JoinHandle<()>>,
    /// Its endpoint URL.
    pub url: String,
}

/// An endpoint; which tokens it takes is the authenticator's (`auth.rs`), not the
/// crate's user-token table.
fn endpoint(policy: SecurityPolicy, mode: MessageSecurityMode) -> ServerEndpoint {
    ServerEndpoint::from(("/", policy, mode, &[] as &[&str]))
}

impl Controller {
    /// Starts the server on its own runtime thread; returns once it listens.
    pub fn start(opts: Options, handler: Arc<dyn Handler>) -> Result<Controller> {
        std::fs::create_dir_all(&opts.pki_dir)
            .with_context(|| format!("cannot create {}", opts.pki_dir.display()))?;
        let heartbeat = Arc::new(Heartbeat::new(opts.heartbeat_timeout));
        let gate = Arc::new(auth::Gate::new(opts.users.clone(), opts.anonymous));
        let url = format!("opc.tcp://{}/", opts.addr);
        let mut b = ServerBuilder::new()
            .application_name("cutmap live")
            .application_uri("urn:cutmap:live:server")
            .product_uri("urn:cutmap")
            .create_sample_keypair(true)
            .certificate_path("own/cert.der")
            .private_key_path("private/private.pem")
            .pki_dir(&opts.pki_dir)
            .trust_client_certs(false)
            .host(opts.addr.ip().to_string())
            .port(opts.addr.port())
            .discovery_urls(vec![url.clone()])
            .max_sessions(16)
            // Sessions a client made and left (even unactivated) hold a slot this long.
            .max_session_timeout_ms(30_000)
            .diagnostics_enabled(false)
            .with_authenticator(gate)
            .with_node_manager(InMemoryNodeManagerBuilder::new(NodesBuilder {
                handler: handler.clone(),
                heartbeat: heartbeat.clone(),
            }))
            .add_endpoint(
                "basic256sha256_sign",
                endpoint(SecurityPolicy::Basic256Sha256, MessageSecurityMode::Sign),
            )
            .add_endpoint(
                "basic256sha256_sign_encrypt",
                endpoint(
                    SecurityPolicy::Basic256Sha256,
                    MessageSecurityMode::SignAndEncrypt,
                ),
            );
        if opts.anonymous == Anonymous::Read {
            b = b.add_endpoint(
                "none",
                endpoint(SecurityPolicy::None, MessageSecurityMode::None),
            );
        }
        // Every value is set when the live state is written (a few times a second), so a
        // client asking for a sampling interval of 0 gets each change as it is set; one
        // asking for more gets the held changes from the sampler (`Nodes::resample`).
        b.limits_mut().subscriptions.min_sampling_interval_ms = 0.0;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .max_blocking_threads(2)
            .thread_name("cutmap-opcua")
            .enable_all()
            .build()
            .context("cannot start the OPC UA server's runtime")?;
        // The server starts its samplers as it is built: inside the runtime.
        let entered = rt.enter();
        let (server, handle) = b
            .build()
            .map_err(|e| anyhow!("the OPC UA server's configuration is invalid: {e}"))?;
        keep_key_private(&opts.pki_dir.join("private/private.pem"));
        let nodes = handle
            .node_managers()
            .get_of_type::<InMemoryNodeManager<Nodes>>()
            .ok_or_else(|| anyhow!("the OPC UA server has no cutmap node manager"))?;
        drop(entered);
        let listener = rt
            .block_on(tokio::net::TcpListener::bind(opts.addr))
            .with_context(|| format!("--opcua {}: cannot listen", opts.addr))?;
        tracing::info!(target: "cutmap::opcua", "OPC UA server at {url} (Basic256Sha256 Sign and SignAndEncrypt{}), PKI in {}", if opts.anonymous == Anonymous::Read { "; anonymous read-only, also without security" } else { "" }, opts.pki_dir.display());
        handler.heartbeat(heartbeat.fault());
        let (n2, h2, hb) = (nodes.clone(), handle.clone(), heartbeat);
        let rejected = opts.pki_dir.join("rejected");
        let thread = std::thread::Builder::new()
            .name("cutmap-opcua".into())
            .spawn(move || {
                rt.block_on(async move {
                    let token = h2.token().clone();
                    let watch =
                        tokio::spawn(watchdog(n2.clone(), hb, handler, token.clone(), rejected));
                    let sample = tokio::spawn(sampler(n2, token.clone()));
                    if let Err(e) = server.run_with(listener).await {
                        tracing::error!(target: "cutmap::opcua", "the OPC UA server stopped: {e}");
                    }
                    token.cancel();
                    let _ = watch.await;
                    let _ = sample.await;
                });
            })
            .context("cannot start the OPC UA thread")?;
        Ok(Controller {
            nodes,
            handle,
            thread: Some(thread),
            url,
        })
    }

    /// Publishes `outputs` (one update; subscribers are told).
    pub fn publish(&self, outputs: &Outputs) {
        for e in outputs.errors() {
            tracing::error!(target: "cutmap::opcua", "not published: {e}");
        }
        let n = self.nodes.inner();
        let updates: Vec<_> = outputs
            .values
            .iter()
            .map(|(v, x)| (n.var_id(v.folder, v.name), x.variant()))
            .collect();
        n.apply(&mut self.nodes.address_space().write(), &updates);
    }

    /// Stops the server (sessions are closed) and waits for its thread.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.handle.cancel();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Controller {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// The server's private key is for this user only (the crate writes it with the umask).
fn keep_key_private(key: &std::path::Path) {
    use std::os::unix::fs::PermissionsExt;
    if key.is_file() {
        if let Err(e) = std::fs::set_permissions(key, std::fs::Permissions::from_mode(0o600)) {
            tracing::warn!(target: "cutmap::opcua", "cannot make {} private: {e}", key.display());
        }
    }
}

/// Rejected client certificates kept at most (the newest): unknown clients cannot fill
/// the disk.
pub const KEEP_REJECTED: usize = 32;

/// Deletes all but the newest [`KEEP_REJECTED`] files of `dir`.
fn prune_rejected(dir: &std::path::Path) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    let mut files: Vec<(std::time::SystemTime, PathBuf)> = rd
        .filter_map(|e| e.ok())
        .filter_map(|e| Some((e.metadata().ok()?.modified().ok()?, e.path())))
        .collect();
    if files.len() <= KEEP_REJECTED {
        return;
    }
    files.sort();
    let n = files.len() - KEEP_REJECTED;
    for (_, p) in files.into_iter().take(n) {
        let _ = std::fs::remove_file(p);
    }
    tracing::warn!(target: "cutmap::opcua", "{n} older rejected client certificates deleted from {} (kept {KEEP_REJECTED})", dir.display());
}

/// How often every variable is sampled for the subscriptions (`Nodes::resample`).
pub const SAMPLE_PERIOD: Duration = Duration::from_millis(25);

/// Samples every variable each [`SAMPLE_PERIOD`] until the server stops.
async fn sampler(
    nodes: Arc<InMemoryNodeManager<Nodes>>,
    token: tokio_util::sync::CancellationToken,
) {
    let ids = nodes.inner().variable_ids();
    let mut tick = tokio::time::interval(SAMPLE_PERIOD);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = token.cancelled() => return,
            _ = tick.tick() => {}
        }
        nodes.inner().resample(&nodes.address_space().read(), &ids);
    }
}

/// Watches the heartbeat (every 100 ms) and tells the handler and the model.
async fn watchdog(
    nodes: Arc<InMemoryNodeManager<Nodes>>,
    hb: Arc<Heartbeat>,
    handler: Arc<dyn Handler>,
    token: tokio_util::sync::CancellationToken,
    rejected: PathBuf,
) {
    let mut tick = tokio::time::interval(Duration::from_millis(100));
    let show = |lost: Option<&str>| {
        let n = nodes.inner();
        n.apply(
            &mut nodes.address_space().write(),
            &[
                (
                    n.var_id("Faults", "HeartbeatLost"),
                    Variant::Boolean(lost.is_some()),
                ),
                (
                    n.var_id("Faults", "Message"),
                    Variant::from(lost.unwrap_or_default()),
                ),
            ],
        );
    };
    // The model is built as the server starts running: show the fault once it is there.
    let probe = nodes.inner().var_id("Faults", "HeartbeatLost");
    while nodes.address_space().read().find(&probe).is_none() {
        tokio::select! {
            _ = token.cancelled() => return,
            _ = tokio::time::sleep(Duration::from_millis(10)) => {}
        }
    }
    show(hb.fault().as_deref());
    let mut ticks = 0u64;
    loop {
        tokio::select! {
            _ = token.cancelled() => return,
            _ = tick.tick() => {}
        }
        ticks += 1;
        if ticks.is_multiple_of(50) {
            let dir = rejected.clone();
            let _ = tokio::task::spawn_blocking(move || prune_rejected(&dir)).await;
        }
        match hb.check(Instant::now()) {
            Some(Change::Lost(why)) => {
                tracing::warn!(target: "cutmap::opcua", "{why}: a released plan is withdrawn");
                handler.heartbeat(Some(why.clone()));
                show(Some(&why));
            }
            Some(Change::Back) => {
                tracing::info!(target: "cutmap::opcua", "the controller's heartbeat is back");
                handler.heartbeat(None);
                show(None);
            }
            None => {}
        }
    }
}
