//! The message set to an MQTT broker too (`[publish.mqtt]`, docs/messages.md), for the
//! mine's telemetry systems: every outbox message, as the same JSON line, under its key as
//! topic (`cutmap/v1/<site>/<roadway>/<machine>/<kind>`: the names' characters are chosen
//! so that MQTT reads no wildcard or level in them), with the configured QoS, no retain.
//!
//! The broker decides who may publish what (Mosquitto's password file and ACL): a machine
//! it refuses is logged here, once per refusal, and the machine goes on mapping. The
//! client is `rumqttc` (CRATES.md: without its default TLS build). While the broker is
//! away, up to `queue` messages wait in the client and are sent on reconnect; past that
//! the newest are dropped and counted. MQTT is the telemetry copy: the complete record is
//! the outbox, which the office reads over Zenoh (`…/history?since=N`).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Duration;

use anyhow::{Context, Result};
use rumqttc::{Client, ConnectionError, Event, MqttOptions, Packet, QoS};

use crate::config::MqttSettings;
use crate::outbox::Outbox;

/// The connection to the broker; dropping it sends what is queued, then disconnects.
pub struct MqttLink {
    client: Client,
    stop: Arc<AtomicBool>,
    done: mpsc::Receiver<()>,
    broker: String,
    dropped: Arc<AtomicU64>,
}

/// Sends every outbox message to the broker from now on.
pub fn attach(s: &MqttSettings, outbox: &mut Outbox) -> Result<MqttLink> {
    let broker = format!("{}:{}", s.host, s.port);
    let mut opts = MqttOptions::new(&s.client_id, &s.host, s.port);
    opts.set_keep_alive(Duration::from_secs(30));
    // The message set's own cap (16 MiB): rumqttc's default is 10 kB, less than a window.
    opts.set_max_packet_size(16 << 20, 16 << 20);
    if let Some((user, password)) = &s.credentials {
        opts.set_credentials(user, password);
    }
    let qos = match s.qos {
        0 => QoS::AtMostOnce,
        1 => QoS::AtLeastOnce,
        _ => QoS::ExactlyOnce,
    };
    let (client, mut connection) = Client::new(opts, s.queue);
    let stop = Arc::new(AtomicBool::new(false));
    let (done_tx, done) = mpsc::channel();
    let (who, at) = (s.client_id.clone(), broker.clone());
    let stopping = stop.clone();
    std::thread::Builder::new()
        .name("mqtt".into())
        .spawn(move || {
            // One line per change (up, refused, away), not one per retry.
            let mut said = String::new();
            // Retries back off, 1 s doubling to 10 s, so a refused machine does not knock
            // on the broker every second; a connection resets it.
            let mut wait = Duration::from_secs(1);
            let mut say = |now: String, error: bool| {
                if now != said {
                    if error {
                        tracing::error!(target: "cutmap::publish", "{now}");
                    } else {
                        tracing::info!(target: "cutmap::publish", "{now}");
                    }
                    said = now;
                }
            };
            for event in connection.iter() {
                match event {
                    Ok(Event::Incoming(Packet::ConnAck(_))) => {
                        wait = Duration::from_secs(1);
                        say(format!("MQTT: {who} connected to {at}"), false)
                    }
                    Ok(Event::Outgoing(rumqttc::Outgoing::Disconnect)) => break,
                    Ok(_) => {}
                    Err(e) => {
                        if stopping.load(Ordering::Relaxed) {
                            break;
                        }
                        match e {
                            ConnectionError::ConnectionRefused(code) => say(
                                format!("MQTT: the broker {at} refused {who}: {code:?} (its password file and ACL decide; nothing is published there)"),
                                true,
                            ),
                            other => say(
                                format!("MQTT: {at} is away ({other}); retrying, messages wait in the client"),
                                true,
                            ),
                        }
                        std::thread::sleep(wait);
                        wait = (wait * 2).min(Duration::from_secs(10));
                    }
                }
            }
            let _ = done_tx.send(());
        })
        .context("cannot start the MQTT thread")?;
    let dropped = Arc::new(AtomicU64::new(0));
    let (c, n) = (client.clone(), dropped.clone());
    outbox.add_sink(Box::new(move |key, bytes| {
        if c.try_publish(key, qos, false, bytes.to_vec()).is_err() {
            let k = n.fetch_add(1, Ordering::Relaxed) + 1;
            if k == 1 || k.is_multiple_of(1000) {
                tracing::warn!(target: "cutmap::publish", "MQTT: the client's queue is full (the broker away or refusing): {k} messages not sent there (the outbox has them)");
            }
        }
    }));
    tracing::info!(target: "cutmap::publish", "MQTT: publishing to {broker} as {}", s.client_id);
    Ok(MqttLink {
        client,
        stop,
        done,
        broker,
        dropped,
    })
}

impl Drop for MqttLink {
    fn drop(&mut self) {
        // The disconnect queues behind the messages still waiting, so they go first; a
        // broker that is away gets 3 s.
        let _ = self.client.try_disconnect();
        if self.done.recv_timeout(Duration::from_secs(3)).is_err() {
            tracing::warn!(target: "cutmap::publish", "MQTT: {} did not take the last messages within 3 s (away or refusing)", self.broker);
        }
        self.stop.store(true, Ordering::Relaxed);
        let n = self.dropped.load(Ordering::Relaxed);
        if n > 0 {
            tracing::warn!(target: "cutmap::publish", "MQTT: {n} messages were not sent to {} (the client's queue was full)", self.broker);
        }
    }
}
