//! The live input: a Zenoh session (peer or client) subscribed to the cloud and pose
//! topics the way rmw_zenoh lays them out — key `<domain>/<topic>/<dds type>/<type hash>`,
//! CDR payload — so a ROS 2 lidar driver running with `RMW_IMPLEMENTATION=rmw_zenoh_cpp`
//! feeds cutmap with no ROS install on this side.
//!
//! The subscription takes any type hash (`…/<dds type>/*`) and checks it per sample: a
//! publisher of another message definition is refused with both hashes named, not decoded
//! as garbage.

use std::sync::Arc;

use anyhow::{anyhow, Result};
use zenoh::Wait;

use cutmap_io::ros2::{check_type_hash, parse_data_key, subscription_key, MsgType};

use crate::config::{LiveConfig, PoseSource, ZenohSettings};
use crate::intake::{Intake, Received};

/// The Zenoh configuration for these settings.
pub fn zenoh_config(z: &ZenohSettings) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let json = |v: &serde_json::Value| v.to_string();
    // The error names the setting only: a value may be a password.
    let set = |c: &mut zenoh::Config, k: &str, v: String| {
        c.insert_json5(k, &v)
            .map_err(|e| anyhow!("zenoh setting {k}: {e}"))
    };
    set(&mut c, "mode", json(&serde_json::json!(z.mode)))?;
    set(
        &mut c,
        "listen/endpoints",
        json(&serde_json::json!(z.listen)),
    )?;
    set(
        &mut c,
        "connect/endpoints",
        json(&serde_json::json!(z.connect)),
    )?;
    set(
        &mut c,
        "scouting/multicast/enabled",
        json(&serde_json::json!(z.multicast_scouting)),
    )?;
    if let Some((user, password)) = &z.auth.credentials {
        // A machine that proves who it is links where it is told (and to routers), not
        // to every peer it hears of: another machine would refuse it (not in its
        // users_file), every few seconds.
        set(
            &mut c,
            "scouting/gossip/autoconnect",
            json(&serde_json::json!(["router"])),
        )?;
        set(
            &mut c,
            "transport/auth/usrpwd/user",
            json(&serde_json::json!(user)),
        )?;
        set(
            &mut c,
            "transport/auth/usrpwd/password",
            json(&serde_json::json!(password)),
        )?;
    }
    if let Some(f) = &z.auth.users_file {
        set(
            &mut c,
            "transport/auth/usrpwd/dictionary_file",
            json(&serde_json::json!(f.display().to_string())),
        )?;
    }
    Ok(c)
}

/// Opens a Zenoh session.
pub fn open_session(z: &ZenohSettings) -> Result<zenoh::Session> {
    zenoh::open(zenoh_config(z)?).wait().map_err(|e| {
        anyhow!(
            "cannot open the Zenoh session (listen {:?}, connect {:?}): {e}",
            z.listen,
            z.connect
        )
    })
}

/// The subscriptions; dropping it undeclares them.
pub struct Subscriptions {
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
}

/// Subscribes `intake` to the cloud topic and (if configured) the pose topic.
pub fn subscribe(
    session: &zenoh::Session,
    cfg: &LiveConfig,
    intake: Arc<Intake>,
) -> Result<Subscriptions> {
    let mut topics = vec![(cfg.ros.cloud_topic.clone(), MsgType::PointCloud2)];
    if let PoseSource::Topic { topic, ty } = &cfg.ros.pose {
        topics.push((topic.clone(), *ty));
    }
    let domain = cfg.ros.domain;
    let mut subs = Vec::new();
    for (topic, ty) in topics {
        let key = subscription_key(domain, &topic, ty);
        let intake = intake.clone();
        let sub = session
            .declare_subscriber(&key)
            .callback(move |sample| {
                let key = sample.key_expr().as_str();
                let k = match parse_data_key(key) {
                    Ok(k) => k,
                    Err(e) => return intake.refuse(key, &e),
                };
                if let Err(e) = check_type_hash(ty, &k.type_hash) {
                    return intake.refuse(key, &e);
                }
                if k.domain != domain {
                    return intake.refuse(key, &format!("domain {}, expected {domain}", k.domain));
                }
                let log_time_ns = sample
                    .timestamp()
                    .map(|t| t.get_time().as_nanos())
                    .unwrap_or_else(|| (crate::state::unix_now() * 1e9) as u64);
                intake.receive(Received {
                    topic: k.topic,
                    ty,
                    log_time_ns,
                    payload: sample.payload().to_bytes().into_owned(),
                });
            })
            .wait()
            .map_err(|e| anyhow!("cannot subscribe to {key}: {e}"))?;
        tracing::info!(target: "cutmap::live", "subscribed to {key}");
        subs.push(sub);
    }
    Ok(Subscriptions { _subs: subs })
}
