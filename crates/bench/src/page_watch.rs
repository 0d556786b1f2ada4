//! `cutmap-bench live --page`: an operator's page kept open during the run — logged in,
//! subscribed to the state events, fetching the unrolled map's changed slices after every
//! event as the page's script does — to measure what publishing to the page adds. The
//! HTTP is written out by hand over a `TcpStream` (three requests, `Connection: close`):
//! a client crate would add a dependency for a benchmark's few lines.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};

/// What the open page saw.
#[derive(Debug, Default)]
pub struct Watched {
    /// State written → event received, ms, per event.
    pub delays_ms: Vec<f64>,
    /// Bytes of map fetched after the first load.
    pub map_bytes: u64,
    /// Map fetches after the first load.
    pub map_fetches: u64,
    /// Bytes of the first load.
    pub first_map_bytes: u64,
}

fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

fn request(addr: SocketAddr, head: &str, body: &[u8]) -> Result<(String, Vec<u8>)> {
    let mut s = TcpStream::connect(addr)?;
    s.write_all(head.as_bytes())?;
    s.write_all(body)?;
    let mut all = Vec::new();
    s.read_to_end(&mut all)?;
    let at = all
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or_else(|| anyhow!("no HTTP header in the answer"))?;
    Ok((
        String::from_utf8_lossy(&all[..at]).into_owned(),
        all[at + 4..].to_vec(),
    ))
}

fn map_since(addr: SocketAddr, cookie: &str, since: u32) -> Result<(u32, usize)> {
    let (h, b) = request(
        addr,
        &format!("GET /api/map?since={since} HTTP/1.1\r\nHost: {addr}\r\nCookie: {cookie}\r\nConnection: close\r\n\r\n"),
        b"",
    )?;
    if !h.starts_with("HTTP/1.1 200") || b.len() < 12 {
        bail!("map: {h}");
    }
    Ok((u32::from_le_bytes(b[0..4].try_into()?), b.len()))
}

/// Logs in as `user` and watches until `stop`.
pub fn watch(
    addr: SocketAddr,
    user: &str,
    password: &str,
    stop: &Arc<AtomicBool>,
) -> Result<Watched> {
    let body = serde_json::json!({ "user": user, "password": password }).to_string();
    let (h, _) = request(
        addr,
        &format!(
            "POST /api/login HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
            body.len()
        ),
        body.as_bytes(),
    )?;
    let cookie = h
        .lines()
        .find_map(|l| l.strip_prefix("set-cookie: "))
        .and_then(|c| c.split(';').next())
        .with_context(|| format!("login: {h}"))?
        .to_string();
    let mut w = Watched::default();
    let (mut version, n) = map_since(addr, &cookie, 0)?;
    w.first_map_bytes = n as u64;
    let mut s = TcpStream::connect(addr)?;
    s.write_all(
        format!("GET /api/events HTTP/1.1\r\nHost: {addr}\r\nCookie: {cookie}\r\n\r\n").as_bytes(),
    )?;
    s.set_read_timeout(Some(Duration::from_millis(300)))?;
    let mut r = BufReader::new(s);
    let mut line = String::new();
    while !stop.load(Ordering::Relaxed) {
        line.clear();
        match r.read_line(&mut line) {
            Ok(0) => break,
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(e) => return Err(e.into()),
        }
        // Chunked transfer: data lines arrive whole between the chunk sizes.
        let Some(data) = line.trim_end().strip_prefix("data: ") else {
            continue;
        };
        let now = unix_now();
        let Ok(v) = serde_json::from_str::<serde_json::Value>(data) else {
            continue;
        };
        if let Some(t) = v["updated_unix_s"].as_f64() {
            w.delays_ms.push((now - t) * 1e3);
        }
        let (nv, n) = map_since(addr, &cookie, version)?;
        version = nv;
        w.map_bytes += n as u64;
        w.map_fetches += 1;
    }
    Ok(w)
}
