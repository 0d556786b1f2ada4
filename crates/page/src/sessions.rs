//! Logins: a random token per session (the `cutmap_session` cookie: HttpOnly,
//! SameSite=Strict), its user and role, a second random token that every request that
//! changes something must carry in the `X-Cutmap-Csrf` header, and an expiry.
//!
//! At most [`MAX_SESSIONS_PER_USER`] sessions per user (a new login past that ends the
//! user's own oldest: one user's logins never end another's) and [`MAX_SESSIONS`] in all
//! (then the oldest of anyone's goes), so a flood of logins cannot grow the memory.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use crate::users::Role;

/// Sessions kept at most.
pub const MAX_SESSIONS: usize = 256;
/// Sessions of one user kept at most.
pub const MAX_SESSIONS_PER_USER: usize = 8;

/// One login.
#[derive(Clone, Debug)]
pub struct Session {
    /// User name.
    pub user: String,
    /// Role.
    pub role: Role,
    /// The token requests that change something carry.
    pub csrf: String,
    started: Instant,
    expires: Instant,
}

/// The sessions.
#[derive(Default)]
pub struct Sessions {
    map: Mutex<HashMap<String, Session>>,
}

/// 32 random bytes from the operating system, hex.
pub fn random_token() -> String {
    let mut b = [0u8; 32];
    // getrandom fails only where the OS has no source of randomness; a page without one
    // must not hand out guessable tokens.
    getrandom::getrandom(&mut b).expect("the operating system gives no random bytes");
    b.iter().map(|x| format!("{x:02x}")).collect()
}

impl Sessions {
    /// Starts a session; its token.
    pub fn start(&self, user: &str, role: Role, ttl: Duration) -> (String, Session) {
        let now = Instant::now();
        let s = Session {
            user: user.to_string(),
            role,
            csrf: random_token(),
            started: now,
            expires: now + ttl,
        };
        let token = random_token();
        let mut m = self.map.lock().unwrap_or_else(|e| e.into_inner());
        m.retain(|_, s| s.expires > now);
        loop {
            let own = m.values().filter(|s| s.user == user).count();
            if own < MAX_SESSIONS_PER_USER && m.len() < MAX_SESSIONS {
                break;
            }
            let oldest = m
                .iter()
                .filter(|(_, s)| own < MAX_SESSIONS_PER_USER || s.user == user)
                .min_by_key(|(_, s)| s.started)
                .map(|(k, _)| k.clone());
            match oldest {
                Some(k) => m.remove(&k),
                None => break,
            };
        }
        m.insert(token.clone(), s.clone());
        (token, s)
    }

    /// The live session of `token`.
    pub fn get(&self, token: &str) -> Option<Session> {
        let mut m = self.map.lock().unwrap_or_else(|e| e.into_inner());
        match m.get(token) {
            Some(s) if s.expires > Instant::now() => Some(s.clone()),
            Some(_) => {
                m.remove(token);
                None
            }
            None => None,
        }
    }

    /// Ends a session.
    pub fn end(&self, token: &str) {
        self.map
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(token);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sessions_expire_end_and_stay_bounded() {
        let s = Sessions::default();
        let (t, _) = s.start("ana", Role::Operator, Duration::from_millis(30));
        assert_eq!(s.get(&t).map(|x| x.user), Some("ana".into()));
        std::thread::sleep(Duration::from_millis(40));
        assert!(s.get(&t).is_none(), "expired");
        let (t2, _) = s.start("ana", Role::Viewer, Duration::from_secs(60));
        s.end(&t2);
        assert!(s.get(&t2).is_none(), "ended");
        let first = s.start("u0", Role::Viewer, Duration::from_secs(60)).0;
        for i in 1..(MAX_SESSIONS + 10) {
            s.start(&format!("u{i}"), Role::Viewer, Duration::from_secs(60));
        }
        assert!(s.map.lock().unwrap().len() <= MAX_SESSIONS);
        assert!(s.get(&first).is_none(), "the oldest went first");
        // One user's logins end only that user's own sessions.
        let ana = s.start("ana", Role::Operator, Duration::from_secs(60)).0;
        let vic_first = s.start("vic", Role::Viewer, Duration::from_secs(60)).0;
        for _ in 0..(MAX_SESSIONS * 2) {
            s.start("vic", Role::Viewer, Duration::from_secs(60));
        }
        assert!(
            s.get(&ana).is_some(),
            "a viewer's logins ended the operator's session"
        );
        assert!(s.get(&vic_first).is_none());
        let vics = s
            .map
            .lock()
            .unwrap()
            .values()
            .filter(|x| x.user == "vic")
            .count();
        assert_eq!(vics, MAX_SESSIONS_PER_USER);
        assert_ne!(random_token(), random_token());
        assert_eq!(random_token().len(), 64);
    }
}
