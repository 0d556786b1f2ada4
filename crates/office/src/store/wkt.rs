//! A section's centreline and a chunk's cells as WKT, the text both stores keep them in:
//! PostgreSQL reads it into PostGIS geometry (`ST_GeomFromText`: `LineStringZ`,
//! `MultiPointZ`), the SQLite file keeps the text. Written in PostGIS's own `ST_AsText` form (`LINESTRING Z (x y z,x y z)`, numbers
//! in their shortest exact form) so the two stores give the same text back.
//!
//! By hand rather than the `wkt` crate: two geometry types, written and read here, in 3D,
//! and the distance the SQLite store's `sections_near` needs.

use cutmap_core::design::off_chord;

/// `x y z`, each number in its shortest exact form.
fn coords(p: &[f64; 3]) -> String {
    format!("{} {} {}", p[0], p[1], p[2])
}

/// A point's `x y z` (in parentheses or not).
fn point_of(text: &str) -> Option<[f64; 3]> {
    let v: Vec<f64> = text
        .trim()
        .trim_start_matches('(')
        .trim_end_matches(')')
        .split_whitespace()
        .map(str::parse)
        .collect::<Result<_, _>>()
        .ok()?;
    (v.len() == 3 && v.iter().all(|x| x.is_finite())).then(|| [v[0], v[1], v[2]])
}

/// What follows `<TYPE> Z` in `text`, trimmed.
fn after_type<'a>(text: &'a str, geometry: &str) -> Option<&'a str> {
    Some(
        text.trim()
            .strip_prefix(geometry)?
            .trim_start()
            .strip_prefix('Z')?
            .trim(),
    )
}

/// The points of `(p,p,…)`.
fn points_of(list: &str) -> Option<Vec<[f64; 3]>> {
    list.strip_prefix('(')?
        .strip_suffix(')')?
        .split(',')
        .map(point_of)
        .collect()
}

/// `LINESTRING Z (…)` of the points.
pub fn linestring_z(points: &[[f64; 3]]) -> String {
    let body: Vec<String> = points.iter().map(coords).collect();
    format!("LINESTRING Z ({})", body.join(","))
}

/// The points of a `LINESTRING Z (…)`; `None` for anything else.
pub fn parse_linestring_z(text: &str) -> Option<Vec<[f64; 3]>> {
    points_of(after_type(text, "LINESTRING")?)
}

/// `MULTIPOINT Z ((…),(…))` of the points (`MULTIPOINT Z EMPTY` of none).
pub fn multipoint_z(points: &[[f64; 3]]) -> String {
    if points.is_empty() {
        return "MULTIPOINT Z EMPTY".into();
    }
    let body: Vec<String> = points.iter().map(|p| format!("({})", coords(p))).collect();
    format!("MULTIPOINT Z ({})", body.join(","))
}

/// The points of a `MULTIPOINT Z` (each point in parentheses or not); `None` for
/// anything else.
pub fn parse_multipoint_z(text: &str) -> Option<Vec<[f64; 3]>> {
    match after_type(text, "MULTIPOINT")? {
        "EMPTY" => Some(Vec::new()),
        list => points_of(list),
    }
}

/// The 3D distance from `p` to the polyline `line` (PostGIS's `ST_3DDistance`).
pub fn distance_3d(p: [f64; 3], line: &[[f64; 3]]) -> f64 {
    match line {
        [] => f64::INFINITY,
        [a] => off_chord(p, *a, *a),
        _ => line
            .windows(2)
            .map(|w| off_chord(p, w[0], w[1]))
            .fold(f64::INFINITY, f64::min),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_and_read_back() {
        let line = [[5000.0, 2000.125, -310.5], [5001.0, -0.001, 1e-3]];
        let t = linestring_z(&line);
        assert_eq!(t, "LINESTRING Z (5000 2000.125 -310.5,5001 -0.001 0.001)");
        assert_eq!(parse_linestring_z(&t).unwrap(), line);
        assert_eq!(
            parse_linestring_z("LINESTRING Z (1 2 3, 4 5 6)").unwrap(),
            vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
        );
        for bad in [
            "POINT Z (1 2 3)",
            "LINESTRING Z (1 2,3 4)",
            "LINESTRING Z (1 2 x)",
            "",
        ] {
            assert!(parse_linestring_z(bad).is_none(), "{bad}");
        }
    }

    #[test]
    fn points_written_and_read_back() {
        let pts = [[1.0, 2.5, -3.0], [4.0, 5.0, 6.125]];
        let t = multipoint_z(&pts);
        assert_eq!(t, "MULTIPOINT Z ((1 2.5 -3),(4 5 6.125))");
        assert_eq!(parse_multipoint_z(&t).unwrap(), pts);
        assert_eq!(
            parse_multipoint_z("MULTIPOINT Z (1 2.5 -3, 4 5 6.125)").unwrap(),
            pts
        );
        assert!(parse_multipoint_z(&multipoint_z(&[])).unwrap().is_empty());
        assert!(parse_multipoint_z("MULTIPOINT Z ((1 2))").is_none());
        assert!(parse_multipoint_z("LINESTRING Z (1 2 3,4 5 6)").is_none());
    }

    #[test]
    fn distance_to_a_polyline() {
        let line = [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0]];
        assert_eq!(distance_3d([5.0, 3.0, 4.0], &line), 5.0);
        assert_eq!(distance_3d([-3.0, 0.0, 4.0], &line), 5.0);
        assert_eq!(distance_3d([13.0, 14.0, 0.0], &line), 5.0);
    }
}
