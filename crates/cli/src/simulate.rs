//! `cutmap simulate`: the twin's scans as files, for `cutmap detect --scan-list`.

use std::fmt::Write as _;

use anyhow::Result;

use cutmap_core::plan::MachineModel;
use cutmap_sim::files::{design_toml, machine_toml};
use cutmap_sim::{yaw_pitch_roll, Scanner, Scenario};

use cutmap_io::manifest::RunIdHasher;

use crate::args::SimulateArgs;

/// Runs `cutmap simulate`.
pub fn run(a: &SimulateArgs) -> Result<()> {
    let mut scenario = Scenario::paper_rig()?;
    if let Some(seed) = a.seed {
        scenario.advance.seed = seed;
        if let Scanner::TwoAxis(s) = &mut scenario.scanner {
            s.seed = seed;
        }
    }
    let run = scenario.run()?;
    let od = crate::outputs::begin(&a.out)?;
    let out = od.path();
    let mut id = RunIdHasher::new("simulate");
    id.part("seed", format!("{:?}", a.seed).as_bytes());
    let run_id = id.finish();
    // The run id as a comment line in every text file (the manifest lists the rest).
    let stamp = format!("# run_id {run_id}\n");
    let mut list = format!(
        "{stamp}# file x_m y_m z_m yaw_deg pitch_deg roll_deg  (measured machine pose in the roadway)\n",
    );
    let mut truth = Vec::new();
    for (scan, pose) in run.scans.iter().zip(&run.poses) {
        let name = format!("scan{}", pose.index + 1);
        cutmap_io::write_points_ply(&out.join(format!("{name}.ply")), scan.cloud.as_slice())?;
        cutmap_io::write_las(&out.join(format!("{name}.las")), scan.cloud.as_slice())?;
        let (xyz, ypr) = pose.measured_xyz_ypr;
        writeln!(
            list,
            "{name}.ply {:.6} {:.6} {:.6} {:.6} {:.6} {:.6}",
            xyz[0], xyz[1], xyz[2], ypr[0], ypr[1], ypr[2]
        )?;
        let tp = &pose.true_pose;
        truth.push(serde_json::json!({
            "file": format!("{name}.ply"),
            "points": scan.cloud.len(),
            "chainage_m": pose.chainage_m,
            "true_position_m": tp.translation(),
            "true_yaw_pitch_roll_deg": yaw_pitch_roll(&tp.rotation()).map(f64::to_degrees),
        }));
        outln!(
            "{name}: {} points at chainage {:.1} m",
            scan.cloud.len(),
            pose.chainage_m
        );
    }
    cutmap_io::report::write_atomic(&out.join("scans.txt"), list.as_bytes())?;
    cutmap_io::report::write_atomic(
        &out.join("design.toml"),
        (stamp.clone() + &design_toml(&scenario).map_err(anyhow::Error::msg)?).as_bytes(),
    )?;
    let machine = MachineModel::ebz_class_example();
    cutmap_io::report::write_atomic(
        &out.join("machine.toml"),
        (stamp + &machine_toml(&scenario, &machine).map_err(anyhow::Error::msg)?).as_bytes(),
    )?;
    cutmap_io::report::write_json(&out.join("truth.json"), &truth)?;
    crate::outputs::commit(od, &run_id, "simulate")?;
    if let Some(path) = &a.mcap {
        let msgs = cutmap_sim::ros2::twin_messages(
            &run,
            std::time::Duration::from_secs(1),
            "/lidar/points",
            "/machine/pose",
        );
        let msgs: Vec<_> = msgs
            .into_iter()
            .map(|(topic, ty, ns, bytes)| (topic, ty, ns as u64, bytes))
            .collect();
        cutmap_io::ros2::write_mcap(path, &msgs)?;
        outln!(
            "wrote {0}: {1} scans and poses (/lidar/points, /machine/pose); next: cutmap live --replay {0} --design {2}/design.toml --machine {2}/machine.toml --state STATE",
            path.display(),
            run.scans.len(),
            a.out.display()
        );
    }
    let out = &a.out;
    outln!(
        "wrote {}: scans (PLY, LAS), scans.txt, design.toml, machine.toml, truth.json",
        out.display()
    );
    outln!(
        "next: cutmap detect --design {0}/design.toml --machine {0}/machine.toml --scan-list {0}/scans.txt --out {0}/detect",
        out.display()
    );
    Ok(())
}
