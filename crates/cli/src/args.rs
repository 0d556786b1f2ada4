//! Command-line flags, as close to the user's words as possible; validated into library
//! configurations by each command.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// Check and correct a roadheader's cut: map lidar scans into the raster of the designed
/// roadway, find under- and over-excavation, plan the re-cut.
#[derive(Parser, Debug)]
#[command(name = "cutmap", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
    /// Memory budget for any one buffer whose size an input file states (a decompressed
    /// chunk, a table, a file read whole), MiB. Files asking for more are refused.
    #[arg(long, global = true, value_name = "MIB", default_value_t = 1024)]
    pub memory_limit: u64,
}

/// The commands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Map scans into the design raster and classify every occupied cell.
    ///
    /// Scans already in the roadway frame (or the mine frame, with --frame mine) are given
    /// as arguments; scans in the lidar frame come from a --scan-list with a --machine.
    /// Writes report.json, sections.csv and cells.ply into --out, and after each scan the
    /// map so far, map.cutmap, from which --resume continues an interrupted run.
    Detect(DetectArgs),
    /// Plan the re-cut: from the under-excavated cells of the scans' map to cutting-head
    /// setpoints (θ1, θ2, d) with cylinder strokes, checked for safety.
    ///
    /// Takes the same scan arguments as detect, plus a machine file with [boom] and
    /// [cylinders]. The machine's pose is the last scan's (scan list) or --pose. Writes
    /// commands.csv, commands.json and plan.json (regions, unreachable targets, checks),
    /// and the detection outputs.
    Plan(PlanArgs),
    /// Reproduce the paper's experiment in the digital twin (built-in default): three
    /// scans from three advances, the 10 cm and 5 cm raster maps, the compensation
    /// commands, the cut, and a re-scan with no under-excavation left.
    Demo(DemoArgs),
    /// Write the digital twin's scans (lidar frame, PLY and LAS) with the scan list of
    /// their measured poses, the design and the machine file, ready for `cutmap detect`.
    Simulate(SimulateArgs),
    /// Fit a design to a scan: where the roadway frame lies in the scan's coordinates
    /// (origin, azimuth, gradient) and, with --shape, the section's dimensions — robust to
    /// pipes, doors, machines and people in the opening.
    ///
    /// With --design D.toml --fit-placement only the placement of a known design is fitted,
    /// from the design file's [placement]. Writes design.toml (the fitted design, with the
    /// uncertainties as comments), fit.json and fit_sections.csv (residuals per window).
    Fit(FitArgs),
    /// Compare two surveys of one roadway: how the as-built surface changed between them
    /// (a sprayed layer's thickness, convergence, spalling), per column and per section.
    ///
    /// Each of --before and --after is a map saved by `cutmap detect` (its --out folder or
    /// the map.cutmap in it) or scan files, all of the same --design. Writes
    /// compare.json, change_sections.csv, changes.csv, change.png and the two maps
    /// (before/map.cutmap, after/map.cutmap) into --out.
    Compare(CompareArgs),
    /// Write one self-contained HTML report (DIR/report.html) from an output folder of
    /// detect, plan or demo: the summary, the per-section table and the pictures inlined.
    Report(ReportArgs),
    /// The on-machine process: scans from a ROS 2 lidar over Zenoh (or a recording, or the
    /// twin with --twin) into one map, scan by scan, crash-proof; `cutmap live --help` for
    /// its flags. Runs the `cutmap-live` program installed beside `cutmap` (built with
    /// `cargo build --release -p cutmap-live`; it carries the Zenoh transport).
    #[command(disable_help_flag = true)]
    Live(PassArgs),
    /// The survey office's store of every machine of a site: `cutmap office serve` keeps
    /// what the machines publish (docs/messages.md) in one database, `cutmap office
    /// section` asks it. Runs the `cutmap-office` program beside `cutmap` (built with
    /// `cargo build --release -p cutmap-office`).
    #[command(disable_help_flag = true)]
    Office(PassArgs),
}

/// The arguments of `cutmap live` and `cutmap office`, passed on to their program as
/// they are.
#[derive(Args, Debug)]
pub struct PassArgs {
    /// Everything after the command.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub args: Vec<std::ffi::OsString>,
}

/// Flags of `cutmap report`.
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// Output folder of `cutmap detect`, `plan` or `demo` (holding report.json, or
    /// sub-folders that do).
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
}

/// Flags of `cutmap fit`.
#[derive(Args, Debug)]
pub struct FitArgs {
    /// Scan files, in the survey (mine) frame the design's [placement] is in.
    #[arg(value_name = "SCAN", required = true)]
    pub scans: Vec<PathBuf>,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The shape to fit: rectangle, trapezoid, semicircular_arch, segmental_arch,
    /// three_centred_arch or circle (a straight corridor).
    #[arg(long, value_name = "SHAPE", conflicts_with_all = ["design", "fit_placement"])]
    pub shape: Option<String>,
    /// A known design (with --fit-placement).
    #[arg(long, value_name = "DESIGN.toml", requires = "fit_placement")]
    pub design: Option<PathBuf>,
    /// Fit only the placement of --design, from its [placement].
    #[arg(long, requires = "design")]
    pub fit_placement: bool,
    /// A point inside the corridor, `x,y` in the scan's frame (with --shape): for a scan of
    /// several parallel corridors and rooms, the corridor whose walls stand either side of it.
    #[arg(long, value_name = "X,Y", allow_hyphen_values = true)]
    pub near: Option<String>,
    /// Roughly which way the roadway runs, degrees from the scan's X towards its Y (with
    /// --shape): the fitted azimuth is within 90° of it (default: in (−90°, 90°]).
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub azimuth_near: Option<f64>,
    /// Fit a horizontal curve too (with --shape): one circular arc, its radius fitted.
    #[arg(long)]
    pub curved: bool,
    /// Length of the residual report's windows, m.
    #[arg(long, value_name = "M", default_value_t = 1.0)]
    pub section_step: f64,
    /// Name of the fitted design (default: the first scan's file name).
    #[arg(long, value_name = "NAME")]
    pub name: Option<String>,
}

/// Flags of `cutmap compare`.
#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The roadway's design file (both surveys are of it).
    #[arg(long, value_name = "DESIGN.toml")]
    pub design: PathBuf,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The first survey: a saved map (a `cutmap detect` output folder, or its map.cutmap)
    /// or scan files.
    #[arg(long, value_name = "MAP|SCAN", num_args = 1.., required = true)]
    pub before: Vec<PathBuf>,
    /// The second survey, as --before.
    #[arg(long, value_name = "MAP|SCAN", num_args = 1.., required = true)]
    pub after: Vec<PathBuf>,
    /// Which frame scan files are in (a map made from mine-frame scans wants it too).
    #[arg(long, value_enum, default_value_t = ScanFrame::Roadway)]
    pub frame: ScanFrame,
    /// The machine file the maps were made with (maps from a scan list carry its body
    /// mask in their settings).
    #[arg(long, value_name = "MACHINE.toml")]
    pub machine: Option<PathBuf>,
    /// |Δ| from which a column counts as changed, m (half a layer's thickness gives its
    /// area unbiased).
    #[arg(long, value_name = "M", default_value_t = 0.01)]
    pub threshold: f64,
    /// Cell edge, m, as the maps were made (default: the design's).
    #[arg(long, value_name = "M")]
    pub cell: Option<f64>,
    /// Hits a cell needs, as the maps were made (default: the design's).
    #[arg(long, value_name = "N")]
    pub min_hits: Option<u32>,
    /// Face, as the maps were made: auto, none or a chainage (default: the design's).
    #[arg(long, value_name = "auto|none|M")]
    pub face: Option<String>,
    /// Length of the section windows, m (default: the design's).
    #[arg(long, value_name = "M")]
    pub section_step: Option<f64>,
    /// Write no change.png.
    #[arg(long)]
    pub no_pictures: bool,
}

/// Flags of `cutmap simulate`.
#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Seed of the scanner noise and the pose errors (the built-in scenario's by default).
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Also write the scans and their measured poses as a ROS 2 recording (MCAP: topics
    /// /lidar/points and /machine/pose, one scan a second) for `cutmap live --replay`.
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
}

/// Flags of `cutmap demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Output folder for reports, cell PLYs, commands and summary.json.
    #[arg(long, value_name = "DIR", default_value = "out/demo")]
    pub out: PathBuf,
    /// Compensation rounds at most (plan, cut, re-scan), each from the best machine position.
    #[arg(long, value_name = "N", default_value_t = 6)]
    pub max_rounds: usize,
    /// Write no pictures (cross-sections, unrolled map, 3D views, commands) and no
    /// report.html.
    #[arg(long)]
    pub no_pictures: bool,
}

/// Flags of `cutmap plan`.
#[derive(Args, Debug)]
pub struct PlanArgs {
    /// The scans, design and detection settings.
    #[command(flatten)]
    pub detect: DetectArgs,
    /// Plan from a map saved by `cutmap detect` (its --out/map.cutmap) instead of
    /// mapping scans again; give the design (and, if the map came from a scan list, the
    /// same --machine and --scan-list) it was made with.
    #[arg(long, value_name = "MAP")]
    pub map: Option<PathBuf>,
    /// The machine's pose in the roadway for the cut, `x_m,y_m,z_m,yaw_deg,pitch_deg,roll_deg`
    /// (default: the last scan's pose from the scan list).
    #[arg(long, value_name = "X,Y,Z,YAW,PITCH,ROLL", allow_hyphen_values = true)]
    pub pose: Option<String>,
    /// Choose the machine stations: `auto` puts the machine wherever along the roadway
    /// (and across it, if the machine file's `[tramming] lateral_offsets_m` allows) it
    /// needs to stand to reach every target, from as few stations as it can, and plans
    /// each; needs `[tramming] speed_m_per_s` to time the tramming. A --pose (or the last
    /// scan's) is then where the machine trams from.
    #[arg(long, value_enum, value_name = "auto")]
    pub stations: Option<StationsArg>,
    /// The boom's state now, as joints `theta1_deg,theta2_deg,d_m` (slew, lift,
    /// telescope): the move from it to the first command — with --stations auto, the
    /// boom's move to its travel state before the first tram — is checked and timed.
    #[arg(
        long,
        value_name = "T1_DEG,T2_DEG,D_M",
        allow_hyphen_values = true,
        conflicts_with = "boom_strokes"
    )]
    pub boom_joints: Option<String>,
    /// The boom's state now, as the stroke sensors read it:
    /// `slew_left_m,slew_right_m,lift_m,telescopic_m` (each Δl from the cylinder's length
    /// at θ = 0; the telescope's is d). Like --boom-joints.
    #[arg(long, value_name = "L,R,LIFT,TELE", allow_hyphen_values = true)]
    pub boom_strokes: Option<String>,
    /// Safety margin kept inside outline + t_pos and inside every limit, m.
    #[arg(long, value_name = "M", default_value_t = 0.01)]
    pub safety_margin: f64,
    /// Check and report only: write no command files.
    #[arg(long)]
    pub dry_run: bool,
}

/// How `plan` places the machine.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum StationsArg {
    /// Choose the stations from the targets and the machine's reach.
    Auto,
}

/// Which frame positional scan files are in.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScanFrame {
    /// The roadway frame: origin at the opening point on the floor centreline, X forward.
    Roadway,
    /// The mine survey frame; the design file's [placement] maps it to the roadway.
    Mine,
}

/// Which rule decides a cell's class.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum RuleArg {
    /// The cell's own points against the tolerance band (default).
    Points,
    /// The paper's rule: the zone of the cell centre.
    Centre,
}

/// Flags of `cutmap detect`.
#[derive(Args, Debug, Clone)]
pub struct DetectArgs {
    /// Design file (TOML): alignment, section, tolerances, raster. See docs/design-file.md.
    #[arg(long, value_name = "DESIGN.toml")]
    pub design: PathBuf,
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Scan files (PLY, XYZ/CSV, LAS/LAZ; format from content) in the frame of --frame.
    #[arg(value_name = "SCAN")]
    pub scans: Vec<PathBuf>,
    /// Frame of the positional scan files.
    #[arg(long, value_enum, default_value_t = ScanFrame::Roadway)]
    pub frame: ScanFrame,
    /// Machine file (TOML): lidar mounting, navigation convention, body mask. Needed with
    /// --scan-list.
    #[arg(long, value_name = "MACHINE.toml")]
    pub machine: Option<PathBuf>,
    /// Scan list for scans in the lidar frame: one line per scan,
    /// `file x_m y_m z_m yaw_deg pitch_deg roll_deg` (the machine's pose in the roadway).
    /// Files are relative to the list and must lie inside its folder.
    #[arg(long, value_name = "LIST")]
    pub scan_list: Option<PathBuf>,
    /// Let the scan list name files outside its own folder (absolute paths, `../`, links
    /// that lead out).
    #[arg(long)]
    pub allow_outside: bool,
    /// Cell edge, m, in all three directions (overrides the design file's raster.cell_m).
    #[arg(long, value_name = "M")]
    pub cell: Option<f64>,
    /// Minimum points for a cell to count as occupied (isolated-return filter).
    #[arg(long, value_name = "N")]
    pub min_hits: Option<u32>,
    /// Working face: `auto` (found from each scan), `none`, or a chainage in m.
    #[arg(long, value_name = "auto|none|M")]
    pub face: Option<String>,
    /// Cells within this distance before the face belong to the face, m.
    #[arg(long, value_name = "M")]
    pub face_setback: Option<f64>,
    /// Length of each reported section window, m.
    #[arg(long, value_name = "M")]
    pub section_step: Option<f64>,
    /// Which rule decides a cell's class.
    #[arg(long, value_enum)]
    pub rule: Option<RuleArg>,
    /// Raster margin beyond the outline's bounding box, m: points farther out are dropped
    /// and counted.
    #[arg(long, value_name = "M")]
    pub margin: Option<f64>,
    /// Turn off the scan checks (pose jump, partial scan, dust, wrong roadway). With a
    /// face rule other than auto, points then go straight into the map, so a file larger
    /// than memory streams through.
    #[arg(long)]
    pub no_scan_checks: bool,
    /// Drop returns nearer than this to the scanner, m (lidar-frame scans).
    #[arg(long, value_name = "M")]
    pub min_range: Option<f64>,
    /// Drop returns farther than this from the scanner, m (lidar-frame scans).
    #[arg(long, value_name = "M")]
    pub max_range: Option<f64>,
    /// Print the report summary as JSON on stdout instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Resume an interrupted run from the map it saved after each scan, DIR/map.cutmap
    /// (DIR is normally that run's --out folder; a map file may be named directly): the
    /// scans already in it (same files, sizes, content and poses, in the same order) are
    /// skipped, the rest mapped. The map must come from the same design file and settings.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Write no pictures (section_<chainage>.png, unrolled.png, view3d.png, commands.png).
    #[arg(long)]
    pub no_pictures: bool,
}
