//! Who may use the page: the users file (TOML), roles, and argon2 password hashes.
//!
//! ```toml
//! session_hours = 8          # a login lasts this long (default 8)
//!
//! [[user]]
//! name = "ana"
//! role = "operator"          # viewer: sees; operator: also approves and aborts plans
//! password = "$argon2id$v=19$m=19456,t=2,p=1$…"   # `cutmap live --hash-password`
//! ```
//!
//! Only hashes are kept (PHC strings, argon2id with the `argon2` crate's default cost). A
//! file that holds a plain password, an unknown role or a user twice is refused with the
//! file, the line and the field.

use std::path::Path;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use argon2::password_hash::{PasswordHash, PasswordHasher, SaltString};
use argon2::{Argon2, PasswordVerifier};
use serde::Deserialize;

/// What a user may do.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Sees the page.
    Viewer,
    /// Also approves and aborts plans (commands the machine).
    Operator,
}

/// One user.
#[derive(Clone, Debug)]
pub struct User {
    /// Login name.
    pub name: String,
    /// Role.
    pub role: Role,
    /// PHC string of the password's argon2 hash.
    hash: String,
}

/// The users file.
#[derive(Clone, Debug)]
pub struct Users {
    users: Vec<User>,
    /// How long a login lasts.
    pub session: Duration,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct UsersFile {
    session_hours: Option<f64>,
    #[serde(default)]
    user: Vec<toml::Spanned<UserEntry>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct UserEntry {
    name: String,
    role: Role,
    password: String,
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

impl Users {
    /// Reads and checks a users file.
    pub fn load(path: &Path) -> Result<Users> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the users file {}", path.display()))?;
        Users::parse(&text).with_context(|| format!("{}", path.display()))
    }

    /// Parses a users file's text (errors name the line).
    pub fn parse(text: &str) -> Result<Users> {
        let f: UsersFile = toml::from_str(text).map_err(|e| {
            let at = e.span().map_or(String::new(), |s| {
                format!("line {}: ", line_of(text, s.start))
            });
            anyhow::anyhow!("{at}{}", e.message())
        })?;
        let hours = f.session_hours.unwrap_or(8.0);
        if !(hours.is_finite() && (1.0 / 60.0..=24.0 * 30.0).contains(&hours)) {
            bail!("session_hours = {hours}: expected hours from 1/60 (a minute) to 720");
        }
        let mut users: Vec<User> = Vec::new();
        for e in f.user {
            let line = line_of(text, e.span().start);
            let e = e.into_inner();
            if e.name.is_empty()
                || e.name.len() > 64
                || e.name.chars().any(char::is_control)
                || e.name.trim() != e.name
            {
                bail!(
                    "line {line}: [[user]] name {:?}: expected 1–64 bytes of printable characters, no space at either end",
                    e.name
                );
            }
            if users.iter().any(|u| u.name == e.name) {
                bail!("line {line}: [[user]] name {:?} is given twice", e.name);
            }
            let parsed = PasswordHash::new(&e.password).map_err(|err| {
                anyhow::anyhow!(
                    "line {line}: user {:?}: password is not an argon2 hash ({err}); the file keeps \
                     hashes only — make one with `cutmap live --hash-password`",
                    e.name
                )
            })?;
            if !parsed.algorithm.as_str().starts_with("argon2") {
                bail!(
                    "line {line}: user {:?}: password hash is {}, expected argon2id",
                    e.name,
                    parsed.algorithm
                );
            }
            // A cost the page cannot afford per login (or that is below argon2's floor)
            // would make every login of that name fail or stall the machine.
            let param = |k: &str| parsed.params.get_decimal(k).unwrap_or(0);
            let (m, t, p) = (param("m"), param("t"), param("p"));
            if !(8..=262_144).contains(&m) || !(1..=16).contains(&t) || !(1..=8).contains(&p) {
                bail!(
                    "line {line}: user {:?}: argon2 cost m={m} KiB, t={t}, p={p}: expected m 8–262144, t 1–16, p 1–8 \
                     (make the hash with `cutmap live --hash-password`)",
                    e.name
                );
            }
            users.push(User {
                name: e.name,
                role: e.role,
                hash: e.password,
            });
        }
        if users.is_empty() {
            bail!("no [[user]]: nobody could log in");
        }
        Ok(Users {
            users,
            session: Duration::from_secs_f64(hours * 3600.0),
        })
    }

    /// The user of `name`, if `password` is theirs. Costs one argon2 verification whether
    /// or not the name exists (a wrong name takes as long as a wrong password).
    pub fn verify(&self, name: &str, password: &str) -> Option<&User> {
        let user = self.users.iter().find(|u| u.name == name);
        let hash = user.map_or(dummy_hash(), |u| u.hash.as_str());
        let ok = PasswordHash::new(hash).ok().is_some_and(|h| {
            Argon2::default()
                .verify_password(password.as_bytes(), &h)
                .is_ok()
        });
        user.filter(|_| ok)
    }

    /// The role of user `name` (after a login: sessions keep the name).
    pub fn role_of(&self, name: &str) -> Option<Role> {
        self.users.iter().find(|u| u.name == name).map(|u| u.role)
    }
}

fn dummy_hash() -> &'static str {
    static H: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    H.get_or_init(|| hash_password("not a password anyone has").unwrap_or_default())
}

/// The argon2id hash (PHC string) of `password` with a fresh salt: what the users file
/// keeps.
pub fn hash_password(password: &str) -> Result<String> {
    let mut bytes = [0u8; 16];
    getrandom::getrandom(&mut bytes)
        .map_err(|e| anyhow::anyhow!("no random bytes for the salt: {e}"))?;
    let salt = SaltString::encode_b64(&bytes)
        .map_err(|e| anyhow::anyhow!("cannot encode the salt: {e}"))?;
    Argon2::default()
        .hash_password(password.as_bytes(), &salt)
        .map(|h| h.to_string())
        .map_err(|e| anyhow::anyhow!("cannot hash the password: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hash_verifies_its_password_only() {
        let h = hash_password("s3cret").unwrap();
        let u = Users::parse(&format!(
            "[[user]]\nname = \"ana\"\nrole = \"operator\"\npassword = \"{h}\"\n"
        ))
        .unwrap();
        assert_eq!(
            u.verify("ana", "s3cret").map(|u| u.role),
            Some(Role::Operator)
        );
        assert!(u.verify("ana", "s3cret ").is_none());
        assert!(u.verify("bob", "s3cret").is_none());
        assert_eq!(u.session, Duration::from_secs(8 * 3600));
    }

    #[test]
    fn bad_files_name_the_line() {
        let h = hash_password("x").unwrap();
        let plain = "session_hours = 2\n\n[[user]]\nname = \"ana\"\nrole = \"operator\"\npassword = \"hunter2\"\n";
        let e = format!("{:#}", Users::parse(plain).unwrap_err());
        assert!(
            e.contains("line 3") && e.contains("not an argon2 hash"),
            "{e}"
        );
        let role = format!("[[user]]\nname = \"ana\"\nrole = \"boss\"\npassword = \"{h}\"\n");
        let e = format!("{:#}", Users::parse(&role).unwrap_err());
        assert!(e.contains("line 3") && e.contains("boss"), "{e}");
        let twice = format!(
            "[[user]]\nname = \"a\"\nrole = \"viewer\"\npassword = \"{h}\"\n[[user]]\nname = \"a\"\nrole = \"viewer\"\npassword = \"{h}\"\n"
        );
        let e = format!("{:#}", Users::parse(&twice).unwrap_err());
        assert!(e.contains("line 5") && e.contains("twice"), "{e}");
        let costly = "[[user]]\nname = \"a\"\nrole = \"viewer\"\npassword = \"$argon2id$v=19$m=4000000,t=2,p=1$ZnhIwJvfWcECMcDV1YCdqg$CANABt7gkPppcRCgq22iADEiGDsOCFQZLMfQFT0GLl0\"\n";
        let e = format!("{:#}", Users::parse(costly).unwrap_err());
        assert!(e.contains("line 1") && e.contains("m=4000000"), "{e}");
        let e = format!(
            "{:#}",
            Users::parse(&format!("session_hours = 0.0001\n[[user]]\nname = \"a\"\nrole = \"viewer\"\npassword = \"{h}\"\n")).unwrap_err()
        );
        assert!(e.contains("session_hours"), "{e}");
        let spaced = format!("[[user]]\nname = \"ana \"\nrole = \"viewer\"\npassword = \"{h}\"\n");
        assert!(format!("{:#}", Users::parse(&spaced).unwrap_err()).contains("no space"));
        assert!(format!("{:#}", Users::parse("").unwrap_err()).contains("no [[user]]"));
    }
}
