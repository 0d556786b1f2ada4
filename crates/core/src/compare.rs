//! As-built against as-built (`cutmap compare`): how the as-built surface of one roadway
//! changed between two maps of the same design and raster — a shotcrete or lining
//! layer's thickness, convergence, spalling — per column, per section window and in all.
//!
//! The change of a column (chainage slice × outline-length bin) is Δ = δ_after − δ_before
//! of the as-built surface both maps see there ([`RoadwayMap::columns`]: the one surface
//! estimator, the mean δ of the surface's points). Δ < 0: the surface came inward (a
//! layer sprayed on, convergence); Δ > 0: it went outward (more cut, spalling). A column
//! only one map sees is not compared, and counted as such. The areas count the columns
//! whose |Δ| is at least `threshold_m`: below it a change is taken for the noise of a
//! column's mean (a few millimetres); with the threshold at half a layer's thickness the
//! layer's area comes out unbiased (a column on the layer's edge counts if the layer
//! covers more than half of it). The volumes and the mean thicknesses are over those
//! columns, area-weighted.

use crate::engine::{Column, RoadwayMap};

/// One column both maps see.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ColumnChange {
    /// Slice index along the chainage.
    pub i: i32,
    /// Outline length bin.
    pub u_bin: u32,
    /// Chainage of the slice centre, m.
    pub chainage_m: f64,
    /// Outline length of the bin centre, m (from the outline's first vertex).
    pub u_m: f64,
    /// δ of the surface in the first map, m.
    pub before_m: f64,
    /// δ of the surface in the second map, m.
    pub after_m: f64,
    /// Δ = after − before, m (< 0 inward, > 0 outward).
    pub change_m: f64,
    /// Surface area the column stands for, m² (the first map's).
    pub area_m2: f64,
}

/// The change over a stretch of the roadway (a section window, or all of it).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChangeSummary {
    /// Start chainage, m.
    pub chainage_from_m: f64,
    /// End chainage, m.
    pub chainage_to_m: f64,
    /// Columns both maps see.
    pub columns_compared: u64,
    /// Their surface area, m².
    pub area_compared_m2: f64,
    /// Area-weighted mean Δ over the compared columns, m (`None`: none compared).
    pub mean_change_m: Option<f64>,
    /// Smallest Δ (most inward), m.
    pub min_change_m: Option<f64>,
    /// Largest Δ (most outward), m.
    pub max_change_m: Option<f64>,
    /// Area where Δ ≤ −threshold, m².
    pub inward_area_m2: f64,
    /// Area where Δ ≥ +threshold, m².
    pub outward_area_m2: f64,
    /// Σ −Δ·area over the inward columns, m³ (e.g. sprayed shotcrete).
    pub inward_volume_m3: f64,
    /// Σ Δ·area over the outward columns, m³.
    pub outward_volume_m3: f64,
    /// Mean thickness of the inward change (volume / area), m.
    pub mean_inward_m: Option<f64>,
    /// Mean depth of the outward change, m.
    pub mean_outward_m: Option<f64>,
}

/// What changed between two maps.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Comparison {
    /// |Δ| from which a column counts as changed, m.
    pub threshold_m: f64,
    /// Length of the section windows, m.
    pub section_step_m: f64,
    /// Columns with a surface in the first map.
    pub columns_before: u64,
    /// Columns with a surface in the second map.
    pub columns_after: u64,
    /// The whole compared stretch.
    pub total: ChangeSummary,
    /// Per section window (`section_step_m` from chainage 0), windows with a compared
    /// column only.
    pub sections: Vec<ChangeSummary>,
    /// Every compared column, by (slice, bin).
    pub columns: Vec<ColumnChange>,
}

/// Why two maps cannot be compared.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CompareError {
    /// The rasters differ (another design, cell size or extent).
    #[error("the maps are on different rasters: {0}; compare maps made with the same design file and cell size")]
    Raster(String),
    /// A setting is out of range.
    #[error("{field} = {value}: expected {expected}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
}

/// Compares `before` and `after` (module doc).
pub fn compare(
    before: &RoadwayMap,
    after: &RoadwayMap,
    threshold_m: f64,
    section_step_m: f64,
) -> Result<Comparison, CompareError> {
    if !(threshold_m.is_finite() && threshold_m >= 0.0) {
        return Err(CompareError::Setting {
            field: "threshold_m",
            value: threshold_m,
            expected: "a finite number >= 0",
        });
    }
    if !(section_step_m.is_finite() && section_step_m > 0.0) {
        return Err(CompareError::Setting {
            field: "section_step_m",
            value: section_step_m,
            expected: "a finite number > 0",
        });
    }
    let (ga, gb) = (before.grid(), after.grid());
    let shape = |g: &crate::raster::RasterGrid| (g.cell(), g.slices(), g.u_bins(), g.u_bin_m());
    if shape(ga) != shape(gb) {
        return Err(CompareError::Raster(format!(
            "cell, slices, outline bins, bin length {:?} against {:?}",
            shape(ga),
            shape(gb)
        )));
    }
    let (a, b) = (before.columns(), after.columns());
    let (e1, ub) = (ga.cell().along, ga.u_bin_m());
    let columns = matched(&a, &b, e1, ub);
    let window = |c: &ColumnChange| (c.chainage_m / section_step_m).floor() as i64;
    let mut sections: Vec<ChangeSummary> = Vec::new();
    let mut at = 0;
    while at < columns.len() {
        let w = window(&columns[at]);
        let end = at + columns[at..].iter().take_while(|c| window(c) == w).count();
        let from = w as f64 * section_step_m;
        sections.push(summary(
            &columns[at..end],
            threshold_m,
            from,
            from + section_step_m,
        ));
        at = end;
    }
    let span = |f: fn(&ChangeSummary) -> f64| sections.iter().map(f);
    let total = summary(
        &columns,
        threshold_m,
        span(|s| s.chainage_from_m).fold(f64::INFINITY, f64::min),
        span(|s| s.chainage_to_m).fold(f64::NEG_INFINITY, f64::max),
    );
    Ok(Comparison {
        threshold_m,
        section_step_m,
        columns_before: a.len() as u64,
        columns_after: b.len() as u64,
        total,
        sections,
        columns,
    })
}

/// The columns of `a` and `b` (both sorted by (slice, bin)) that both hold, sorted by
/// chainage (slice) then bin.
fn matched(a: &[Column], b: &[Column], e1: f64, ub: f64) -> Vec<ColumnChange> {
    let key = |c: &Column| (c.i, c.u_bin);
    let mut out = Vec::with_capacity(a.len().min(b.len()));
    let (mut x, mut y) = (0, 0);
    while x < a.len() && y < b.len() {
        match key(&a[x]).cmp(&key(&b[y])) {
            std::cmp::Ordering::Less => x += 1,
            std::cmp::Ordering::Greater => y += 1,
            std::cmp::Ordering::Equal => {
                let (p, q) = (&a[x], &b[y]);
                out.push(ColumnChange {
                    i: p.i,
                    u_bin: p.u_bin,
                    chainage_m: (p.i as f64 + 0.5) * e1,
                    u_m: (p.u_bin as f64 + 0.5) * ub,
                    before_m: p.delta,
                    after_m: q.delta,
                    change_m: q.delta - p.delta,
                    area_m2: p.area_m2,
                });
                x += 1;
                y += 1;
            }
        }
    }
    out
}

fn summary(cols: &[ColumnChange], threshold: f64, from: f64, to: f64) -> ChangeSummary {
    let mut s = ChangeSummary {
        chainage_from_m: from,
        chainage_to_m: to,
        ..ChangeSummary::default()
    };
    let mut weighted = 0.0;
    for c in cols {
        s.columns_compared += 1;
        s.area_compared_m2 += c.area_m2;
        weighted += c.change_m * c.area_m2;
        s.min_change_m = Some(s.min_change_m.map_or(c.change_m, |m| m.min(c.change_m)));
        s.max_change_m = Some(s.max_change_m.map_or(c.change_m, |m| m.max(c.change_m)));
        if c.change_m <= -threshold && c.change_m < 0.0 {
            s.inward_area_m2 += c.area_m2;
            s.inward_volume_m3 -= c.change_m * c.area_m2;
        } else if c.change_m >= threshold && c.change_m > 0.0 {
            s.outward_area_m2 += c.area_m2;
            s.outward_volume_m3 += c.change_m * c.area_m2;
        }
    }
    let ratio = |v: f64, a: f64| (a > 0.0).then(|| v / a);
    s.mean_change_m = ratio(weighted, s.area_compared_m2);
    s.mean_inward_m = ratio(s.inward_volume_m3, s.inward_area_m2);
    s.mean_outward_m = ratio(s.outward_volume_m3, s.outward_area_m2);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn col(i: i32, u_bin: u32, delta: f64) -> Column {
        Column {
            i,
            u_bin,
            delta,
            points: 10,
            band_under_m: 0.1,
            band_over_m: 0.1,
            area_m2: 0.01,
        }
    }

    #[test]
    fn columns_match_by_slice_and_bin_and_sum_by_threshold() {
        let a = [
            col(0, 0, 0.0),
            col(0, 1, 0.0),
            col(1, 0, 0.01),
            col(3, 2, 0.0),
        ];
        let b = [
            col(0, 1, -0.05),
            col(1, 0, 0.04),
            col(2, 0, 0.0),
            col(3, 2, -0.004),
        ];
        let m = matched(&a, &b, 0.1, 0.1);
        let keys: Vec<_> = m.iter().map(|c| (c.i, c.u_bin)).collect();
        assert_eq!(keys, [(0, 1), (1, 0), (3, 2)]);
        assert!((m[1].change_m - 0.03).abs() < 1e-12);
        assert!((m[0].chainage_m - 0.05).abs() < 1e-12 && (m[0].u_m - 0.15).abs() < 1e-12);
        let s = summary(&m, 0.01, 0.0, 1.0);
        assert_eq!(s.columns_compared, 3);
        assert!((s.inward_area_m2 - 0.01).abs() < 1e-12, "{s:?}");
        assert!((s.outward_area_m2 - 0.01).abs() < 1e-12);
        assert!((s.inward_volume_m3 - 0.05 * 0.01).abs() < 1e-12);
        assert!((s.mean_inward_m.unwrap() - 0.05).abs() < 1e-12);
        assert_eq!(s.min_change_m, Some(-0.05));
        assert!((s.mean_change_m.unwrap() - (-0.05 + 0.03 - 0.004) / 3.0).abs() < 1e-12);
        // Below the threshold: compared, not counted.
        let none = summary(&m[2..], 0.01, 0.0, 1.0);
        assert_eq!((none.inward_area_m2, none.mean_inward_m), (0.0, None));
    }

    #[test]
    fn an_empty_comparison_has_no_means() {
        let s = summary(&[], 0.01, 0.0, 1.0);
        assert_eq!(s.columns_compared, 0);
        assert_eq!(s.mean_change_m, None);
        assert_eq!(s.min_change_m, None);
    }
}
