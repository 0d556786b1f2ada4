//! A Mosquitto broker (Debian's `mosquitto`; `.ci/mqtt.sh` installs it) on a loopback
//! port, for the tests of what cutmap sends to and takes from MQTT: users from a password
//! file, an ACL, persistence off, everything logged to a file the test can read.

use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The broker; dropping it kills it.
pub struct Broker {
    child: Child,
    log: PathBuf,
}

impl Broker {
    /// Starts one on `127.0.0.1:port` with these (user, password) pairs, the ACL file's
    /// text, and more lines of `mosquitto.conf`; waits until it listens.
    pub fn start(
        dir: &Path,
        port: u16,
        users: &[(&str, &str)],
        acl: &str,
        more_conf: &str,
    ) -> Broker {
        std::fs::create_dir_all(dir).unwrap();
        let pw = dir.join("passwd");
        for (i, (user, pass)) in users.iter().enumerate() {
            let mut c = Command::new("mosquitto_passwd");
            if i == 0 {
                c.arg("-c");
            }
            let st = c
                .arg("-b")
                .arg(&pw)
                .args([user, pass])
                .status()
                .expect("mosquitto_passwd (Debian's mosquitto; .ci/mqtt.sh installs it)");
            assert!(st.success(), "mosquitto_passwd failed");
        }
        let acl_file = dir.join("acl");
        std::fs::write(&acl_file, acl).unwrap();
        let log = dir.join("mosquitto.log");
        let conf = dir.join("mosquitto.conf");
        std::fs::write(
            &conf,
            format!(
                "listener {port} 127.0.0.1\nallow_anonymous false\npassword_file {}\nacl_file {}\npersistence false\nuser root\nlog_dest file {}\nlog_type all\n{more_conf}",
                pw.display(),
                acl_file.display(),
                log.display()
            ),
        )
        .unwrap();
        let child = Command::new("mosquitto")
            .arg("-c")
            .arg(&conf)
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("mosquitto (Debian's; .ci/mqtt.sh installs it)");
        let deadline = Instant::now() + Duration::from_secs(20);
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                Instant::now() < deadline,
                "mosquitto did not listen on {port}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        Broker { child, log }
    }

    /// What it logged so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
