//! # cutmap-access
//!
//! Who may see and who may command the machine, for every interface that can: the
//! operator's page (`cutmap-page`) and the controller's OPC UA server (`cutmap-opcua`)
//! read the same users file and slow password guessing the same way.
//!
//! - [`users`]: the users file — names, roles (viewer, operator) and argon2id hashes.
//! - [`throttle`]: failed logins per client address and per user name, with waits that
//!   double after a few free failures.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod throttle;
pub mod users;

pub use users::{hash_password, Role, User, Users};
