//! The edge of a region estimate within a map's slice: the contour
//! `H_d = ℓ` around the slice's connected component of `{H_d ≤ ℓ}` that
//! holds `x*` (other wells at the same level are not part of the region),
//! by marching squares, chained into polylines.

use std::collections::HashMap;

/// Polylines (in plot coordinates) around the component of
/// `{values ≤ level}` that holds the grid point nearest `seed`. `values` is
/// row-major, `res × res`, row 0 at `y_range.0`.
pub fn component_contour(
    values: &[f64],
    res: usize,
    x_range: (f64, f64),
    y_range: (f64, f64),
    seed: [f64; 2],
    level: f64,
) -> Vec<Vec<[f64; 2]>> {
    if res < 2 || values.len() != res * res {
        return vec![];
    }
    let inside = component(values, res, x_range, y_range, seed, level);
    // Signed field: negative in the component, positive elsewhere (and in
    // a ring of virtual cells around the grid, so every curve closes).
    let eps = 1e-9 * (level.abs() + 1.0);
    let padded = res + 2;
    let field = |row: usize, col: usize| -> f64 {
        if row == 0 || col == 0 || row == padded - 1 || col == padded - 1 {
            return eps;
        }
        let k = (row - 1) * res + (col - 1);
        let v = values[k] - level;
        if inside[k] {
            v.min(-eps)
        } else if v.is_finite() {
            v.max(eps)
        } else {
            eps
        }
    };
    let dx = (x_range.1 - x_range.0) / (res - 1) as f64;
    let dy = (y_range.1 - y_range.0) / (res - 1) as f64;
    let at = |row: f64, col: f64| {
        [
            (x_range.0 + (col - 1.0) * dx).clamp(x_range.0, x_range.1),
            (y_range.0 + (row - 1.0) * dy).clamp(y_range.0, y_range.1),
        ]
    };
    // A crossing on the grid edge from (r0, c0) to its right or upper
    // neighbour; its id is shared by the two squares either side.
    let crossing = |r0: usize, c0: usize, up: bool| -> (usize, [f64; 2]) {
        let (r1, c1) = if up { (r0 + 1, c0) } else { (r0, c0 + 1) };
        let (f0, f1) = (field(r0, c0), field(r1, c1));
        let t = (f0 / (f0 - f1)).clamp(0.0, 1.0);
        let id = 2 * (r0 * padded + c0) + usize::from(up);
        let point = if up {
            at(r0 as f64 + t, c0 as f64)
        } else {
            at(r0 as f64, c0 as f64 + t)
        };
        (id, point)
    };
    let mut segments: Vec<[(usize, [f64; 2]); 2]> = vec![];
    for r in 0..padded - 1 {
        for c in 0..padded - 1 {
            let corners = [
                field(r, c),
                field(r, c + 1),
                field(r + 1, c + 1),
                field(r + 1, c),
            ];
            let neg = corners.map(|f| f < 0.0);
            if neg.iter().all(|n| *n) || neg.iter().all(|n| !*n) {
                continue;
            }
            // Edges in order: bottom, right, top, left.
            let mut crossings = vec![];
            if neg[0] != neg[1] {
                crossings.push(crossing(r, c, false));
            }
            if neg[1] != neg[2] {
                crossings.push(crossing(r, c + 1, true));
            }
            if neg[3] != neg[2] {
                crossings.push(crossing(r + 1, c, false));
            }
            if neg[0] != neg[3] {
                crossings.push(crossing(r, c, true));
            }
            match crossings.len() {
                2 => segments.push([crossings[0], crossings[1]]),
                4 => {
                    // A saddle: the centre's sign decides which pairs join.
                    let centre = corners.iter().sum::<f64>() / 4.0;
                    if (centre < 0.0) == neg[0] {
                        segments.push([crossings[0], crossings[1]]);
                        segments.push([crossings[2], crossings[3]]);
                    } else {
                        segments.push([crossings[0], crossings[3]]);
                        segments.push([crossings[1], crossings[2]]);
                    }
                }
                _ => {}
            }
        }
    }
    chain(&segments)
}

/// Grid points of the component of `{values ≤ level}` around `seed`
/// (4-neighbour flood; the seed's own point always counts).
fn component(
    values: &[f64],
    res: usize,
    x_range: (f64, f64),
    y_range: (f64, f64),
    seed: [f64; 2],
    level: f64,
) -> Vec<bool> {
    let index = |v: f64, (lo, hi): (f64, f64)| {
        let t = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
        if t.is_finite() {
            (t * (res - 1) as f64).round() as usize
        } else {
            0
        }
    };
    let start = index(seed[1], y_range) * res + index(seed[0], x_range);
    let mut inside = vec![false; res * res];
    let mut stack = vec![start];
    inside[start] = true;
    while let Some(k) = stack.pop() {
        let (row, col) = (k / res, k % res);
        let neighbours = [
            (row > 0).then(|| k - res),
            (row + 1 < res).then(|| k + res),
            (col > 0).then(|| k - 1),
            (col + 1 < res).then(|| k + 1),
        ];
        for next in neighbours.into_iter().flatten() {
            if !inside[next] && values[next] <= level {
                inside[next] = true;
                stack.push(next);
            }
        }
    }
    inside
}

/// Joins segments that share a crossing into polylines.
fn chain(segments: &[[(usize, [f64; 2]); 2]]) -> Vec<Vec<[f64; 2]>> {
    let mut at_crossing: HashMap<usize, Vec<usize>> = HashMap::new();
    for (s, [a, b]) in segments.iter().enumerate() {
        at_crossing.entry(a.0).or_default().push(s);
        at_crossing.entry(b.0).or_default().push(s);
    }
    let mut used = vec![false; segments.len()];
    let mut paths = vec![];
    for first in 0..segments.len() {
        if used[first] {
            continue;
        }
        used[first] = true;
        let [a, b] = segments[first];
        let mut path = vec![a.1, b.1];
        let mut end = b.0;
        while let Some(&next) = at_crossing
            .get(&end)
            .and_then(|list| list.iter().find(|s| !used[**s]))
        {
            used[next] = true;
            let [c, d] = segments[next];
            let (point, id) = if c.0 == end { (d.1, d.0) } else { (c.1, c.0) };
            path.push(point);
            end = id;
        }
        paths.push(path);
    }
    paths
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bowl `x² + y²` with a second, deeper well near a corner: the
    /// contour at level 0.25 is one closed curve of radius 0.5 around the
    /// origin, and the other well is left out.
    #[test]
    fn the_contour_circles_the_component_around_the_seed_only() {
        let res = 41;
        let range = (-2.0, 2.0);
        let coordinate = |i: usize| -2.0 + 4.0 * i as f64 / (res - 1) as f64;
        let values: Vec<f64> = (0..res * res)
            .map(|k| {
                let (x, y) = (coordinate(k % res), coordinate(k / res));
                let well = ((x - 1.6).powi(2) + (y - 1.6).powi(2)) * 4.0 - 1.0;
                (x * x + y * y).min(well)
            })
            .collect();
        let paths = component_contour(&values, res, range, range, [0.0, 0.0], 0.25);
        assert_eq!(paths.len(), 1, "{paths:?}");
        let path = &paths[0];
        assert!(path.len() > 8);
        assert_eq!(path.first(), path.last(), "closed");
        for [x, y] in path {
            let r = (x * x + y * y).sqrt();
            assert!((r - 0.5).abs() < 0.05, "{x}, {y}: r = {r}");
        }
    }

    #[test]
    fn a_component_reaching_the_edge_is_closed_along_it() {
        let res = 11;
        let values = vec![0.0; res * res];
        let paths = component_contour(&values, res, (0.0, 1.0), (0.0, 1.0), [0.5, 0.5], 1.0);
        assert_eq!(paths.len(), 1);
        for [x, y] in &paths[0] {
            assert!((0.0..=1.0).contains(x) && (0.0..=1.0).contains(y));
            let on_edge = [*x, *y].iter().any(|v| *v <= 1e-9 || *v >= 1.0 - 1e-9);
            assert!(on_edge, "{x}, {y}");
        }
    }
}
