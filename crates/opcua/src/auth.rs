//! Who may connect, read, write and call: the users file (the page's: argon2 hashes and
//! roles), the anonymous setting, and the endpoints' token policies.
//!
//! - Passwords are accepted only on the signed endpoints (Basic256Sha256, Sign or
//!   SignAndEncrypt), where the client encrypts them with the server's key.
//! - Anonymous sessions (if `anonymous = read`) only read. Viewers only read. Operators
//!   read, write the controller's inputs and call the methods.
//! - Wrong passwords are counted per user name and slowed like the page's logins; each
//!   is logged. Argon2 runs on a blocking thread, one at a time.

use std::time::Duration;

use async_trait::async_trait;
use cutmap_access::throttle::{Key, Throttle};
use cutmap_access::{Role, Users};
use opcua::server::address_space::AccessLevel;
use opcua::server::authenticator::{
    user_pass_security_policy_id, AuthManager, Password, UserToken,
};
use opcua::server::ServerEndpoint;
use opcua::types::{
    Error, MessageSecurityMode, NodeId, StatusCode, UAString, UserTokenPolicy, UserTokenType,
};
use tokio::sync::Semaphore;

/// What an anonymous session may do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Anonymous {
    /// Nothing: every session logs in.
    Off,
    /// Read and subscribe (also on an endpoint without security).
    Read,
}

/// The authenticator.
pub struct Gate {
    users: Users,
    anonymous: Anonymous,
    throttle: Throttle,
    verifying: Semaphore,
}

impl Gate {
    /// From the users file and the anonymous setting.
    pub fn new(users: Users, anonymous: Anonymous) -> Gate {
        Gate {
            users,
            anonymous,
            throttle: Throttle::default(),
            verifying: Semaphore::new(1),
        }
    }

    fn role(&self, token: &UserToken) -> Option<Role> {
        if token.is_anonymous() {
            return None;
        }
        self.users.role_of(&token.0)
    }

    /// Whether `token` may command the machine (write inputs, call methods).
    pub fn is_operator(&self, token: &UserToken) -> bool {
        self.role(token) == Some(Role::Operator)
    }
}

fn secure(endpoint: &ServerEndpoint) -> bool {
    endpoint.message_security_mode() != MessageSecurityMode::None
}

fn refused(why: impl Into<String>) -> Error {
    Error::new(StatusCode::BadUserAccessDenied, why.into())
}

#[async_trait]
impl AuthManager for Gate {
    async fn authenticate_anonymous_token(&self, endpoint: &ServerEndpoint) -> Result<(), Error> {
        match self.anonymous {
            Anonymous::Read => Ok(()),
            Anonymous::Off => {
                tracing::warn!(target: "cutmap::opcua", "anonymous session refused on {}: anonymous access is off", endpoint.path);
                Err(Error::new(
                    StatusCode::BadIdentityTokenRejected,
                    "anonymous access is off: log in with a user of the users file",
                ))
            }
        }
    }

    async fn authenticate_username_identity_token(
        &self,
        endpoint: &ServerEndpoint,
        username: &str,
        password: &Password,
    ) -> Result<UserToken, Error> {
        if !secure(endpoint) {
            return Err(refused(
                "passwords are accepted only on a signed endpoint (Basic256Sha256)",
            ));
        }
        let keys = [Key::user(username)];
        let wait = self.throttle.wait(&keys);
        if !wait.is_zero() {
            tracing::warn!(target: "cutmap::opcua", "login of {username:?} refused unchecked: too many wrong passwords, {:.0} s to wait", wait.as_secs_f64());
            return Err(refused(format!(
                "too many wrong passwords for this user: wait {:.0} s",
                wait.as_secs_f64().ceil()
            )));
        }
        let Ok(_permit) = self.verifying.acquire().await else {
            return Err(refused("the server is stopping"));
        };
        let (users, name, pw) = (
            self.users.clone(),
            username.to_string(),
            password.get().to_string(),
        );
        let ok = tokio::task::spawn_blocking(move || users.verify(&name, &pw).is_some())
            .await
            .unwrap_or(false);
        if ok {
            self.throttle.cleared(&keys);
            tracing::info!(target: "cutmap::opcua", "{username:?} logged in");
            Ok(UserToken(username.to_string()))
        } else {
            let n = self.throttle.failed(&keys);
            tracing::warn!(target: "cutmap::opcua", "wrong user name or password for {username:?} ({n} in a row)");
            // Every failure costs the guesser a little even before the waits start.
            tokio::time::sleep(Duration::from_millis(200)).await;
            Err(refused("wrong user name or password"))
        }
    }

    fn effective_user_access_level(
        &self,
        token: &UserToken,
        user_access_level: AccessLevel,
        _node_id: &NodeId,
    ) -> AccessLevel {
        if self.is_operator(token) {
            user_access_level
        } else {
            user_access_level - AccessLevel::CURRENT_WRITE
        }
    }

    fn is_user_executable(&self, token: &UserToken, _method_id: &NodeId) -> bool {
        self.is_operator(token)
    }

    fn user_token_policies(&self, endpoint: &ServerEndpoint) -> Vec<UserTokenPolicy> {
        let mut p = Vec::new();
        if self.anonymous == Anonymous::Read {
            p.push(UserTokenPolicy {
                policy_id: UAString::from("anonymous"),
                token_type: UserTokenType::Anonymous,
                issued_token_type: UAString::null(),
                issuer_endpoint_url: UAString::null(),
                security_policy_uri: UAString::null(),
            });
        }
        if secure(endpoint) {
            p.push(UserTokenPolicy {
                policy_id: user_pass_security_policy_id(endpoint),
                token_type: UserTokenType::UserName,
                issued_token_type: UAString::null(),
                issuer_endpoint_url: UAString::null(),
                security_policy_uri: UAString::from(endpoint.security_policy().to_uri()),
            });
        }
        p
    }
}
