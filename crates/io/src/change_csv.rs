//! The tables of `cutmap compare` ([`cutmap_core::compare::Comparison`]): the change per
//! section window (`change_sections.csv`) and per compared column (`changes.csv`), with
//! the run id in the last column of every row, like `detect`'s `sections.csv`.

use std::fmt::Write as _;
use std::path::Path;

use cutmap_core::compare::{ChangeSummary, Comparison};

use crate::manifest::RunId;
use crate::report::write_atomic;
use crate::IoError;

/// Writes one row per section window with a compared column.
pub fn write_change_sections_csv(
    path: &Path,
    c: &Comparison,
    run_id: &RunId,
) -> Result<(), IoError> {
    let mut s = String::from(
        "chainage_from_m,chainage_to_m,columns_compared,area_compared_m2,mean_change_m,min_change_m,max_change_m,inward_area_m2,outward_area_m2,inward_volume_m3,outward_volume_m3,mean_inward_m,mean_outward_m,run_id\n",
    );
    for r in &c.sections {
        row(&mut s, r, run_id);
    }
    write_atomic(path, s.as_bytes())
}

fn row(s: &mut String, r: &ChangeSummary, run_id: &RunId) {
    let o = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.4}"));
    let _ = writeln!(
        s,
        "{:.3},{:.3},{},{:.4},{},{},{},{:.4},{:.4},{:.5},{:.5},{},{},{}",
        r.chainage_from_m,
        r.chainage_to_m,
        r.columns_compared,
        r.area_compared_m2,
        o(r.mean_change_m),
        o(r.min_change_m),
        o(r.max_change_m),
        r.inward_area_m2,
        r.outward_area_m2,
        r.inward_volume_m3,
        r.outward_volume_m3,
        o(r.mean_inward_m),
        o(r.mean_outward_m),
        run_id
    );
}

/// Writes one row per column both maps see: where it is, δ before and after, Δ, area.
pub fn write_changes_csv(path: &Path, c: &Comparison, run_id: &RunId) -> Result<(), IoError> {
    let mut s = String::with_capacity(64 * c.columns.len() + 128);
    s.push_str("chainage_m,u_m,before_m,after_m,change_m,area_m2,run_id\n");
    for x in &c.columns {
        let _ = writeln!(
            s,
            "{:.3},{:.3},{:.4},{:.4},{:.4},{:.5},{}",
            x.chainage_m, x.u_m, x.before_m, x.after_m, x.change_m, x.area_m2, run_id
        );
    }
    write_atomic(path, s.as_bytes())
}
