//! Shared set-up of the cutmap-io fuzz targets.

use std::sync::Once;

/// Restores the default panic hook once. libfuzzer-sys installs a hook that aborts at the
/// panic site, which would defeat the `catch_unwind` guards cutmap-io puts around
/// third-party decoders (LAZ, E57, MCAP, DXF). A panic that escapes cutmap-io still aborts:
/// libfuzzer-sys catches it around the target and reports a crash.
pub fn init() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = std::panic::take_hook();
    });
}
