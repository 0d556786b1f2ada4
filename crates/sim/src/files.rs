//! The twin's design and machine as the files `cutmap detect`, `plan` and `live` read:
//! for `cutmap simulate` (which writes them beside the scans) and `cutmap live --twin`
//! (which writes them into its state folder).

use std::fmt::Write as _;

use cutmap_core::design::Shape;
use cutmap_core::kinematics::KinematicsConfig;
use cutmap_core::plan::MachineModel;

use crate::{yaw_pitch_roll, Scenario};

/// The design as a design file (the built-in scenario: one straight, a standard shape).
pub fn design_toml(s: &Scenario) -> Result<String, String> {
    let d = &s.design;
    let mut t = String::from(
        "# Written by cutmap simulate: the built-in scenario's design.\nname = \"paper-rig\"\n\n",
    );
    for e in d.alignment.specs() {
        if e.radius_m.is_some() {
            return Err("the twin writes straight alignments only".into());
        }
        writeln!(
            t,
            "[[alignment.element]]\nkind = \"straight\"\nlength_m = {}\ngradient_deg = {}\n",
            e.length_m,
            e.gradient.to_degrees()
        )
        .map_err(|e| e.to_string())?;
    }
    match d.section.shape() {
        Shape::Rectangle { width, height } => writeln!(t, "[section]\nshape = \"rectangle\"\nwidth_m = {width}\nheight_m = {height}\n").map_err(|e| e.to_string())?,
        Shape::SemicircularArch { width, wall_height } => writeln!(t, "[section]\nshape = \"semicircular_arch\"\nwidth_m = {width}\nwall_height_m = {wall_height}\n").map_err(|e| e.to_string())?,
        other => return Err(format!("the twin cannot write a {other:?} section")),
    }
    let tol = &d.tolerance;
    writeln!(
        t,
        "[tolerance]\nover_m = {}\nunder_m = {}\nfloor_over_m = {}\nfloor_under_m = {}\n",
        tol.over_m, tol.under_m, tol.floor_over_m, tol.floor_under_m
    )
    .map_err(|e| e.to_string())?;
    writeln!(
        t,
        "[raster]\ncell_m = 0.10\n\n[detect]\nface_chainage_m = {}",
        s.as_built.face_chainage_m
    )
    .map_err(|e| e.to_string())?;
    Ok(t)
}

/// The machine as a machine file: mount, body mask (with the twin's margin), boom.
pub fn machine_toml(s: &Scenario, machine: &MachineModel) -> Result<String, String> {
    let mount = &s.machine.mount;
    let ypr = yaw_pitch_roll(&mount.rotation()).map(f64::to_degrees);
    let p = mount.translation();
    let mut t = String::from(
        "# Written by cutmap simulate: the twin's roadheader.\nname = \"paper-rig-roadheader\"\n\n",
    );
    writeln!(t, "[lidar]\nrotation = \"yaw_pitch_roll\"\nangles_deg = [{:.9}, {:.9}, {:.9}]\nposition_m = [{}, {}, {}]\nresolution_deg = {}\n", ypr[0], ypr[1], ypr[2], p[0], p[1], p[2], s.clear_bin_deg()).map_err(|e| e.to_string())?;
    // The twin's pose error: each coordinate and angle off by a normal error of σ = half
    // its limit (clipped at the limit).
    writeln!(
        t,
        "[navigation]\nrotation = \"yaw_pitch_roll\"\nposition_sigma_m = {}\nangle_sigma_deg = {}\n",
        0.5 * s.advance.pose_noise_m,
        0.5 * s.advance.pose_noise_deg
    ).map_err(|e| e.to_string())?;
    if let Some(v) = machine.tram_speed_m_per_s {
        writeln!(t, "[tramming]\nspeed_m_per_s = {v}\n").map_err(|e| e.to_string())?;
    }
    for b in s.machine.mask(s.mask_margin_m()) {
        writeln!(
            t,
            "[[body_mask]]\nname = \"{}\"\nmin_m = [{}, {}, {}]\nmax_m = [{}, {}, {}]\n",
            b.name, b.min[0], b.min[1], b.min[2], b.max[0], b.max[1], b.max[2]
        )
        .map_err(|e| e.to_string())?;
    }
    let mut k =
        KinematicsConfig::from_model(&machine.geometry, &machine.limits, &machine.cylinders);
    k.boom.body_radius_m = Some(machine.boom_radius_m);
    t.push_str(&toml::to_string(&k).map_err(|e| format!("machine kinematics: {e}"))?);
    Ok(t)
}
