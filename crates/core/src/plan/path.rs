//! Ordering the setpoints of one pass into a cutting sequence.
//!
//! The targets of a region form a grid on the unrolled outline (outline length u ×
//! chainage s). A boustrophedon (serpentine) over that grid moves the head one lattice
//! step at a time except where it turns into the next row, so every move is about one
//! spacing of joint motion, the order is predictable for the operator, and it is what a
//! roadheader does when it sweeps a surface. Rows can run along the outline (sweeps
//! across the section, stepping along the chainage) or along the chainage; either can
//! start at either end. The four candidates are costed with the cylinders' own move-time
//! model (`Cylinders::move_time`, slowest cylinder governs), including the move from the
//! boom's current state, and the cheapest is taken. A nearest-neighbour tour with 2-opt
//! would not beat a serpentine on a full grid and is less predictable.

use crate::kinematics::{Cylinders, JointState};

/// One setpoint to order: lattice indices and joint state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Item {
    pub iu: i64,
    pub is: i64,
    pub q: JointState,
}

fn serpentine(items: &[Item], along_outline: bool) -> Vec<usize> {
    let key = |it: &Item| {
        if along_outline {
            (it.is, it.iu)
        } else {
            (it.iu, it.is)
        }
    };
    let mut idx: Vec<usize> = (0..items.len()).collect();
    idx.sort_by_key(|&i| key(&items[i]));
    let mut out = Vec::with_capacity(idx.len());
    let mut row: Vec<usize> = Vec::new();
    let mut row_no = 0usize;
    let mut current = None;
    for i in idx {
        let major = key(&items[i]).0;
        if current != Some(major) {
            if !row.is_empty() {
                if row_no % 2 == 1 {
                    row.reverse();
                }
                out.append(&mut row);
                row_no += 1;
            }
            current = Some(major);
        }
        row.push(i);
    }
    if row_no % 2 == 1 {
        row.reverse();
    }
    out.append(&mut row);
    out
}

fn cost(items: &[Item], order: &[usize], from: Option<&JointState>, cyl: &Cylinders) -> f64 {
    let mut t = 0.0;
    let mut prev = from.copied();
    for &i in order {
        if let Some(p) = prev {
            let m = cyl.move_time(&p, &items[i].q);
            t += if m.is_finite() { m } else { 1e9 };
        }
        prev = Some(items[i].q);
    }
    t
}

/// The cheapest serpentine over `items`, starting from `from` (the boom's state before).
pub(crate) fn order(items: &[Item], from: Option<&JointState>, cyl: &Cylinders) -> Vec<usize> {
    let mut best: Option<(f64, Vec<usize>)> = None;
    for along in [true, false] {
        let fwd = serpentine(items, along);
        let mut rev = fwd.clone();
        rev.reverse();
        for cand in [fwd, rev] {
            let c = cost(items, &cand, from, cyl);
            if best.as_ref().is_none_or(|(b, _)| c < *b - 1e-12) {
                best = Some((c, cand));
            }
        }
    }
    best.map(|(_, o)| o).unwrap_or_default()
}
