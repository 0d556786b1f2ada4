//! Where a message is from, and the keys: `cutmap/v1/<site>/<roadway>/<machine>/<kind>`.
//!
//! Each part is a name a surveyor gives (`north`, `r12`, `ebz-7`): letters, digits, `-`
//! and `_`, 1 to 64 of them — nothing a key expression reads as structure (`/`, `*`, `$`,
//! `?`, `#`, `+`), so a subscriber's `cutmap/v1/north/**` or an MQTT ACL on
//! `cutmap/v1/north/r12/#` means what it says.

use serde::{Deserialize, Serialize};

/// The message set's version: the second part of every key and the `v` of every envelope.
pub const VERSION: u32 = 1;
/// Every key starts with this.
pub const KEY_PREFIX: &str = "cutmap/v1";

/// A site, a roadway of it, a machine driving it.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Origin {
    /// The site (a mine, or a district of one).
    pub site: String,
    /// The roadway.
    pub roadway: String,
    /// The machine.
    pub machine: String,
}

/// A name that cannot be a key part.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{field} {found:?}: expected 1 to 64 letters, digits, '-' or '_'")]
pub struct OriginError {
    /// `site`, `roadway` or `machine`.
    pub field: &'static str,
    /// What was given.
    pub found: String,
}

fn check(field: &'static str, s: &str) -> Result<(), OriginError> {
    let ok = (1..=64).contains(&s.len())
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if ok {
        Ok(())
    } else {
        Err(OriginError {
            field,
            found: s.chars().take(80).collect(),
        })
    }
}

impl Origin {
    /// An origin of checked names.
    pub fn new(site: &str, roadway: &str, machine: &str) -> Result<Origin, OriginError> {
        check("site", site)?;
        check("roadway", roadway)?;
        check("machine", machine)?;
        Ok(Origin {
            site: site.into(),
            roadway: roadway.into(),
            machine: machine.into(),
        })
    }

    /// Checks the names of an origin built field by field (a decoded one).
    pub fn validate(&self) -> Result<(), OriginError> {
        check("site", &self.site)?;
        check("roadway", &self.roadway)?;
        check("machine", &self.machine)
    }

    /// `cutmap/v1/<site>/<roadway>/<machine>`.
    pub fn key_base(&self) -> String {
        format!(
            "{KEY_PREFIX}/{}/{}/{}",
            self.site, self.roadway, self.machine
        )
    }

    /// The key of this machine's messages of `kind` (`scan`, `sections`, `plan`).
    pub fn key(&self, kind: &str) -> String {
        format!("{}/{kind}", self.key_base())
    }

    /// The key of this machine's history (a Zenoh queryable: `?since=N` answers every
    /// message after `seq` N still in the machine's outbox).
    pub fn history_key(&self) -> String {
        self.key("history")
    }

    /// What a site's subscriber listens to: every machine's messages.
    pub fn site_messages(site: &str) -> String {
        format!("{KEY_PREFIX}/{site}/*/*/*")
    }

    /// The same as an MQTT topic filter (`+` for one level; the names hold no level or
    /// wildcard character, so a key is its own topic).
    pub fn site_topics(site: &str) -> String {
        format!("{KEY_PREFIX}/{site}/+/+/+")
    }

    /// Every machine's history queryable of a site.
    pub fn site_histories(site: &str) -> String {
        format!("{KEY_PREFIX}/{site}/*/*/history")
    }

    /// Reads a message key back: the origin and the kind.
    pub fn parse_key(key: &str) -> Result<(Origin, String), String> {
        let rest = key
            .strip_prefix(KEY_PREFIX)
            .and_then(|r| r.strip_prefix('/'))
            .ok_or_else(|| format!("key {key:?}: expected it to start with {KEY_PREFIX}/"))?;
        let parts: Vec<&str> = rest.split('/').collect();
        let [site, roadway, machine, kind] = parts[..] else {
            return Err(format!(
                "key {key:?}: expected {KEY_PREFIX}/<site>/<roadway>/<machine>/<kind>, found {} parts after {KEY_PREFIX}",
                parts.len()
            ));
        };
        let o = Origin::new(site, roadway, machine).map_err(|e| format!("key {key:?}: {e}"))?;
        Ok((o, kind.to_string()))
    }
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}/{}", self.site, self.roadway, self.machine)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_that_are_key_structure_are_refused() {
        for bad in ["", "a/b", "*", "r**", "$x", "a b", "é", &"x".repeat(65)] {
            let e = Origin::new("s", bad, "m").unwrap_err();
            assert_eq!(e.field, "roadway", "{bad:?}");
        }
        assert!(Origin::new("north-1", "R_12", "ebz7").is_ok());
    }

    #[test]
    fn a_key_reads_back_to_its_origin() {
        let o = Origin::new("north", "r12", "ebz-7").unwrap();
        assert_eq!(
            Origin::parse_key(&o.key("sections")).unwrap(),
            (o.clone(), "sections".into())
        );
        assert!(Origin::parse_key("cutmap/v1/north/r12/scan").is_err());
        assert!(Origin::parse_key("cutmap/v2/north/r12/m/scan").is_err());
    }
}
