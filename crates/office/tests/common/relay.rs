//! A TCP relay on loopback that can cut the link it carries the way a cable cut or a dead
//! access point does: no FIN, no RST — bytes in flight and after are swallowed, and a new
//! connection made during the cut is accepted but never answered, so each end learns of it
//! only by its own timeouts (Zenoh's lease). When the cut is mended, every connection of
//! before or during the cut is closed and new ones are carried again.
//!
//! Hand-written: a test needs a blackhole it can switch, not a proxy crate.

use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

#[derive(Default)]
struct State {
    cut: AtomicBool,
    /// Raised at each cut and each mend: a connection carries bytes only in the epoch it
    /// was made in, and only while not cut.
    epoch: AtomicU64,
    /// Connections accepted during a cut, held open and silent until it is mended.
    held: Mutex<Vec<TcpStream>>,
    /// Bytes carried (both ways), to see the link was used before it was cut.
    carried: AtomicU64,
}

/// A relay from its own port to `127.0.0.1:to`; it lives as long as the test.
pub struct Relay {
    pub port: u16,
    state: Arc<State>,
}

impl Relay {
    pub fn start(to: u16) -> Relay {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let state = Arc::new(State::default());
        let s = state.clone();
        std::thread::spawn(move || {
            for inbound in listener.incoming() {
                let Ok(inbound) = inbound else { continue };
                if s.cut.load(Ordering::SeqCst) {
                    s.held.lock().unwrap().push(inbound);
                    continue;
                }
                let Ok(outbound) = TcpStream::connect(("127.0.0.1", to)) else {
                    continue;
                };
                let born = s.epoch.load(Ordering::SeqCst);
                for (from, into) in [
                    (inbound.try_clone().unwrap(), outbound.try_clone().unwrap()),
                    (outbound, inbound),
                ] {
                    let s = s.clone();
                    std::thread::spawn(move || pump(from, into, born, &s));
                }
            }
        });
        Relay { port, state }
    }

    /// Cuts the link: from now on nothing passes either way.
    pub fn cut(&self) {
        self.state.epoch.fetch_add(1, Ordering::SeqCst);
        self.state.cut.store(true, Ordering::SeqCst);
    }

    /// Mends it: the connections of before are closed, new ones are carried.
    pub fn mend(&self) {
        self.state.epoch.fetch_add(1, Ordering::SeqCst);
        self.state.cut.store(false, Ordering::SeqCst);
        for c in self.state.held.lock().unwrap().drain(..) {
            let _ = c.shutdown(Shutdown::Both);
        }
    }

    pub fn carried(&self) -> u64 {
        self.state.carried.load(Ordering::SeqCst)
    }
}

fn pump(mut from: TcpStream, mut into: TcpStream, born: u64, s: &State) {
    from.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        let live = s.epoch.load(Ordering::SeqCst) == born;
        if !live && !s.cut.load(Ordering::SeqCst) {
            break; // mended: a connection of before the cut is closed
        }
        match from.read(&mut buf) {
            Ok(0) => return end(from, into, s),
            Ok(n) if live => {
                if into.write_all(&buf[..n]).is_err() {
                    break;
                }
                s.carried.fetch_add(n as u64, Ordering::SeqCst);
            }
            Ok(_) => {} // swallowed by the cut
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => return end(from, into, s),
        }
    }
    let _ = from.shutdown(Shutdown::Both);
    let _ = into.shutdown(Shutdown::Both);
}

/// One end closed its side: outside a cut the close is passed on; during one the other
/// end hears nothing until the cut is mended (it must find out by its own timeout).
fn end(from: TcpStream, into: TcpStream, s: &State) {
    let _ = from.shutdown(Shutdown::Both);
    if s.cut.load(Ordering::SeqCst) {
        s.held.lock().unwrap().push(into);
    } else {
        let _ = into.shutdown(Shutdown::Both);
    }
}
