//! The MCAP recorder and log reader: rotation, reading a file still being written, files cut
//! short at any byte, continuing a folder, and the files read by the `mcap` crate's reader
//! (and, ignored by default, by Python's `mcap` + `mcap-ros2-support`: `.ci/io-validate.sh`).

use std::path::{Path, PathBuf};

use cutmap_io::ros2::{
    encode_odometry, encode_point_cloud2, encode_pose_stamped, read_log, write_mcap, LogEnd,
    LogMessage, LogPosition, MsgType, PoseMsg, Recorder, Stamp,
};
use cutmap_io::{read_mcap_scans, IoError};

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Message `k` of a test stream: a cloud of k % 7 + 1 points, a pose or an odometry.
fn message(k: usize) -> (String, MsgType, u64, Vec<u8>) {
    let t = 1_000_000_000 + k as u64 * 100_000_000;
    let stamp = Stamp::from_ns(t as i64);
    let pose = PoseMsg {
        stamp,
        frame_id: "map".into(),
        child_frame_id: "base_link".into(),
        position_m: [k as f64, 2.0, 3.0],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        covariance: None,
    };
    match k % 3 {
        0 => {
            let xyz: Vec<[f32; 3]> = (0..k % 7 + 1).map(|i| [i as f32, k as f32, 1.0]).collect();
            let b = encode_point_cloud2(stamp, "lidar", &xyz, None);
            ("/lidar/points".into(), MsgType::PointCloud2, t, b)
        }
        1 => (
            "/machine/pose".into(),
            MsgType::PoseStamped,
            t,
            encode_pose_stamped(&pose),
        ),
        _ => ("/odom".into(), MsgType::Odometry, t, encode_odometry(&pose)),
    }
}

fn read_all(path: &Path) -> (Vec<LogMessage>, LogEnd) {
    let mut v = Vec::new();
    let end = read_log(path, &mut |m| {
        v.push(m);
        Ok(())
    })
    .unwrap_or_else(|e| panic!("{e}"));
    (v, end)
}

fn same(m: &LogMessage, want: &(String, MsgType, u64, Vec<u8>)) -> bool {
    m.topic == want.0
        && m.schema_name == want.1.ros_name()
        && m.message_encoding == "cdr"
        && m.log_time_ns == want.2
        && m.data == want.3
}

/// The `mcap` crate's reader: every message of a finished file, and its summary's count.
fn mcap_crate_messages(path: &Path) -> Vec<(String, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let out: Vec<(String, Vec<u8>)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "ros2msg");
            let ty = MsgType::from_ros_name(&schema.name).unwrap();
            assert_eq!(&schema.data[..], ty.schema_text().as_bytes());
            (m.channel.topic.clone(), m.data.into_owned())
        })
        .collect();
    assert_eq!(summary.stats.unwrap().message_count, out.len() as u64);
    out
}

#[test]
fn fifty_messages_over_three_rotations_read_back_in_order() {
    let dir = scratch("rec-rotate");
    let msgs: Vec<_> = (0..50).map(message).collect();
    let mut rec = Recorder::open(&dir, "live", 7800).unwrap();
    let mut pos: Vec<LogPosition> = Vec::new();
    for (k, m) in msgs.iter().enumerate() {
        let p = rec.append(&m.0, m.1, m.2, m.2 + 1, &m.3).unwrap();
        // The message is in the file before append returns: read it while still open.
        let (got, _) = read_all(&dir.join(&p.file));
        assert_eq!(got.len() as u64, p.index + 1, "message {k}");
        assert!(same(got.last().unwrap(), m), "message {k}");
        pos.push(p);
    }
    rec.sync().unwrap();
    rec.finish().unwrap();
    let files = Recorder::files(&dir, "live").unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "live-000001.mcap",
            "live-000002.mcap",
            "live-000003.mcap",
            "live-000004.mcap"
        ]
    );
    let mut all = Vec::new();
    for f in &files {
        let (v, end) = read_all(f);
        assert_eq!(end.cut_short_at, None, "{f:?} is finished");
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        for (i, m) in v.into_iter().enumerate() {
            all.push((
                LogPosition {
                    file: name.clone(),
                    index: i as u64,
                },
                m,
            ));
        }
        // The mcap crate reads every finished file.
        let theirs = mcap_crate_messages(f);
        let ours: Vec<_> = all
            .iter()
            .filter(|(p, _)| p.file == name)
            .map(|(_, m)| (m.topic.clone(), m.data.clone()))
            .collect();
        assert_eq!(theirs, ours);
    }
    assert_eq!(all.len(), 50);
    for (k, (p, m)) in all.iter().enumerate() {
        assert!(same(m, &msgs[k]), "message {k}");
        assert_eq!(p, &pos[k], "message {k}");
        assert_eq!(m.publish_time_ns, msgs[k].2 + 1);
    }
    // Sequence numbers count per topic across files.
    let seq: Vec<u32> = all
        .iter()
        .filter(|(_, m)| m.topic == "/odom")
        .map(|(_, m)| m.sequence)
        .collect();
    assert_eq!(seq, (0..seq.len() as u32).collect::<Vec<_>>());
}

#[test]
fn a_file_cut_at_any_byte_gives_the_whole_messages_before_the_cut() {
    let dir = scratch("rec-cut");
    let msgs: Vec<_> = (0..30).map(message).collect();
    let mut rec = Recorder::open(&dir, "cut", u64::MAX).unwrap();
    let path = dir.join("cut-000001.mcap");
    // Where each message's record ends: the file's size right after its append.
    let mut ends = Vec::new();
    for m in &msgs {
        rec.append(&m.0, m.1, m.2, m.2, &m.3).unwrap();
        ends.push(std::fs::metadata(&path).unwrap().len());
    }
    rec.finish().unwrap();
    let full = std::fs::read(&path).unwrap();
    let n = full.len();
    let mut cuts: Vec<usize> = (n.saturating_sub(300)..n).collect();
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    for _ in 0..40 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        cuts.push((x % n as u64) as usize);
    }
    cuts.extend([0, 1, 7, 8, 9, ends[0] as usize, ends[0] as usize - 1]);
    let cut_path = dir.join("piece.mcap");
    for cut in cuts {
        std::fs::write(&cut_path, &full[..cut]).unwrap();
        let (got, end) = read_all(&cut_path);
        let whole = ends.iter().filter(|&&e| e as usize <= cut).count();
        assert_eq!(got.len(), whole, "cut at {cut} of {n}");
        for (k, m) in got.iter().enumerate() {
            assert!(same(m, &msgs[k]), "cut {cut}, message {k}");
        }
        let at = end.cut_short_at.expect("a cut file says so") as usize;
        assert!(at <= cut, "cut {cut}: says {at}");
        if whole > 0 {
            assert!(at >= ends[whole - 1] as usize, "cut {cut}: says {at}");
        }
    }
    // The whole file is not cut short.
    assert_eq!(read_all(&path).1.cut_short_at, None);
}

#[test]
fn a_damaged_whole_record_is_an_error_naming_the_file_and_offset() {
    let dir = scratch("rec-bad");
    let mut rec = Recorder::open(&dir, "bad", u64::MAX).unwrap();
    let m = message(1);
    rec.append(&m.0, m.1, m.2, m.2, &m.3).unwrap();
    rec.append(&m.0, m.1, m.2, m.2, &m.3).unwrap();
    drop(rec);
    let path = dir.join("bad-000001.mcap");
    let mut b = std::fs::read(&path).unwrap();
    // Point the first message at an unknown channel: find its record (opcode 5).
    let first_end = {
        let (v, _) = read_all(&path);
        assert_eq!(v.len(), 2);
        b.windows(m.3.len()).position(|w| w == &m.3[..]).unwrap()
    };
    let record = first_end - (1 + 8 + 2 + 4 + 8 + 8);
    assert_eq!(b[record], 0x05);
    b[record + 9] = 0x7f;
    std::fs::write(&path, &b).unwrap();
    let e = read_log(&path, &mut |_| Ok(())).unwrap_err();
    let s = e.to_string();
    assert!(
        s.contains("bad-000001.mcap") && s.contains("unknown channel id"),
        "{s}"
    );
    // An error from the callback stops the read and comes back.
    let m0 = message(0);
    write_mcap(&path, &[m0]).unwrap();
    let e = read_log(&path, &mut |_| Err(IoError::Empty { path: "x".into() })).unwrap_err();
    assert!(matches!(e, IoError::Empty { .. }));
}

#[test]
fn a_folder_with_files_continues_with_the_next_number_and_overwrites_nothing() {
    let dir = scratch("rec-continue");
    let m = message(2);
    let mut rec = Recorder::open(&dir, "live", 1).unwrap();
    for _ in 0..3 {
        rec.append(&m.0, m.1, m.2, m.2, &m.3).unwrap();
    }
    rec.finish().unwrap();
    // Other files in the folder are not the recorder's.
    for other in [
        "other-000009.mcap",
        "live-01.mcap",
        "live-000009.mcap.tmp",
        "live-00000x.mcap",
    ] {
        std::fs::write(dir.join(other), b"x").unwrap();
    }
    let before: Vec<Vec<u8>> = Recorder::files(&dir, "live")
        .unwrap()
        .iter()
        .map(|f| std::fs::read(f).unwrap())
        .collect();
    assert_eq!(before.len(), 3);
    let mut rec = Recorder::open(&dir, "live", 1).unwrap();
    let p = rec.append(&m.0, m.1, m.2, m.2, &m.3).unwrap();
    assert_eq!(
        p,
        LogPosition {
            file: "live-000004.mcap".into(),
            index: 0
        }
    );
    rec.finish().unwrap();
    let files = Recorder::files(&dir, "live").unwrap();
    assert_eq!(files.len(), 4);
    for (f, b) in files.iter().zip(&before) {
        assert_eq!(&std::fs::read(f).unwrap(), b, "{f:?} unchanged");
    }
    assert!(Recorder::open(&dir, "a/b", 1).is_err());
    assert!(Recorder::open(&dir, "", 1).is_err());

    // Numbered at least `first` (after a snapshot's last file, the folder emptied), and
    // after the last file if that is later.
    let empty = scratch("rec-from");
    let mut rec = Recorder::open_from(&empty, "live", 1 << 20, 8).unwrap();
    let p = rec.append(&m.0, m.1, m.2, m.2, &m.3).unwrap();
    assert_eq!(p.file, "live-000008.mcap");
    rec.finish().unwrap();
    let mut rec = Recorder::open_from(&empty, "live", 1 << 20, 3).unwrap();
    assert_eq!(
        rec.append(&m.0, m.1, m.2, m.2, &m.3).unwrap().file,
        "live-000009.mcap"
    );
    assert_eq!(rec.next_number(), 10);
    rec.finish().unwrap();
}

#[test]
fn positions_order_by_file_number_then_index() {
    let at = |file: &str, index| LogPosition {
        file: file.into(),
        index,
    };
    assert_eq!(at("live-000012.mcap", 0).file_number(), Some(12));
    assert_eq!(at("live-1000000.mcap", 0).file_number(), Some(1_000_000));
    assert_eq!(at("live-01.mcap", 0).file_number(), None);
    assert_eq!(at("rec.mcap", 0).file_number(), None);
    // By name, "live-1000000" sorts before "live-999999"; in recording order it follows.
    assert!(at("live-999999.mcap", 7).order_key() < at("live-1000000.mcap", 0).order_key());
    assert!(at("live-000003.mcap", 2).order_key() < at("live-000003.mcap", 10).order_key());
}

#[test]
fn write_mcap_files_are_chunked_and_read_by_every_reader() {
    let dir = scratch("write-mcap");
    let path = dir.join("sim.mcap");
    let msgs: Vec<_> = (0..20).map(message).collect();
    write_mcap(&path, &msgs).unwrap();
    let (got, end) = read_all(&path);
    assert_eq!(end.cut_short_at, None);
    assert_eq!(got.len(), 20);
    for (k, m) in got.iter().enumerate() {
        assert!(same(m, &msgs[k]), "message {k}");
    }
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(!summary.chunk_indexes.is_empty(), "chunked");
    assert!(summary
        .chunk_indexes
        .iter()
        .all(|c| c.compression == "zstd"));
    assert_eq!(mcap_crate_messages(&path).len(), 20);
    // The point-cloud reader finds the 7 clouds and their points.
    let scans = read_mcap_scans(&path).unwrap();
    assert_eq!(scans.len(), 7);
    for (s, k) in scans.iter().zip((0..20).step_by(3)) {
        assert_eq!(s.points.len(), k % 7 + 1);
        assert_eq!(s.points.xyz[0], [0.0, k as f64, 1.0]);
        assert_eq!(s.frame_id, "lidar");
    }
}

#[test]
fn files_too_short_for_a_magic_are_cut_at_zero() {
    let dir = scratch("rec-tiny");
    for b in [&b""[..], b"\x89MC", b"\x89MCAP0\r\n"] {
        let p = dir.join("t.mcap");
        std::fs::write(&p, b).unwrap();
        let (v, end) = read_all(&p);
        assert!(v.is_empty());
        assert_eq!(end.cut_short_at, Some(if b.len() == 8 { 8 } else { 0 }));
    }
    let p = dir.join("t.mcap");
    std::fs::write(&p, b"not an mcap").unwrap();
    assert!(read_log(&p, &mut |_| Ok(())).is_err());
}

#[test]
#[ignore = "needs Python mcap + mcap-ros2-support: .ci/io-validate.sh installs them and runs this with --ignored"]
fn python_mcap_reads_recorder_and_write_mcap_files() {
    let dir = scratch("py-mcap");
    let msgs: Vec<_> = (0..30).map(message).collect();
    let mut rec = Recorder::open(&dir, "live", 4000).unwrap();
    for m in &msgs {
        rec.append(&m.0, m.1, m.2, m.2, &m.3).unwrap();
    }
    rec.finish().unwrap();
    let mut files = Recorder::files(&dir, "live").unwrap();
    assert!(files.len() > 1);
    let sim = dir.join("sim.mcap");
    write_mcap(&sim, &msgs).unwrap();
    files.push(sim);
    let py = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../.ci/mcap_check.py");
    let out = std::process::Command::new(&py)
        .arg(script)
        .args(&files)
        .output()
        .unwrap();
    eprintln!("{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "mcap_check.py failed");
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), files.len());
    let total = |ls: &[serde_json::Value], topic: &str, key: &str| -> f64 {
        ls.iter()
            .map(|l| l["topics"][topic][key].as_f64().unwrap_or(0.0))
            .sum()
    };
    // Independent truth: what the stream holds.
    let n = |r: usize| (0..30).filter(|k| k % 3 == r).count() as f64;
    let widths: f64 = (0..30)
        .filter(|k| k % 3 == 0)
        .map(|k| (k % 7 + 1) as f64)
        .sum();
    let xs = |r: usize| {
        (0..30)
            .filter(|k| k % 3 == r)
            .map(|k| k as f64)
            .sum::<f64>()
    };
    let (rec_lines, sim_line) = lines.split_at(lines.len() - 1);
    for ls in [rec_lines, sim_line] {
        assert_eq!(total(ls, "/lidar/points", "messages"), n(0));
        assert_eq!(total(ls, "/lidar/points", "sum"), widths);
        assert_eq!(total(ls, "/machine/pose", "sum"), xs(1));
        assert_eq!(total(ls, "/odom", "sum"), xs(2));
        assert_eq!(total(ls, "/odom", "messages"), n(2));
    }
}

/// The recording half of [`a_recorder_killed_with_sigkill_loses_no_appended_message`]: runs
/// only in the child process that test starts (it sets `CUTMAP_RECORDER_CHILD`), appends
/// messages until killed and prints the index of each one after `append` returned.
#[test]
fn recorder_child_process() {
    let Ok(dir) = std::env::var("CUTMAP_RECORDER_CHILD") else {
        return;
    };
    use std::io::Write;
    let mut rec = Recorder::open(Path::new(&dir), "kill", u64::MAX).unwrap();
    let out = std::io::stdout();
    for k in 0.. {
        let m = message(k % 50);
        rec.append(&m.0, m.1, k as u64, k as u64, &m.3).unwrap();
        let mut o = out.lock();
        writeln!(o, "appended {k}").unwrap();
        o.flush().unwrap();
    }
}

#[cfg(unix)]
#[test]
fn a_recorder_killed_with_sigkill_loses_no_appended_message() {
    use std::io::BufRead;
    let dir = scratch("rec-kill");
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "recorder_child_process",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("CUTMAP_RECORDER_CHILD", &dir)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut acked = None;
    for line in std::io::BufReader::new(stdout).lines() {
        let line = line.unwrap();
        if let Some(k) = line.strip_prefix("appended ") {
            let k: usize = k.parse().unwrap();
            acked = Some(k);
            if k >= 200 {
                child.kill().unwrap(); // SIGKILL: no destructor, no footer
                break;
            }
        }
    }
    child.wait().unwrap();
    let acked = acked.expect("the child appended messages");
    let files = Recorder::files(&dir, "kill").unwrap();
    assert_eq!(files.len(), 1);
    let (got, end) = read_all(&files[0]);
    assert!(
        got.len() > acked,
        "{} messages read, {} acknowledged",
        got.len(),
        acked + 1
    );
    for (k, m) in got.iter().enumerate() {
        let want = message(k % 50);
        assert_eq!((m.log_time_ns, &m.data), (k as u64, &want.3), "message {k}");
    }
    assert!(end.cut_short_at.is_some(), "no footer after a kill");
}
