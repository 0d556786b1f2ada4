//! Cutting removes exactly the rock inside the ball, and never adds any.

mod common;

use common::{perfect, rectangle};
use cutmap_core::frames::Point;

#[test]
fn cut_ball_removes_exactly_the_rock_in_the_ball() {
    let mut ab = perfect(rectangle(), 12.0);
    let before = ab.clone();
    // Ball centre 0.2 m inside the left wall (y = 2.1) at s = 5, z = 1.5, radius 0.35.
    let (c, r) = ([5.0, 1.9, 1.5], 0.35);
    let stats = ab.cut_ball(Point::from_array(c), r).unwrap();
    assert!(stats.nodes_changed > 100);
    let (ns, nu) = ab.grid_shape();
    let mut changed = 0;
    for i in 0..ns {
        for j in 0..nu {
            let old = before.node_delta(i, j);
            let new = ab.node_delta(i, j);
            assert!(new >= old, "rock added at ({i}, {j})");
            let (s, u) = ab.node_su(i, j);
            // Left wall: u ∈ [2.1, 5.3] is the wall point (s, 2.1, u − 2.1), normal +y.
            let on_wall = (2.1..=5.3).contains(&u);
            let z = u - 2.1;
            let q = r * r - (s - c[0]).powi(2) - (z - c[2]).powi(2);
            let inside = on_wall && q > (2.1 - c[1]).powi(2);
            if inside {
                let want = c[1] + q.sqrt() - 2.1;
                assert!((new - want).abs() < 1e-6, "({s}, {u}): {new} vs {want}");
                changed += 1;
            } else if !(on_wall && (q - (2.1 - c[1]).powi(2)).abs() < 1e-9) {
                assert_eq!(new, old, "({s}, {u}) outside the ball changed");
            }
        }
    }
    assert_eq!(changed, stats.nodes_changed);
    // Points inside the ball are now open; the ray into it reaches its far side.
    assert!(ab.is_free(Point::new(5.0, 2.2, 1.5)));
    assert!(!before.is_free(Point::new(5.0, 2.2, 1.5)));
    let hit = ab
        .cast_ray(Point::new(5.0, 0.0, 1.5), [0.0, 1.0, 0.0], 80.0)
        .unwrap();
    assert!((hit.range_m - (c[1] + r)).abs() < 2e-3, "{}", hit.range_m);
    // A ball in open space cuts nothing.
    let s2 = ab.cut_ball(Point::new(5.0, 0.0, 1.5), 0.5).unwrap();
    assert_eq!(s2.nodes_changed, 0);
}

#[test]
fn cut_sweep_volume_matches_the_swept_ball() {
    let mut ab = perfect(rectangle(), 12.0);
    // Along the left wall, 0.2 m inside it, from s = 4 to 6: a cylinder's segment plus
    // two half-caps beyond the wall.
    let (r, d, len) = (0.35f64, 0.2f64, 2.0f64);
    let stats = ab
        .cut_sweep(
            Point::new(4.0, 2.1 - d, 1.5),
            Point::new(6.0, 2.1 - d, 1.5),
            r,
        )
        .unwrap();
    let segment = r * r * (d / r).acos() - d * (r * r - d * d).sqrt();
    let h = r - d;
    let cap = std::f64::consts::PI * h * h * (3.0 * r - h) / 3.0;
    let want = segment * len + cap;
    assert!(
        (stats.volume_m3 - want).abs() < 0.03 * want,
        "{} vs {want}",
        stats.volume_m3
    );
    // Cutting the same again removes nothing more.
    let again = ab
        .cut_sweep(
            Point::new(4.0, 2.1 - d, 1.5),
            Point::new(6.0, 2.1 - d, 1.5),
            r,
        )
        .unwrap();
    assert_eq!(again.nodes_changed, 0);
    assert!(again.volume_m3 < 1e-9);
}
