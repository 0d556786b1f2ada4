//! Fuzzes the polar reader through `read_points_from_bytes`: any input must give points or an
//! error, never a panic, an abort or a huge allocation.
#![no_main]

use cutmap_io::{read_points_from_bytes, Format};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    cutmap_io_fuzz::init();
    let _ = read_points_from_bytes(data, Some(Format::Polar));
});
