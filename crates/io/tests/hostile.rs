//! Issue 19, the input side: hostile files through the readers and the configuration
//! loaders, each a small file generated here (or a mutant of a real file). Each case checks
//! the error names the file and where, says what was found, and never quotes the file.

mod common;

use std::path::Path;

use common::{file, tmp};
use cutmap_io::config::{load_design, load_machine, load_scan_list, load_scan_list_with};
use cutmap_io::{
    detect_format, point_count_hint, read_points, read_points_chunked, write_las, IoError,
};

fn pts(n: usize) -> Vec<[f64; 3]> {
    (0..n)
        .map(|i| {
            let t = i as f64 * 0.01;
            [t, (t * 3.0).sin(), (t * 2.0).cos()]
        })
        .collect()
}

fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

/// A LAZ of `n` points written by the `las` crate, and its chunk table offset.
fn laz(name: &str, n: usize) -> (Vec<u8>, usize) {
    let p = tmp(name);
    write_las(&p, &pts(n)).unwrap();
    let b = std::fs::read(&p).unwrap();
    let point_offset = u32_at(&b, 96) as usize;
    let table = i64::from_le_bytes(b[point_offset..point_offset + 8].try_into().unwrap());
    assert!(table as usize > point_offset && (table as usize) < b.len());
    (b, table as usize)
}

/// The abort of issue 19: one u32 of the chunk table set to 0x7fffffff made the progress
/// bar's hint allocate 34 GB (SIGABRT). Now the hint and the read refuse it with the offset.
#[test]
fn laz_chunk_count_is_bounded_by_what_the_file_can_hold() {
    let (b, table) = laz("chunks_src.laz", 120_000);
    let chunks = u32_at(&b, table + 4);
    assert!(chunks >= 2, "the test needs several chunks, got {chunks}");
    // The honest file: the hint is the header's count.
    let ok = file("chunks_ok.laz", &b);
    assert_eq!(point_count_hint(&ok).unwrap(), Some(120_000));
    for bad in [
        0x7fff_ffffu32,
        (b.len() / 16) as u32,
        (b.len() / 20 + 1) as u32,
    ] {
        let mut m = b.clone();
        m[table + 4..table + 8].copy_from_slice(&bad.to_le_bytes());
        let p = file("chunks_bad.laz", &m);
        for e in [
            point_count_hint(&p).unwrap_err(),
            read_points(&p).unwrap_err(),
            read_points_chunked(&p, 1000, &mut |_| Ok(())).unwrap_err(),
        ] {
            let m = e.to_string();
            assert!(
                matches!(e, IoError::LasHeader { offset, .. } if offset == table as u64 + 4),
                "{m}"
            );
            assert!(m.contains(&format!("found {bad}")), "{m}");
            assert!(m.contains("chunks_bad.laz"), "{m}");
        }
    }
}

#[test]
fn las_scale_zero_and_non_finite_offsets_are_refused() {
    let p = tmp("scale_src.las");
    write_las(&p, &pts(100)).unwrap();
    let b = std::fs::read(&p).unwrap();
    for (at, v, what) in [
        (131usize, 0.0f64, "x scale factor"),
        (147, f64::NAN, "z scale factor"),
        (139, f64::INFINITY, "y scale factor"),
        (155, f64::NAN, "x offset"),
        (171, f64::NEG_INFINITY, "z offset"),
    ] {
        let mut m = b.clone();
        m[at..at + 8].copy_from_slice(&v.to_le_bytes());
        let p = file("scale_bad.las", &m);
        let e = read_points(&p).unwrap_err();
        let s = e.to_string();
        assert!(
            matches!(e, IoError::LasHeader { offset, .. } if offset == at as u64),
            "{s}"
        );
        assert!(s.contains(what), "{s}");
    }
}

/// The hint reads the LAS 1.4 64-bit count when the legacy one is 0 (what the `las` crate
/// does), and the 1.2 legacy count otherwise.
#[test]
fn las_hint_reads_the_header_count() {
    let p = tmp("hint.las");
    write_las(&p, &pts(321)).unwrap();
    assert_eq!(point_count_hint(&p).unwrap(), Some(321));
    let p = tmp("hint14.las");
    cutmap_io::write_classified_las(&p, &pts(77), &[0; 77], &[0.0; 77]).unwrap();
    assert_eq!(point_count_hint(&p).unwrap(), Some(77));
}

/// Mutants of a real field LAZ: bytes of the header, the VLRs and the chunk table set to
/// 0xFF or 0x7F (and a spread of point-data bytes). Each read ends in points
/// or an error, never in an abort (the process would die), and the hint never panics.
#[test]
fn real_laz_mutants_end_in_points_or_errors() {
    let real = Path::new(
        "/work/shared/data/real/subt_urban_satsop_alpha_lowerfloor/satsop_alpha_lowerfloor.laz",
    );
    let Ok(b) = std::fs::read(real) else {
        eprintln!("skipped: {} not present", real.display());
        return;
    };
    // A cut copy keeps each mutant fast: the header, the VLRs, the first chunk and a chunk
    // table pointing at it are what the decoders size allocations from.
    let point_offset = u32_at(&b, 96) as usize;
    let table = i64::from_le_bytes(b[point_offset..point_offset + 8].try_into().unwrap()) as usize;
    // Every 7th byte of the header and VLRs, every byte of the chunk table, 8 bytes spread
    // over the point data (each mutant decodes a chunk: this keeps the test under a minute).
    let mut offsets: Vec<usize> = (0..point_offset + 8).step_by(7).collect();
    offsets.extend(table..b.len());
    offsets.extend((point_offset + 8..table).step_by(table / 8));
    let mut errors = 0;
    for (k, &o) in offsets.iter().enumerate() {
        let mut m = b.clone();
        m[o] = if k % 2 == 0 { 0xFF } else { 0x7F };
        let p = file("mutant.laz", &m);
        let _ = point_count_hint(&p);
        // Only the header-sized allocations matter here: stop after the first chunk.
        let r = read_points_chunked(&p, 50_000, &mut |_| {
            Err(IoError::Empty {
                path: "stop".into(),
            })
        });
        if let Err(e) = r {
            if !matches!(e, IoError::Empty { .. }) {
                errors += 1;
                assert!(e.to_string().contains("mutant.laz"), "byte {o}: {e}");
            }
        }
    }
    assert!(
        errors > 0,
        "no mutant was refused: the mutation did not reach the readers"
    );
}

/// A MCAP with a zstd chunk that states 7.6 GB uncompressed: refused before decompressing
/// (issue 19: a 246 KB file took 7.6 GB).
#[test]
fn mcap_zstd_chunk_over_the_budget_is_refused() {
    let plain = vec![0u8; 1 << 20];
    let z = zstd::encode_all(&plain[..], 19).unwrap();
    let mut body = Vec::new();
    body.extend(0u64.to_le_bytes()); // start time
    body.extend(0u64.to_le_bytes()); // end time
    body.extend(7_600_000_000u64.to_le_bytes()); // uncompressed size
    body.extend(0u32.to_le_bytes()); // crc
    body.extend(4u32.to_le_bytes());
    body.extend(b"zstd");
    body.extend((z.len() as u64).to_le_bytes());
    body.extend(&z);
    let mut b = b"\x89MCAP0\r\n".to_vec();
    b.push(0x06);
    b.extend((body.len() as u64).to_le_bytes());
    b.extend(&body);
    let p = file("bomb.mcap", &b);
    let e = read_points(&p).unwrap_err();
    let s = e.to_string();
    assert!(
        matches!(
            e,
            IoError::OverBudget {
                bytes: 7_600_000_000,
                ..
            }
        ),
        "{s}"
    );
    assert!(s.contains("chunk record at byte offset 8"), "{s}");
    assert!(s.contains("--memory-limit"), "{s}");
}

#[test]
fn devices_and_folders_are_refused_before_any_read() {
    let dir = tmp("a_folder");
    std::fs::create_dir_all(&dir).unwrap();
    for (p, kind) in [
        (Path::new("/dev/zero"), "a character device"),
        (Path::new("/dev/urandom"), "a character device"),
        (dir.as_path(), "a directory"),
    ] {
        for e in [
            detect_format(p).unwrap_err(),
            read_points(p).unwrap_err(),
            point_count_hint(p).unwrap_err(),
            cutmap_io::read_las(p).unwrap_err(),
            cutmap_io::read_xyz(p).unwrap_err(),
        ] {
            assert!(matches!(e, IoError::NotRegular { .. }), "{e}");
            assert!(e.to_string().contains(kind), "{e}");
        }
    }
}

/// A FIFO would block an open until a writer comes: refused by its type, without opening.
#[cfg(unix)]
#[test]
fn a_fifo_is_refused_without_blocking() {
    let p = tmp("scan.fifo");
    let made = std::process::Command::new("mkfifo").arg(&p).status();
    if !made.is_ok_and(|s| s.success()) {
        eprintln!("skipped: mkfifo not available");
        return;
    }
    let e = read_points(&p).unwrap_err();
    assert!(e.to_string().contains("a FIFO"), "{e}");
    let e = load_design(&p).unwrap_err();
    assert!(e.to_string().contains("a FIFO"), "{e}");
}

/// The unknown-format error once printed the first 16 bytes of any file (a scan list could
/// name the password file). It describes the bytes now.
#[test]
fn unknown_format_error_never_quotes_the_file() {
    let secret = b"root:x:0:0:root:/root:/bin/bash\nsecret-token-1234\n";
    let p = file("passwd_like", secret);
    let e = detect_format(&p).unwrap_err();
    let s = e.to_string();
    assert!(matches!(e, IoError::UnknownFormat { .. }), "{s}");
    assert!(!s.contains("root") && !s.contains("secret"), "{s}");
    assert!(
        s.contains("text with no line of three numeric columns"),
        "{s}"
    );
    // The same file under point-cloud extensions: read as that format, still not quoted.
    for name in [
        "passwd.pcd",
        "passwd.ply",
        "passwd.xyz",
        "passwd.csv",
        "passwd.polar",
    ] {
        let s = read_points(&file(name, secret)).unwrap_err().to_string();
        assert!(!s.contains("root") && !s.contains("secret"), "{s}");
        assert!(s.contains(name), "{s}");
    }
    // A header line with a known keyword is quoted (cut), so a typo can be found.
    let s = read_points(&file(
        "typo.pcd",
        b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 3\n",
    ))
    .unwrap_err()
    .to_string();
    assert!(s.contains("\"SIZE 4 4 3\""), "{s}");
    let bin: Vec<u8> = (0..600u32).map(|i| (i * 37 % 251) as u8).collect();
    let s = detect_format(&file("blob", &bin)).unwrap_err().to_string();
    assert!(s.contains("binary data with no known magic"), "{s}");
}

/// Text found in a file is quoted at most 40 characters long (a 64 KB header line once gave
/// a 64 KB error).
#[test]
fn long_lines_are_cut_in_errors() {
    let mut b = b"ply\nformat ascii 1.0\nelement ".to_vec();
    b.extend(std::iter::repeat_n(b'a', 70_000));
    b.extend(b" 1\nproperty float x\nend_header\n1\n");
    let s = read_points(&file("long.ply", &b)).unwrap_err().to_string();
    assert!(s.len() < 400, "{} bytes: {}", s.len(), &s[..200]);
    let mut t = b"1 2 3\n".to_vec();
    t.extend(std::iter::repeat_n(b'7', 5000));
    t.extend(b"x 2 3\n");
    let s = read_points(&file("long.xyz", &t)).unwrap_err().to_string();
    assert!(s.len() < 400, "{s}");
    assert!(
        s.contains("line 2") && s.contains("5001-character text"),
        "{s}"
    );
    // A file read as text columns by its extension: its words are described, not quoted.
    let s = read_points(&file("secret.xyz", b"1 2 3\nroot:x:0:0 hunter2 3\n"))
        .unwrap_err()
        .to_string();
    assert!(!s.contains("root") && !s.contains("hunter2"), "{s}");
    assert!(
        s.contains("line 2, column 1") && s.contains("10-character text"),
        "{s}"
    );
    // A number gone wrong is quoted, so it can be found.
    let s = read_points(&file("typo.xyz", b"1 2 3\n4 5.5.5 6\n"))
        .unwrap_err()
        .to_string();
    assert!(s.contains("\"5.5.5\""), "{s}");
}

const DESIGN: &str = r#"name = "t"

[[alignment.element]]
kind = "straight"
length_m = 10.0

[section]
shape = "rectangle"
width_m = 5.0
height_m = 3.5

[raster]
cell_m = 0.10
margin_m = 1.0
"#;

fn design_with(from: &str, to: &str) -> String {
    assert!(DESIGN.contains(from));
    DESIGN.replace(from, to)
}

/// Every configuration error names file:line, the field, what was found and expected, once.
#[test]
fn design_errors_name_line_field_found_and_expected() {
    for (name, text, line, must) in [
        (
            "margin.toml",
            design_with("margin_m = 1.0", "margin_m = -1"),
            14,
            vec!["raster.margin_m", "= -1", "expected between 0 and 20 m"],
        ),
        (
            "cell2.toml",
            design_with("cell_m = 0.10", "cell_m = [0.1, 0.1]"),
            13,
            vec![
                "raster.cell_m",
                "found an array of 2 numbers",
                "[along_m, across_m, up_m]",
            ],
        ),
        (
            "cellstr.toml",
            design_with("cell_m = 0.10", "cell_m = \"fine\""),
            13,
            vec!["raster.cell_m", "found a string"],
        ),
        (
            "huge.toml",
            design_with("width_m = 5.0", "width_m = 1e308"),
            7,
            vec!["1e308"],
        ),
    ] {
        let p = file(name, text.as_bytes());
        let e = load_design(&p).unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with(&format!("{}:{line}: ", p.display())), "{s}");
        for m in must {
            assert!(s.contains(m), "{name}: {m:?} not in {s}");
        }
        assert!(s.len() < 300, "{s}");
        assert!(!s.contains("untagged"), "{s}");
    }
}

/// The field lines come from the TOML parser's spans: inline tables and dotted keys too.
#[test]
fn key_lines_follow_the_parser() {
    let t = "a = 1\n[raster]\ncell_m = [\n  0.1,\n  0.1,\n]\nmargin_m = 2\n[x]\ny.z = 3\nw = { v = 4 }\n";
    let l = cutmap_io::config::key_lines(t);
    assert_eq!(l["a"], 1);
    assert_eq!(l["raster.cell_m"], 3);
    assert_eq!(l["raster.margin_m"], 7);
    assert_eq!(l["x.y.z"], 9);
    assert_eq!(l["x.w.v"], 10);
}

const MACHINE: &str = r#"[lidar]
rotation = "yaw_pitch_roll"
angles_deg = [-90.0, 0.0, 0.0]
position_m = [1.2, 0.0, 2.1]
min_range_m = 0.5
max_range_m = 40.0
"#;

#[test]
fn machine_range_limits_name_their_line_and_lidar_field() {
    for (from, to, line, field) in [
        (
            "min_range_m = 0.5",
            "min_range_m = -2",
            5,
            "lidar.min_range_m",
        ),
        (
            "max_range_m = 40.0",
            "max_range_m = 0.1",
            6,
            "lidar.max_range_m",
        ),
        (
            "max_range_m = 40.0",
            "max_range_m = 1e300",
            6,
            "lidar.max_range_m",
        ),
    ] {
        let p = file("range.toml", MACHINE.replace(from, to).as_bytes());
        let s = load_machine(&p).unwrap_err().to_string();
        assert!(
            s.starts_with(&format!("{}:{line}: {field}", p.display())),
            "{s}"
        );
        assert!(!s.contains("detect."), "{s}");
        assert!(s.len() < 300, "{s}");
    }
    assert!(load_machine(&file("range_ok.toml", MACHINE.as_bytes())).is_ok());
}

/// The lidar's angular step sets clearing's bin; a step the range image cannot honour is
/// refused with its line.
#[test]
fn machine_lidar_resolution_sets_the_clearing_bin_or_names_its_line() {
    let base = cutmap_core::engine::MapConfig::default();
    let m = load_machine(&file("res_none.toml", MACHINE.as_bytes())).unwrap();
    assert_eq!(
        m.map_config(&base, false, false).filter.clear_bin_deg,
        base.filter.clear_bin_deg
    );
    let with = format!("{MACHINE}resolution_deg = 0.5\n");
    let m = load_machine(&file("res_ok.toml", with.as_bytes())).unwrap();
    assert_eq!(m.map_config(&base, false, false).filter.clear_bin_deg, 0.5);
    for bad in ["0.01", "45", "nan"] {
        let t = format!("{MACHINE}resolution_deg = {bad}\n");
        let p = file("res_bad.toml", t.as_bytes());
        let s = load_machine(&p).unwrap_err().to_string();
        assert!(
            s.starts_with(&format!("{}:7: lidar.resolution_deg", p.display())),
            "{s}"
        );
        assert!(s.contains("between 0.06 and 11 degrees"), "{s}");
    }
}

#[test]
fn config_inputs_have_size_limits_and_must_be_regular_files() {
    for e in [
        load_design(Path::new("/dev/zero")).unwrap_err(),
        load_machine(Path::new("/dev/zero")).unwrap_err(),
        load_scan_list(Path::new("/dev/urandom")).unwrap_err(),
    ] {
        let s = e.to_string();
        assert!(
            s.contains("expected a regular file, found a character device"),
            "{s}"
        );
    }
    // A sparse 17 MB design file: refused by its size, not read.
    let p = tmp("big.toml");
    let f = std::fs::File::create(&p).unwrap();
    f.set_len(17 << 20).unwrap();
    let s = load_design(&p).unwrap_err().to_string();
    assert!(s.contains(&format!("found {} bytes", 17u64 << 20)), "{s}");
}

/// Scan-list files are resolved relative to the list and must stay in its folder (links
/// followed).
#[cfg(unix)]
#[test]
fn scan_list_files_stay_inside_the_lists_folder() {
    let root = tmp("list_root");
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(root.join("scans")).unwrap();
    std::fs::write(root.join("scans/a.xyz"), b"1 2 3\n").unwrap();
    let outside = tmp("outside.xyz");
    std::fs::write(&outside, b"root:x:0:0\n").unwrap();
    let list = root.join("scans/list.txt");
    std::fs::write(&list, "a.xyz 0 0 0 0 0 0\n").unwrap();
    let e = load_scan_list(&list).unwrap();
    assert_eq!(e[0].file, root.join("scans/a.xyz"));
    std::os::unix::fs::symlink(&outside, root.join("scans/link.xyz")).unwrap();
    for (entry, line) in [
        ("../../outside.xyz", 2),
        (outside.to_str().unwrap(), 2),
        ("link.xyz", 2),
    ] {
        std::fs::write(&list, format!("a.xyz 0 0 0 0 0 0\n{entry} 1 0 0 0 0 0\n")).unwrap();
        let s = load_scan_list(&list).unwrap_err().to_string();
        assert!(
            s.starts_with(&format!("{}:{line}: ", list.display())),
            "{s}"
        );
        assert!(s.contains("outside the scan list's folder"), "{s}");
        assert!(s.contains("--allow-outside"), "{s}");
        assert!(!s.contains("root:x"), "{s}");
        let ok = load_scan_list_with(&list, true).unwrap();
        assert_eq!(ok.len(), 2);
    }
    // A huge pose value prints short.
    std::fs::write(&list, "a.xyz 1e308 0 0 0 0 0\n").unwrap();
    let s = load_scan_list(&list).unwrap_err().to_string();
    assert!(s.contains("= 1e308: must be finite"), "{s}");
    assert!(s.len() < 200, "{s}");
}

/// An element of no property before the vertices is no text, whatever count it claims: the
/// fuzzer's ascii file with `element ver-w 555555555` took 10 s to count through it. With a
/// count of 10^18 a reader that still counted would never end; this one reads the vertices.
#[test]
fn a_huge_element_of_no_property_is_passed_over() {
    let text = b"ply\nformat ascii 1.0\nelement nothing 1000000000000000000\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n";
    let t = cutmap_io::read_points_from_bytes(text, Some(cutmap_io::Format::Ply)).unwrap();
    assert_eq!(t.xyz, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    // The same in binary: a record of no property is zero bytes.
    let mut bin = b"ply\nformat binary_little_endian 1.0\nelement nothing 1000000000000000000\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    for v in [1f32, 2.0, 3.0] {
        bin.extend_from_slice(&v.to_le_bytes());
    }
    let t = cutmap_io::read_points_from_bytes(&bin, Some(cutmap_io::Format::Ply)).unwrap();
    assert_eq!(t.xyz, vec![[1.0, 2.0, 3.0]]);
}
