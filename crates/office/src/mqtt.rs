//! The office's MQTT side: the machines' messages from a broker (`[publish.mqtt]` of
//! `cutmap live`, docs/messages.md), for a site whose machines reach the office through
//! the mine's broker rather than a Zenoh router.
//!
//! Delivery is the broker's: QoS 1 on a persistent session (`clean_session = false`, one
//! client id per office), and a message is acknowledged only once the writer's batch that
//! holds it is committed (or it is refused). What an office killed mid-ingest held
//! unacknowledged, and what came while it was away, the broker delivers again when that
//! client id reconnects; the store keeps each (origin, seq) once.
//!
//! Several offices share the ingest through an MQTT shared subscription
//! (`$share/<group>/…`, MQTT 5 §4.8.2, which Mosquitto also grants v3.1.1 clients): the
//! broker hands each message to one of the group. Each office then sees only part of a
//! machine's numbers, so there is no gap-driven catch-up here (it would ask for what the
//! others stored); the database is the one record (`cutmap-office status` shows a
//! machine whose count is short of its last seq).
//!
//! Client: `rumqttc` (CRATES.md), built without TLS as in `cutmap live`.

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Duration;

use anyhow::{Context, Result};
use rumqttc::{Client, ConnectionError, Event, MqttOptions, Packet, QoS};

use cutmap_messages::Origin;

use crate::ingest::{Ack, Item};

/// Where and as whom the office subscribes.
#[derive(Clone, Debug)]
pub struct MqttSource {
    /// The broker's host.
    pub host: String,
    /// Its port.
    pub port: u16,
    /// User name and password, or none.
    pub credentials: Option<(String, String)>,
    /// This office's client id: its session on the broker (what it missed waits there).
    pub client_id: String,
    /// The shared subscription's group, or none (this office gets every message).
    pub group: Option<String>,
}

impl MqttSource {
    /// The topic filter: the site's messages, shared by the group if there is one.
    pub fn filter(&self, site: &str) -> String {
        let topics = Origin::site_topics(site);
        match &self.group {
            Some(g) => format!("$share/{g}/{topics}"),
            None => topics,
        }
    }
}

/// The subscription; dropping it disconnects (what is unacknowledged stays on the broker).
pub(crate) struct MqttIntake {
    client: Client,
    stop: Arc<AtomicBool>,
}

impl Drop for MqttIntake {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.client.try_disconnect();
    }
}

/// Connects, subscribes (again after every reconnect) and feeds `tx` with each message and
/// the acknowledgement to send once it is stored.
pub(crate) fn start(
    s: &MqttSource,
    site: &str,
    tx: mpsc::SyncSender<Item>,
    queued: Arc<AtomicUsize>,
) -> Result<MqttIntake> {
    let at = format!("{}:{}", s.host, s.port);
    let mut opts = MqttOptions::new(&s.client_id, &s.host, s.port);
    opts.set_keep_alive(Duration::from_secs(30));
    opts.set_clean_session(false);
    opts.set_manual_acks(true);
    // The message set's own cap (16 MiB): rumqttc's default is 10 kB, less than a window.
    opts.set_max_packet_size(16 << 20, 16 << 20);
    if let Some((user, password)) = &s.credentials {
        opts.set_credentials(user, password);
    }
    let (client, mut connection) = Client::new(opts, 1024);
    let filter = s.filter(site);
    let stop = Arc::new(AtomicBool::new(false));
    // An acknowledgement names a packet id of one connection: after a reconnect the
    // broker sends the unacknowledged again, and an old id must not acknowledge a new one.
    let connection_no = Arc::new(AtomicU64::new(0));
    let (c, stopping, who) = (client.clone(), stop.clone(), s.client_id.clone());
    std::thread::Builder::new()
        .name("mqtt".into())
        .spawn(move || {
            let mut said = String::new();
            let mut wait = Duration::from_secs(1);
            let mut say = |now: String, error: bool| {
                if now != said {
                    if error {
                        tracing::error!(target: "cutmap::office", "{now}");
                    } else {
                        tracing::info!(target: "cutmap::office", "{now}");
                    }
                    said = now;
                }
            };
            for event in connection.iter() {
                match event {
                    Ok(Event::Incoming(Packet::ConnAck(ack))) => {
                        wait = Duration::from_secs(1);
                        connection_no.fetch_add(1, Ordering::SeqCst);
                        // From the event loop's own thread: never block on its queue.
                        if let Err(e) = c.try_subscribe(filter.as_str(), QoS::AtLeastOnce) {
                            say(format!("MQTT: cannot subscribe to {filter}: {e}"), true);
                        }
                        say(
                            format!(
                                "MQTT: {who} connected to {at} (session kept: {}), subscribing to {filter}",
                                ack.session_present
                            ),
                            false,
                        );
                    }
                    Ok(Event::Incoming(Packet::SubAck(ack))) => {
                        if ack
                            .return_codes
                            .iter()
                            .any(|r| matches!(r, rumqttc::SubscribeReasonCode::Failure))
                        {
                            say(format!("MQTT: the broker {at} refused the subscription to {filter} (its ACL decides)"), true);
                        }
                    }
                    Ok(Event::Incoming(Packet::Publish(p))) => {
                        let key = p.topic.clone();
                        let bytes = p.payload.to_vec();
                        let ack: Option<Ack> = (p.qos != QoS::AtMostOnce).then(|| {
                            let (c, no, now) = (
                                c.clone(),
                                connection_no.clone(),
                                connection_no.load(Ordering::SeqCst),
                            );
                            Box::new(move || {
                                if no.load(Ordering::SeqCst) == now {
                                    let _ = c.try_ack(&p);
                                }
                            }) as Ack
                        });
                        // Blocking: the broker's in-flight window holds the rest back.
                        queued.fetch_add(bytes.len(), Ordering::Relaxed);
                        if tx.send(Item::Raw(key, bytes, ack)).is_err() {
                            break;
                        }
                    }
                    Ok(Event::Outgoing(rumqttc::Outgoing::Disconnect)) => break,
                    Ok(_) => {}
                    Err(e) => {
                        if stopping.load(Ordering::Relaxed) {
                            break;
                        }
                        match e {
                            ConnectionError::ConnectionRefused(code) => say(
                                format!("MQTT: the broker {at} refused {who}: {code:?} (its password file decides)"),
                                true,
                            ),
                            other => say(format!("MQTT: {at} is away ({other}); retrying"), true),
                        }
                        std::thread::sleep(wait);
                        wait = (wait * 2).min(Duration::from_secs(10));
                    }
                }
            }
        })
        .context("cannot start the MQTT thread")?;
    tracing::info!(target: "cutmap::office", "MQTT: {} to {}:{}", s.client_id, s.host, s.port);
    Ok(MqttIntake { client, stop })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_filter_is_the_site_shared_by_the_group() {
        let mut s = MqttSource {
            host: "h".into(),
            port: 1883,
            credentials: None,
            client_id: "o".into(),
            group: None,
        };
        assert_eq!(s.filter("north"), "cutmap/v1/north/+/+/+");
        s.group = Some("offices".into());
        assert_eq!(s.filter("north"), "$share/offices/cutmap/v1/north/+/+/+");
    }
}
