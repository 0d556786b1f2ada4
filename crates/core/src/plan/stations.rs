//! Machine stations (issue 17): where to put the machine so that every target the plan
//! can reach is reached, from as few stations as it can, in one tramming direction.
//!
//! **Candidates.** A station is a position of the body origin on the roadway's centre
//! line at chainage s (plus a lateral offset, if the machine file allows any), the body
//! aligned with the design's roadway frame there ([`station_pose`]). Candidates lie on a
//! grid of chainages k·step (default 0.25 m, anchored at chainage 0) over the range from
//! which the boom could reach any target: within the arc of a chord of R of the
//! targets' chainages, R bounding the distance from the body origin to a target (turntable
//! offsets + pivot offset + pivot height + boom + telescope + head radius + the
//! outline's largest distance from the centre line + the largest lateral offset; an arc
//! of chord c that turns less than a half circle is at most c·π/2 long); inside the
//! design's length; and, with a working face, with the slewing axis
//! (a0 + a1 ahead of the body origin) behind the face — the machine's body cannot stand
//! in rock.
//!
//! **Which candidate reaches which target** is the planner's own check,
//! [`PlanTargets::reach`]: the same setpoints (every pass, with the pose-uncertainty
//! pull-back, joint, stroke, ball, boom and face tests) that [`plan_targets`] cuts.
//!
//! **Choice.** Fewest stations covering every reachable target is set cover, NP-hard in
//! general. The greedy rule — take the candidate that reaches most targets not yet
//! reached, until all are — is within a factor H(n) ≤ 1 + ln n of the optimum for n
//! targets (Johnson 1974, Chvátal 1979), and no polynomial rule does better in general.
//! That is fine here: the targets along a roadway are reached from intervals of
//! chainage, where greedy is usually optimal, and the answer is a handful of stations,
//! where a factor of ln n means at most a station or so too many. Greedy is then
//! improved on: an exact depth-first search (over the candidates no other candidate
//! dominates, branching on the uncovered target fewest of them reach) looks for a cover
//! with one station fewer, again and again, until it proves none exists or runs out of
//! its budget of search nodes ([`StationChoice::proven_fewest`] says which). The cover is
//! finally pruned: each station whose targets the others reach too is dropped, so no
//! station is redundant. Ties go to the earlier candidate (lower chainage,
//! then smaller offset). Stations are ordered along the roadway in one direction: from the
//! end nearer the machine's present position if it is known, else in the direction of
//! advance (increasing chainage). Each target is cut from the first station in that order
//! that reaches it.
//!
//! **Plans.** [`plan_stations`] plans each station's targets with [`plan_targets`].
//! Before every tram the boom moves to its travel state (straight ahead, level, telescope
//! in: [`super::MachineModel::travel_state`]) — a move planned, checked and timed like
//! any other (`retract.rs`), whose setpoints end the station's commands — and trams in
//! it, so each station's first move is checked and timed from the travel state; every
//! tram is timed at the machine's crawler speed. A retract no safe move makes stops the
//! plan there: the machine must not tram with its boom out.

use crate::design::Design;
use crate::frames::{Body, Point, Roadway, Transform};
use crate::kinematics::JointState;

use super::target_set::PlanTargets;
use super::{bad, plan_targets_from, Plan, PlanError};

/// Where the station choice may put the machine.
#[derive(Clone, Debug, PartialEq)]
pub struct StationConfig {
    /// Spacing of candidate chainages, m (default 0.25).
    pub step_m: f64,
    /// Lateral offsets of the body origin from the centre line the machine may stand at,
    /// m, positive left (default: only 0, on the centre line).
    pub lateral_offsets_m: Vec<f64>,
    /// Limit the candidates to this chainage range, m (ends included); default: the
    /// whole range from which the boom could reach a target.
    pub chainage_range_m: Option<(f64, f64)>,
}

impl Default for StationConfig {
    fn default() -> Self {
        StationConfig {
            step_m: 0.25,
            lateral_offsets_m: vec![0.0],
            chainage_range_m: None,
        }
    }
}

/// One chosen station.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StationSpot {
    /// Chainage of the body origin, m.
    pub chainage_m: f64,
    /// Lateral offset of the body origin from the centre line, m (positive left).
    pub left_m: f64,
    /// Ids of the targets cut from this station.
    pub targets: Vec<usize>,
}

/// A target no candidate station reaches, and the limit that stops it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct UnreachedTarget {
    /// Target id.
    pub id: usize,
    /// Region id.
    pub region: usize,
    /// Target chainage, section y and z, m.
    pub chainage_m: f64,
    /// Section y, m.
    pub y_m: f64,
    /// Section z, m.
    pub z_m: f64,
    /// The check's answer from the candidate that has the target straight ahead of the
    /// boom's pivot (chainage nearest target − (a0 + a1 + a2 + a34)).
    pub reason: String,
    /// Chainage of that candidate, m.
    pub from_chainage_m: f64,
}

/// The stations chosen for a set of targets.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StationChoice {
    /// The stations, in tramming order.
    pub stations: Vec<StationSpot>,
    /// Targets no candidate reaches.
    pub unreached: Vec<UnreachedTarget>,
    /// Number of targets.
    pub targets: usize,
    /// Number of candidate stations tried, and their chainage range, m.
    pub candidates: usize,
    /// First and last candidate chainage, m (`None` without candidates).
    pub candidate_range_m: Option<(f64, f64)>,
    /// The single candidate reaching most targets: its chainage, m, and how many.
    pub best_single: Option<(f64, usize)>,
    /// Why one station is not enough (a target the best single station misses and
    /// the limit that stops it), when more than one is chosen.
    pub why_more: Option<String>,
    /// Whether the exact search proved that no fewer candidates reach every reachable
    /// target (false: it ran out of its budget, and the greedy bound is what holds).
    pub proven_fewest: bool,
}

/// The body's pose at a station: the design's roadway frame at `chainage_m` (X along the
/// centre line, Y left, Z up), its origin `left_m` to the left of the centre line.
pub fn station_pose(design: &Design, chainage_m: f64, left_m: f64) -> Transform<Body, Roadway> {
    let (c, x, y, z) = design.alignment.frame_at(chainage_m);
    let m = nalgebra::Matrix3::new(x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]);
    Transform::assume_matrix(
        m,
        [
            c[0] + left_m * y[0],
            c[1] + left_m * y[1],
            c[2] + left_m * y[2],
        ],
    )
}

/// The candidate stations (chainage, offset) of `config` for `targets` (module doc).
fn candidates(
    targets: &PlanTargets<'_>,
    config: &StationConfig,
) -> Result<Vec<(f64, f64)>, PlanError> {
    let step = config.step_m;
    if !(step.is_finite() && (0.01..=10.0).contains(&step)) {
        return Err(bad(
            "stations.step_m",
            step,
            "must be between 0.01 and 10 m",
        ));
    }
    let mut offsets = config.lateral_offsets_m.clone();
    if offsets.is_empty() {
        return Err(bad(
            "stations.lateral_offsets_m",
            f64::NAN,
            "at least one offset (0: on the centre line)",
        ));
    }
    for &o in &offsets {
        if !(o.is_finite() && o.abs() <= 10.0) {
            return Err(bad(
                "stations.lateral_offsets_m",
                o,
                "every offset must be within ±10 m",
            ));
        }
    }
    offsets.sort_by(|a, b| a.abs().total_cmp(&b.abs()).then(a.total_cmp(b)));
    offsets.dedup();
    let points = targets.points();
    let design = targets.design();
    let Some((smin, smax)) = points.iter().fold(None, |acc: Option<(f64, f64)>, p| {
        Some(acc.map_or((p.chainage_m, p.chainage_m), |(a, b)| {
            (a.min(p.chainage_m), b.max(p.chainage_m))
        }))
    }) else {
        return Ok(Vec::new());
    };
    let g = &targets.machine().geometry;
    let d_max = targets.machine().limits.d.1.max(0.0);
    let outline = design.section.outline();
    let extent = (0..=400)
        .map(|k| {
            let p = outline.point_at(outline.length() * k as f64 / 400.0);
            p[0].hypot(p[1])
        })
        .fold(0.0f64, f64::max)
        + 0.01;
    let widest = offsets.iter().fold(0.0f64, |m, o| m.max(o.abs()));
    let reach =
        g.a0.abs() + g.a1.abs() + g.a2 + g.b123 + g.a34 + d_max + g.head_radius + extent + widest;
    let arc = reach * std::f64::consts::FRAC_PI_2;
    let mut lo = (smin - arc).max(0.0);
    let mut hi = (smax + arc).min(design.alignment.length());
    if let Some(f) = targets.face_chainage_m() {
        hi = hi.min(f - (g.a0 + g.a1).max(0.0));
    }
    if let Some((a, b)) = config.chainage_range_m {
        if !(a.is_finite() && b.is_finite() && a <= b) {
            return Err(bad(
                "stations.chainage_range_m",
                a,
                &format!("from <= to, both finite (got {a} … {b})"),
            ));
        }
        lo = lo.max(a);
        hi = hi.min(b);
    }
    let mut out = Vec::new();
    if hi < lo {
        return Ok(out);
    }
    let k0 = (lo / step - 1e-9).ceil() as i64;
    let k1 = (hi / step + 1e-9).floor() as i64;
    for k in k0..=k1 {
        for &o in &offsets {
            out.push((k as f64 * step, o));
        }
    }
    Ok(out)
}

/// Chooses the stations for `targets` (module doc). `from`: the machine's present pose,
/// if known, which sets the tramming direction.
pub fn choose_stations(
    targets: &PlanTargets<'_>,
    config: &StationConfig,
    from: Option<&Transform<Body, Roadway>>,
) -> Result<StationChoice, PlanError> {
    let cands = candidates(targets, config)?;
    let design = targets.design();
    let points = targets.points();
    let n = points.len();
    // reach[c][t]: candidate c reaches target t.
    let reach: Vec<Vec<bool>> = cands
        .iter()
        .map(|&(s, o)| {
            let pose = station_pose(design, s, o);
            (0..n).map(|t| targets.reach(t, &pose).is_ok()).collect()
        })
        .collect();
    let reachable: Vec<bool> = (0..n).map(|t| reach.iter().any(|row| row[t])).collect();
    let g = &targets.machine().geometry;
    let ahead = g.a0 + g.a1 + g.a2 + g.a34;
    let nearest = |s: f64| {
        cands
            .iter()
            .enumerate()
            .min_by(|a, b| {
                ((a.1 .0 - s).abs() + a.1 .1.abs()).total_cmp(&((b.1 .0 - s).abs() + b.1 .1.abs()))
            })
            .map(|(i, _)| i)
    };
    let why = |t: usize, c: usize| {
        let (s, o) = cands[c];
        targets
            .reach(t, &station_pose(design, s, o))
            .err()
            .unwrap_or_default()
    };
    let mut unreached = Vec::new();
    for p in points.iter().filter(|p| !reachable[p.id]) {
        let (reason, from_chainage_m) = match nearest(p.chainage_m - ahead) {
            Some(c) => (why(p.id, c), cands[c].0),
            None => (
                "no candidate station: the range from which the boom could reach it lies outside the roadway (or beyond the face)".into(),
                f64::NAN,
            ),
        };
        unreached.push(UnreachedTarget {
            id: p.id,
            region: p.region,
            chainage_m: p.chainage_m,
            y_m: p.y_m,
            z_m: p.z_m,
            reason,
            from_chainage_m,
        });
    }
    // Greedy cover.
    let mut covered = vec![false; n];
    let mut left = reachable.iter().filter(|&&b| b).count();
    let mut chosen: Vec<usize> = Vec::new();
    while left > 0 {
        let gain = |c: usize| (0..n).filter(|&t| reach[c][t] && !covered[t]).count();
        let (best, g) = (0..cands.len())
            .map(|c| (c, gain(c)))
            .fold((0, 0), |acc, x| if x.1 > acc.1 { x } else { acc });
        if g == 0 {
            break;
        }
        for t in 0..n {
            if reach[best][t] && !covered[t] {
                covered[t] = true;
                left -= 1;
            }
        }
        chosen.push(best);
    }
    // Exact search for a cover with fewer stations, while it stays small.
    let (exact, proven) = fewer(&reach, &reachable, chosen.len());
    if let Some(e) = exact {
        chosen = e;
    }
    // Prune: drop every station the others make redundant, the least useful first.
    let mut order = chosen.clone();
    order.sort_by_key(|&c| (0..n).filter(|&t| reach[c][t]).count());
    for c in order {
        let others: Vec<usize> = chosen.iter().copied().filter(|&o| o != c).collect();
        let still = (0..n).all(|t| !reachable[t] || others.iter().any(|&o| reach[o][t]));
        if still {
            chosen = others;
        }
    }
    // Tramming order: along the roadway, from the end nearer the machine if known.
    chosen.sort_by(|&a, &b| cands[a].0.total_cmp(&cands[b].0).then(a.cmp(&b)));
    if let (Some(f), Some(&first), Some(&last)) = (from, chosen.first(), chosen.last()) {
        let s0 = design
            .alignment
            .locate(Point::<Roadway>::from_array(f.translation()))
            .chainage;
        if (cands[last].0 - s0).abs() < (cands[first].0 - s0).abs() {
            chosen.reverse();
        }
    }
    let mut assigned = vec![false; n];
    let stations = chosen
        .iter()
        .map(|&c| {
            let mine: Vec<usize> = (0..n).filter(|&t| reach[c][t] && !assigned[t]).collect();
            for &t in &mine {
                assigned[t] = true;
            }
            StationSpot {
                chainage_m: cands[c].0,
                left_m: cands[c].1,
                targets: mine,
            }
        })
        .collect::<Vec<_>>();
    let best_single = (0..cands.len())
        .map(|c| (c, reach[c].iter().filter(|&&b| b).count()))
        .fold(None, |acc: Option<(usize, usize)>, x| match acc {
            Some(a) if a.1 >= x.1 => Some(a),
            _ => Some(x),
        });
    let why_more = match best_single {
        Some((c, k)) if stations.len() > 1 => {
            let missed = (0..n).find(|&t| reachable[t] && !reach[c][t]);
            missed.map(|t| {
                format!(
                    "the best single station (chainage {:.2} m) reaches {k} of the {} reachable targets; it misses e.g. the target at chainage {:.2} m (y {:.2}, z {:.2} m): {}",
                    cands[c].0,
                    reachable.iter().filter(|&&b| b).count(),
                    points[t].chainage_m,
                    points[t].y_m,
                    points[t].z_m,
                    why(t, c)
                )
            })
        }
        _ => None,
    };
    Ok(StationChoice {
        stations,
        unreached,
        targets: n,
        candidates: cands.len(),
        candidate_range_m: cands.first().zip(cands.last()).map(|(a, b)| (a.0, b.0)),
        best_single: best_single.map(|(c, k)| (cands[c].0, k)),
        why_more,
        proven_fewest: proven,
    })
}

/// Search nodes the exact search may visit before it gives up (it then keeps what it
/// has, without the proof): about a second of work on a large case.
const SEARCH_BUDGET: usize = 200_000;

/// A cover of every reachable target with fewer than `k` candidates, the fewest the
/// search finds, and whether the result is proven to be the fewest (the search ran to
/// the end). Candidates whose targets another candidate reaches too are left out (one
/// of them is never worse), then a depth-first search branches on the candidates that
/// reach the uncovered target reached by fewest.
fn fewer(reach: &[Vec<bool>], reachable: &[bool], k: usize) -> (Option<Vec<usize>>, bool) {
    let n = reachable.len();
    let sets: Vec<Vec<usize>> = reach
        .iter()
        .map(|row| (0..n).filter(|&t| row[t]).collect())
        .collect();
    let subset = |a: usize, b: usize| sets[a].iter().all(|&t| reach[b][t]);
    let useful: Vec<usize> = (0..sets.len())
        .filter(|&a| {
            !sets[a].is_empty()
                && !(0..sets.len())
                    .any(|b| b != a && subset(a, b) && (sets[b].len() > sets[a].len() || b < a))
        })
        .collect();
    let coverers: Vec<Vec<usize>> = (0..n)
        .map(|t| useful.iter().copied().filter(|&c| reach[c][t]).collect())
        .collect();
    struct Search<'a> {
        sets: &'a [Vec<usize>],
        coverers: &'a [Vec<usize>],
        reachable: &'a [bool],
        count: Vec<u32>,
        stack: Vec<usize>,
        visited: usize,
    }
    impl Search<'_> {
        fn run(&mut self, left: usize) -> Option<bool> {
            self.visited += 1;
            if self.visited > SEARCH_BUDGET {
                return None;
            }
            let t = (0..self.count.len())
                .filter(|&t| self.reachable[t] && self.count[t] == 0)
                .min_by_key(|&t| self.coverers[t].len());
            let Some(t) = t else { return Some(true) };
            if left == 0 {
                return Some(false);
            }
            for i in 0..self.coverers[t].len() {
                let c = self.coverers[t][i];
                for &u in &self.sets[c] {
                    self.count[u] += 1;
                }
                self.stack.push(c);
                let r = self.run(left - 1);
                if r != Some(false) {
                    return r;
                }
                self.stack.pop();
                for &u in &self.sets[c] {
                    self.count[u] -= 1;
                }
            }
            Some(false)
        }
    }
    let mut best = None;
    let mut k = k;
    while k > 1 {
        let mut s = Search {
            sets: &sets,
            coverers: &coverers,
            reachable,
            count: vec![0; n],
            stack: Vec::new(),
            visited: 0,
        };
        match s.run(k - 1) {
            Some(true) => {
                k = s.stack.len();
                best = Some(s.stack);
            }
            Some(false) => return (best, true),
            None => return (best, false),
        }
    }
    (best, true)
}

/// The tramming move to one station.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TramMove {
    /// The station trammed to (index in [`StationsPlan::stations`]).
    pub to_station: usize,
    /// Body origin before and after, roadway frame, m.
    pub from_roadway: [f64; 3],
    /// Body origin after, roadway frame, m.
    pub to_roadway: [f64; 3],
    /// Straight-line distance, m.
    pub distance_m: f64,
    /// Time of the boom's move to its travel state before the tram, s (0: it was in it
    /// already; `None`: the boom's state was not known, so no retract was planned).
    pub retract_time_s: Option<f64>,
    /// Time at the crawler speed, s.
    pub time_s: f64,
    /// When the machine arrives, s from the start of the whole plan.
    pub arrive_s: f64,
    /// The pose it trams from, and the boom's state on the way (its travel state), for
    /// the re-check.
    #[serde(skip)]
    pub(crate) from_pose: Transform<Body, Roadway>,
    #[serde(skip)]
    pub(crate) boom: JointState,
}

/// One station's plan.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StationRun {
    /// Station number, from 0, in tramming order.
    pub station: usize,
    /// Where it is and the targets it cuts.
    pub spot: StationSpot,
    /// Body origin, roadway frame, m.
    pub position_roadway: [f64; 3],
    /// When the machine leaves for this station (or starts, at the first), s from the
    /// start of the whole plan; the plan's own times count from here.
    pub start_s: f64,
    /// The boom's state when the station's plan starts (the travel state after a tram),
    /// if known: the plan's first move is from it.
    pub start: Option<JointState>,
    /// The plan of this station's targets from its pose (its times include the tram to
    /// it). When another station follows, its commands end with the boom's move to the
    /// travel state ([`super::CommandKind::Retract`]), included in its total time.
    pub plan: Plan,
    /// Time of that closing retract, s (`None`: the last station, or no retract).
    pub retract_time_s: Option<f64>,
}

/// The boom's move to its travel state where the machine stands, before its first tram.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Leave {
    /// Body origin, roadway frame, m.
    pub position_roadway: [f64; 3],
    /// Chainage of the body origin, m.
    pub chainage_m: f64,
    /// Lateral offset of the body origin from the centre line, m (positive left).
    pub left_m: f64,
    /// The boom's state before it (the plan's start).
    pub start: JointState,
    /// The move, planned and checked from the present pose.
    pub retract: super::Retract,
    /// The present pose, for the re-check.
    #[serde(skip)]
    pub(crate) pose: Transform<Body, Roadway>,
}

/// The plan over all chosen stations.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StationsPlan {
    /// The choice it follows.
    pub choice: StationChoice,
    /// The boom's move to its travel state at the machine's present pose before the tram
    /// to the first station (when the machine's pose and boom state are given and it
    /// trams); its commands come before every station's, from time 0.
    pub leave: Option<Leave>,
    /// Each station's plan, in tramming order.
    pub stations: Vec<StationRun>,
    /// The tramming moves: to the first station from the machine's present position (if
    /// given and elsewhere), and between stations.
    pub trams: Vec<TramMove>,
    /// Commands over all stations: cuts, retreats and the retracts before the trams
    /// (the leave's are in [`StationsPlan::leave`]).
    pub commands: usize,
    /// Total tramming time, s.
    pub tram_time_s: f64,
    /// Total time of the boom's moves to the travel state before the trams, s.
    pub retract_time_s: f64,
    /// Time of everything: retracts, trams, moves and dwells, s.
    pub total_time_s: f64,
    /// Why the plan stops before its last station, if it does: a retract before a tram
    /// that no safe move makes, or a tram the boom in its travel state would not clear
    /// (the stations after it are not planned and their targets not cut; no move is
    /// planned for a tram not made).
    pub stopped: Option<String>,
    /// One line for the operator: how many stations and why.
    pub summary: String,
}

/// Why the plan stops before station `k` (at `spot`) of `n`: the tram there fails.
fn tram_refused(k: usize, spot: &StationSpot, why: &str, n: usize) -> String {
    format!(
        "the boom in its travel state would not clear the roadway while the machine trams to station {k} (chainage {:.2} m): {why}; the {} stations from it are not planned",
        spot.chainage_m,
        n - k
    )
}

/// Body origins closer than this are one position: no tram between them, m.
const SAME_PLACE_M: f64 = 1e-3;

fn distance(a: &Transform<Body, Roadway>, b: &Transform<Body, Roadway>) -> f64 {
    let (x, y) = (a.translation(), b.translation());
    (0..3).map(|i| (x[i] - y[i]).powi(2)).sum::<f64>().sqrt()
}

/// Plans every station of `choice` in order (module doc). `from`: the machine's present
/// pose, if known: the tram from it to the first station is timed too, and, with the
/// boom's state known (the targets' [`super::PlanConfig::start`]), the boom's move to
/// its travel state before it ([`StationsPlan::leave`]). Before every tram between
/// stations the boom moves to its travel state (`retract.rs`), checked and timed; if no
/// safe move exists the plan stops at that station ([`StationsPlan::stopped`]).
/// Tramming needs the machine's crawler speed.
pub fn plan_stations(
    targets: &PlanTargets<'_>,
    choice: &StationChoice,
    from: Option<&Transform<Body, Roadway>>,
) -> Result<StationsPlan, PlanError> {
    let design = targets.design();
    let travel = targets.travel_state();
    let mut runs = Vec::with_capacity(choice.stations.len());
    let mut trams = Vec::new();
    let mut time = 0.0;
    let mut prev_pose = from.copied();
    let mut boom: Option<JointState> = targets.start;
    let mut leave = None;
    let mut stopped = None;
    // The retract before the next tram: its time (None: the boom's state unknown).
    let mut retract_s: Option<f64> = None;
    for (k, spot) in choice.stations.iter().enumerate() {
        let pose = station_pose(design, spot.chainage_m, spot.left_m);
        let tram_from = prev_pose.filter(|a| distance(a, &pose) > SAME_PLACE_M);
        if k == 0 {
            if let (Some(a), Some(q)) = (tram_from, boom) {
                match targets.retract(&a, q, 0, 0.0, 0) {
                    Ok(r) => {
                        // The boom in its travel state must clear the roadway all the
                        // way to the first station; if not, no move is made for the tram.
                        if let Err(why) = targets.tram_ok(&a, (spot.chainage_m, spot.left_m)) {
                            stopped = Some(tram_refused(k, spot, &why, choice.stations.len()));
                            break;
                        }
                        retract_s = Some(r.time_s);
                        time += r.time_s;
                        boom = Some(travel);
                        let here = design
                            .alignment
                            .locate(Point::<Roadway>::from_array(a.translation()));
                        leave = Some(Leave {
                            position_roadway: a.translation(),
                            chainage_m: here.chainage,
                            left_m: here.y,
                            start: q,
                            retract: r,
                            pose: a,
                        });
                    }
                    Err(why) => {
                        stopped = Some(format!(
                            "the boom cannot go to its travel state where the machine stands, so it cannot tram to the first station: {why}"
                        ));
                        break;
                    }
                }
            }
        }
        let mut only = vec![false; targets.len()];
        for &t in &spot.targets {
            only[t] = true;
        }
        let mut p = plan_targets_from(targets, &pose, Some(&only), boom, tram_from)?;
        if let (Some(a), Some(t)) = (tram_from, p.tram_time_s) {
            trams.push(TramMove {
                to_station: k,
                from_roadway: a.translation(),
                to_roadway: pose.translation(),
                distance_m: distance(&a, &pose),
                retract_time_s: retract_s,
                time_s: t,
                arrive_s: time + t,
                from_pose: a,
                boom: travel,
            });
        }
        let start = boom;
        if let Some(c) = p.commands.last() {
            boom = Some(JointState::new(c.theta1_rad, c.theta2_rad, c.d_m));
        }
        // Before the tram to the next station: the tram itself checked, then the boom to
        // its travel state.
        let mut closing = None;
        retract_s = None;
        if let Some(next) = choice.stations.get(k + 1) {
            if distance(&pose, &station_pose(design, next.chainage_m, next.left_m)) > SAME_PLACE_M {
                if let Err(why) = targets.tram_ok(&pose, (next.chainage_m, next.left_m)) {
                    stopped = Some(tram_refused(k + 1, next, &why, choice.stations.len()));
                }
            }
        }
        if let (true, None, Some(q)) = (k + 1 < choice.stations.len(), &stopped, boom) {
            let region = p.commands.last().map_or(0, |c| c.region);
            match targets.retract(&pose, q, p.commands.len(), p.total_time_s, region) {
                Ok(r) => {
                    closing = Some(r.time_s);
                    retract_s = Some(r.time_s);
                    p.total_time_s += r.time_s;
                    p.checks.merge(&r.checks);
                    p.commands.extend(r.commands);
                    boom = Some(travel);
                }
                Err(why) => {
                    stopped = Some(format!(
                        "the boom cannot go to its travel state at station {k} (chainage {:.2} m), so the machine cannot tram to station {}: {why}; the {} stations after it are not planned",
                        spot.chainage_m,
                        k + 1,
                        choice.stations.len() - k - 1
                    ));
                }
            }
        }
        let total = p.total_time_s;
        runs.push(StationRun {
            station: k,
            spot: spot.clone(),
            position_roadway: pose.translation(),
            start_s: time,
            start,
            plan: p,
            retract_time_s: closing,
        });
        time += total;
        prev_pose = Some(pose);
        if stopped.is_some() {
            break;
        }
    }
    let commands = runs.iter().map(|r| r.plan.commands.len()).sum::<usize>();
    let tram_time_s = trams.iter().map(|t| t.time_s).sum();
    let retract_time_s = leave.as_ref().map_or(0.0, |l| l.retract.time_s)
        + runs.iter().filter_map(|r| r.retract_time_s).sum::<f64>();
    let mut summary = summary_line(choice, commands, tram_time_s);
    if let Some(why) = &stopped {
        summary += &format!("; stopped: {why}");
    }
    Ok(StationsPlan {
        choice: choice.clone(),
        leave,
        stations: runs,
        trams,
        commands,
        tram_time_s,
        retract_time_s,
        total_time_s: time,
        stopped,
        summary,
    })
}

fn summary_line(choice: &StationChoice, commands: usize, tram_s: f64) -> String {
    let n = choice.stations.len();
    let head = format!(
        "{n} station{}, {commands} commands, tram time {tram_s:.1} s",
        if n == 1 { "" } else { "s" }
    );
    let why = match n {
        0 if choice.targets == 0 => "no targets: nothing to cut".to_string(),
        0 => "no station reaches any target".to_string(),
        1 => "one station, like the paper".to_string(),
        _ => format!(
            "needs {n} stations because {}",
            choice
                .why_more
                .clone()
                .unwrap_or_else(|| "no single candidate reaches every target".into())
        ),
    };
    let mut s = format!("{head}: {why}");
    if n > 1 {
        s += if choice.proven_fewest {
            " (no fewer stations reach every target: proven by exhaustive search)"
        } else {
            " (greedy choice: the search for fewer ran out of budget)"
        };
    }
    if !choice.unreached.is_empty() {
        s += &format!(
            "; {} of {} targets no station reaches (e.g. chainage {:.2} m: {})",
            choice.unreached.len(),
            choice.targets,
            choice.unreached[0].chainage_m,
            choice.unreached[0].reason
        );
    }
    s
}

/// The independent safety re-check ([`super::check_command_safety_from`]) of the
/// boom's move to its travel state where the machine stands (reported as station 0 at
/// the machine's chainage) and of every station's commands from its own pose, each from
/// the boom's state at its start, summed; the first station that fails, with its number
/// and chainage. Every command that plans stations (`plan --stations auto`, the live
/// mode, the twin's loop) releases commands only after this.
pub fn check_stations_safety(
    sp: &StationsPlan,
    design: &Design,
    machine: &super::MachineModel,
    face_chainage_m: Option<f64>,
    uncertainty: &super::PoseUncertainty,
) -> Result<super::SafetyChecks, (usize, f64, super::SafetyViolation)> {
    let mut total = super::SafetyChecks::default();
    if let Some(l) = &sp.leave {
        let c = super::check_command_safety_from(
            design,
            machine,
            &l.pose,
            Some(l.start),
            &l.retract.commands,
            face_chainage_m,
            uncertainty,
        )
        .map_err(|e| (0, l.chainage_m, e))?;
        total.merge(&c);
    }
    for t in &sp.trams {
        // The tram from where the machine stands is the boom's travel state's only after
        // the leave put it there; without the boom's state it is not known (the planner
        // checks it only then, too).
        if t.to_station == 0 && sp.leave.is_none() {
            continue;
        }
        let to = &sp.stations[t.to_station].spot;
        let leg = super::TramLeg {
            from: &t.from_pose,
            to_station: t.to_station,
            to_chainage_m: to.chainage_m,
            to_left_m: to.left_m,
            boom: t.boom,
        };
        let c = super::check_tram_safety(design, machine, &leg, face_chainage_m, uncertainty)
            .map_err(|e| (t.to_station, to.chainage_m, e))?;
        total.merge(&c);
    }
    for run in &sp.stations {
        let pose = station_pose(design, run.spot.chainage_m, run.spot.left_m);
        let c = super::check_command_safety_from(
            design,
            machine,
            &pose,
            run.start,
            &run.plan.commands,
            face_chainage_m,
            uncertainty,
        )
        .map_err(|e| (run.station, run.spot.chainage_m, e))?;
        total.merge(&c);
    }
    Ok(total)
}
