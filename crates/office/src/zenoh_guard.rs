//! Who may reach the office over Zenoh, enforced by Zenoh itself:
//!
//! - **Authentication.** `--zenoh-users FILE` is Zenoh's user–password dictionary (one
//!   `user:password` a line): every link opened to the office must prove one of them
//!   (Zenoh's `usrpwd` handshake, an HMAC of the password over the office's nonce; the
//!   password never crosses the link). A link without, or with a wrong one, is closed in
//!   the handshake. So the machines connect to the office (`[zenoh] connect`, `user`,
//!   `password_file` in their live.toml): the side that accepts is the side that checks.
//! - **Access control.** Each user is a machine: Zenoh's ACL (default deny) lets user `M`
//!   put, reply and declare a queryable only under `cutmap/v1/<site>/*/M/**` — its own
//!   messages and history, on whatever roadway it is driving — and lets the office
//!   subscribe and query the site (and be told what a peer listens to). A machine that
//!   knows its own password still cannot speak for another.
//!
//! Zenoh says it refused only in its own debug (handshake) and trace (ACL) events, so
//! [`Refusals`] picks those events out of the log stream and hands them to a thread that
//! logs each different one once an hour as the office's warning, at most 10 lines a
//! second, and counts the rest every 10 s (a forger cannot flood the log). Zenoh names
//! neither the address nor the user of a link it refuses in the handshake, so neither
//! can the office; a refused message names the peer's user.
//!
//! Zenoh logs its whole configuration, passwords included, at debug level: the office's
//! log never shows Zenoh's session debug events, whatever `RUST_LOG` says. The texts
//! matched are Zenoh 1.10's; `crates/office/tests/links.rs` fails if a Zenoh upgrade
//! changes them.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use serde_json::json;

/// The users of a dictionary file, checked as Zenoh reads it.
#[derive(Clone, Debug)]
pub struct Users {
    /// The file (absolute: Zenoh reads it again).
    pub file: PathBuf,
    /// Its user names, in file order.
    pub names: Vec<String>,
}

impl Users {
    /// Reads and checks the file: `user:password` a line (blank lines skipped), each user a
    /// machine id (it becomes a chunk of the ACL's key expressions) and given once.
    pub fn read(file: &Path) -> Result<Users> {
        let text = read_small(file).with_context(|| format!("--zenoh-users {}", file.display()))?;
        let mut names: Vec<String> = Vec::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            let at = || format!("{} line {}", file.display(), n + 1);
            let Some((user, password)) = line.split_once(':') else {
                bail!("{}: expected user:password, found no ':'", at());
            };
            let user = user.trim();
            if password.trim().is_empty() {
                bail!("{}: user {user:?} has an empty password", at());
            }
            // The user is the machine id its messages carry (and a chunk of the ACL's
            // key expressions): the message set's rule for one.
            if let Err(e) = cutmap_messages::Origin::new("site", "roadway", user) {
                bail!("{}: user {user:?} is not a machine id: {e}", at());
            }
            if names.iter().any(|u| u == user) {
                bail!("{}: user {user:?} given twice", at());
            }
            names.push(user.to_string());
        }
        if names.is_empty() {
            bail!("{}: no users: expected user:password lines", file.display());
        }
        let file = std::path::absolute(file)
            .with_context(|| format!("--zenoh-users {}", file.display()))?;
        Ok(Users { file, names })
    }
}

/// A file of at most 16 MiB, read whole: a regular file only (a FIFO or a device would
/// hang the office or fill its memory).
fn read_small(file: &Path) -> Result<String> {
    use std::io::Read;
    const MAX: u64 = 16 << 20;
    let meta = std::fs::metadata(file)?;
    if !meta.is_file() {
        bail!("not a regular file");
    }
    if meta.len() > MAX {
        bail!("{} bytes: expected at most {MAX}", meta.len());
    }
    let mut text = String::new();
    std::fs::File::open(file)?
        .take(MAX)
        .read_to_string(&mut text)
        .context("expected UTF-8 text")?;
    Ok(text)
}

/// What the office presents when it opens a link to a peer that checks (a machine or a
/// router with a dictionary).
#[derive(Clone)]
pub struct Credentials {
    /// The user name.
    pub user: String,
    password: String,
}

impl Credentials {
    /// The user, and the password from the first line of `file`.
    pub fn read(user: &str, file: &Path) -> Result<Credentials> {
        let text = read_small(file)
            .with_context(|| format!("--zenoh-password-file {}", file.display()))?;
        let password = text.lines().next().unwrap_or("").trim().to_string();
        if password.is_empty() {
            bail!(
                "--zenoh-password-file {}: expected the password on its first line, found none",
                file.display()
            );
        }
        if user.trim().is_empty() {
            bail!("--zenoh-user: empty");
        }
        Ok(Credentials {
            user: user.trim().to_string(),
            password,
        })
    }
}

impl std::fmt::Debug for Credentials {
    // The password stays out of logs.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Credentials({:?})", self.user)
    }
}

/// Sets the office's Zenoh configuration: the credentials it presents when it opens a
/// link, and, with `users`, the dictionary it checks and the access control above.
pub fn configure(
    c: &mut zenoh::Config,
    site: &str,
    users: Option<&Users>,
    credentials: Option<&Credentials>,
) -> Result<()> {
    // The error names the setting only: a value may be a password.
    let mut set = |k: &str, v: serde_json::Value| {
        c.insert_json5(k, &v.to_string())
            .map_err(|e| anyhow!("zenoh setting {k}: {e}"))
    };
    if let Some(c) = credentials {
        set("transport/auth/usrpwd/user", json!(c.user))?;
        set("transport/auth/usrpwd/password", json!(c.password))?;
    }
    let Some(users) = users else {
        return Ok(());
    };
    set(
        "transport/auth/usrpwd/dictionary_file",
        json!(users.file.display().to_string()),
    )?;
    set("access_control", acl(site, &users.names))
}

/// The access control: default deny; each machine its own keys in, the site's
/// subscription and queries out.
fn acl(site: &str, users: &[String]) -> serde_json::Value {
    let mut rules = vec![
        json!({
            "id": "office",
            "messages": ["declare_subscriber", "query"],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": [format!("cutmap/v1/{site}/**")],
        }),
        // What a peer listens to (a machine's lidar topics): harmless to be told, since
        // the office publishes nothing; refused, it would only fill the log.
        json!({
            "id": "listening",
            "messages": ["declare_subscriber", "liveliness_token", "declare_liveliness_subscriber"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": ["**"],
        }),
    ];
    let (mut subjects, mut policies) = (Vec::new(), Vec::new());
    for (n, user) in users.iter().enumerate() {
        rules.push(json!({
            "id": format!("own{n}"),
            "messages": ["put", "reply", "declare_queryable"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [format!("cutmap/v1/{site}/*/{user}/**")],
        }));
        subjects.push(json!({ "id": format!("user{n}"), "usernames": [user] }));
        policies.push(json!({
            "rules": ["office", "listening", format!("own{n}")],
            "subjects": [format!("user{n}")],
        }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// Where Zenoh 1.10 says it refused a link in the handshake (debug) or a message by
/// access control (trace).
const HANDSHAKE: &str = "zenoh_transport::unicast::establishment::accept";
const ACL: &str = "zenoh::net::routing::interceptor::access_control";

/// The office's log filter: `RUST_LOG` or the default, never Zenoh's configuration dump
/// (it holds the passwords).
pub fn log_filter(default: &str) -> tracing_subscriber::EnvFilter {
    tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| default.into())
        .add_directive(HIDE_CONFIG.parse().expect("a valid directive"))
}

/// Zenoh 1.10's session logs `Config: {…}` at debug level.
pub const HIDE_CONFIG: &str = "zenoh::api::session=info";

/// The filter that lets only those events reach [`Refusals`] (the office's own log keeps
/// its filter).
pub fn refusal_targets() -> tracing_subscriber::filter::Targets {
    tracing_subscriber::filter::Targets::new()
        .with_target(HANDSHAKE, tracing::Level::DEBUG)
        .with_target(ACL, tracing::Level::TRACE)
}

/// A log layer that passes Zenoh's refusals to a logging thread.
pub struct Refusals {
    tx: mpsc::SyncSender<(bool, String)>,
}

impl Refusals {
    /// The layer, and its thread (it ends when the layer is dropped).
    pub fn start() -> Refusals {
        let (tx, rx) = mpsc::sync_channel::<(bool, String)>(256);
        std::thread::Builder::new()
            .name("zenoh-refusals".into())
            .spawn(move || report(rx))
            .ok();
        Refusals { tx }
    }
}

/// Logs t/// Logs the refusals: each different one once, at most `PER_SECOND` lines a second;
/// repeats and what the cap held back are counted in one line every `SUMMARY`.
fn report(rx: mpsc::Receiver<(bool, String)>) {
    const PER_SECOND: u32 = 10;
    const SUMMARY: Duration = Duration::from_secs(10);
    // A refusal logged is logged again after an hour (a wrong password today is news
    // even if one was logged last week).
    const AGAIN: Duration = Duration::from_secs(3600);
    let mut seen: std::collections::HashMap<String, Instant> = Default::default();
    let (mut second, mut said) = (Instant::now(), 0u32);
    let (mut summary, mut repeats, mut held) = (Instant::now(), 0u64, 0u64);
    loop {
        let got = rx.recv_timeout(Duration::from_secs(1));
        if let Ok((link, text)) = &got {
            let line = if *link {
                format!("refused a Zenoh link: {text}")
            } else {
                format!("refused by Zenoh access control: {text}")
            };
            if second.elapsed() >= Duration::from_secs(1) {
                (second, said) = (Instant::now(), 0);
            }
            if seen.get(&line).is_some_and(|t| t.elapsed() < AGAIN) {
                repeats += 1;
            } else if said < PER_SECOND {
                tracing::warn!(target: "cutmap::office", "{line}");
                said += 1;
                if seen.len() >= 10_000 {
                    seen.retain(|_, t| t.elapsed() < AGAIN);
                    if seen.len() >= 10_000 {
                        seen.clear();
                    }
                }
                seen.insert(line, Instant::now());
            } else {
                held += 1;
            }
        }
        let gone = matches!(got, Err(mpsc::RecvTimeoutError::Disconnected));
        if (summary.elapsed() >= SUMMARY || gone) && repeats + held > 0 {
            tracing::warn!(
                target: "cutmap::office",
                "refused by Zenoh in the last {:.0} s: {repeats} more like those logged, {held} others not logged",
                summary.elapsed().as_secs_f64()
            );
            (repeats, held) = (0, 0);
        }
        if summary.elapsed() >= SUMMARY {
            summary = Instant::now();
        }
        if gone {
            return;
        }
    }
}

/// How many decisions Zenoh 1.10 makes when it works out a key expression's permissions
/// (one per kind of message; one line each, as each peer is one subject here).
const DECISIONS_PER_CACHE: u32 = 9;

std::thread_local! {
    /// The key expression whose permissions Zenoh is working out on this thread, and how
    /// many of its decisions are still to come.
    static CACHING: std::cell::RefCell<Option<(String, u32)>> = const { std::cell::RefCell::new(None) };
}

/// Whether a Zenoh access-control event is a refusal of a message. When a peer declares a
/// key expression, Zenoh works out every permission on it at once ("caching permissions
/// for `K`", then one decision per kind of message, "… on K"), refused or not; those are
/// not refusals of anything sent. What it refuses when a message comes is a decision on
/// the message's key ("Using cached result: … is unauthorized to …", or one made then).
fn acl_refusal(text: &str) -> bool {
    CACHING.with(|c| {
        let mut c = c.borrow_mut();
        if let Some(rest) = text
            .strip_prefix("ACL (ingress): caching permissions for `")
            .or_else(|| text.strip_prefix("ACL (egress): caching permissions for `"))
        {
            *c = rest
                .split('`')
                .next()
                .map(|k| (k.to_string(), DECISIONS_PER_CACHE));
            return false;
        }
        if let Some((k, left)) = c.as_mut() {
            if *left > 0
                && !text.starts_with("Using cached result")
                && text.ends_with(&format!(" on {k}"))
            {
                *left -= 1;
                return false;
            }
        }
        *c = None;
        text.contains(" is unauthorized to ")
    })
}

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for Refusals {
    fn on_event(&self, event: &tracing::Event<'_>, _: tracing_subscriber::layer::Context<'_, S>) {
        let target = event.metadata().target();
        let mut text = String::new();
        event.record(&mut Message(&mut text));
        let link = target.starts_with(HANDSHAKE);
        let refused = if link {
            text.contains("UsrPwd")
        } else {
            acl_refusal(&text)
        };
        if refused {
            // Zenoh's errors end with where in its source they were made: not for a log.
            if let Some(at) = text.rfind(" at ").filter(|&a| text[a..].contains(".rs:")) {
                text.truncate(at);
            }
            // A full queue drops the line, never the office's work.
            let _ = self.tx.try_send((link, text));
        }
    }
}

/// The `message` field of an event.
struct Message<'a>(&'a mut String);

impl tracing::field::Visit for Message<'_> {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            use std::fmt::Write;
            let _ = write!(self.0, "{value:?}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Result<Users, String> {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("users.txt");
        std::fs::write(&f, text).unwrap();
        Users::read(&f).map_err(|e| e.to_string())
    }

    #[test]
    fn a_dictionary_is_read_as_zenoh_reads_it_and_bad_lines_are_named() {
        let u = read("m0:pw0\n\n  m1 : pw1 \n").unwrap();
        assert_eq!(u.names, ["m0", "m1"]);
        for (text, want) in [
            ("m0:pw\nm1\n", "line 2: expected user:password"),
            ("m0:\n", "line 1: user \"m0\" has an empty password"),
            ("r0/m0:pw\n", "line 1: user \"r0/m0\" is not a machine id"),
            ("a b:pw\n", "line 1: user \"a b\" is not a machine id"),
            ("**:pw\n", "line 1: user \"**\" is not a machine id"),
            ("m0:a\nm0:b\n", "line 2: user \"m0\" given twice"),
            ("\n\n", "no users"),
        ] {
            let e = read(text).unwrap_err();
            assert!(e.contains(want), "{text:?}: {e}");
        }
    }

    #[test]
    fn permissions_worked_out_for_a_declaration_are_not_refusals() {
        let who = "c6 on Interface(lo)+Username(m0)+Transport(Tcp)+c6";
        assert!(!acl_refusal(
            "ACL (ingress): caching permissions for `cutmap/v1/north` ..."
        ));
        assert!(!acl_refusal(&format!(
            "{who} is unauthorized to Query (ingress) on cutmap/v1/north"
        )));
        assert!(!acl_refusal(&format!(
            "{who} is unauthorized to Put (ingress) on cutmap/v1/north"
        )));
        // A message on another key, refused when it came: a refusal.
        assert!(acl_refusal(&format!(
            "{who} is unauthorized to Put (ingress) on cutmap/v1/north/r1/m1/scan"
        )));
        assert!(acl_refusal(
            "Using cached result: c6 is unauthorized to Put (ingress) on cutmap/v1/north"
        ));
        assert!(!acl_refusal(&format!(
            "{who} is authorized to Put (ingress) on cutmap/v1/north/r0/m0/scan"
        )));
    }

    #[test]
    fn each_machine_may_put_only_its_own_keys() {
        let mut c = zenoh::Config::default();
        let users = Users {
            file: "/x/users.txt".into(),
            names: vec!["m0".into(), "m1".into()],
        };
        configure(&mut c, "north", Some(&users), None).unwrap();
        let v = acl("north", &users.names);
        assert_eq!(v["default_permission"], "deny");
        assert_eq!(v["rules"][2]["key_exprs"][0], "cutmap/v1/north/*/m0/**");
        assert_eq!(v["policies"][1]["subjects"][0], "user1");
        assert_eq!(v["policies"][1]["rules"][2], "own1");
    }
}
