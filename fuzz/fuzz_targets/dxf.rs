//! Fuzzes the DXF section-profile reader through `read_dxf_profile_from_bytes`, on a layer
//! and on the whole drawing: any input must give an outline or an error, never a panic
//! that escapes cutmap-io, an abort or a huge allocation (panics inside the dxf crate are
//! caught by cutmap-io, see `fuzz/src/lib.rs`).
#![no_main]

use std::path::Path;

use cutmap_io::{read_dxf_profile_from_bytes, DxfRequest};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    cutmap_io_fuzz::init();
    for layer in [Some("SECTION"), None] {
        let request = DxfRequest { layer, units: None };
        let _ = read_dxf_profile_from_bytes(Path::new("fuzz.dxf"), data, &request);
    }
});
