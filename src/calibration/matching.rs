//! Which detected block is which layout block, without hints (pure Rust).
//!
//! A camera above the floor maps it by a homography that keeps the order of points
//! around their convex hull (perspective keeps convexity for points in front of the
//! camera) and turns it the other way round (the floor's Y is up, the image's v down;
//! a camera cannot mirror the floor). So every ordered choice of 4 outline points of the
//! detections is tried against every ordered choice of 4 outline points of the layout,
//! at every cyclic start; each gives a homography from the centres, which maps every
//! layout block into the image, where it claims the nearest detection within a block's
//! size. The assignment with the most blocks and then the smallest error wins. If a
//! different assignment does as well (a layout that looks the same after a rotation),
//! the layout is ambiguous. `pixel` hints in `floor.toml` are honoured: a candidate
//! must put every hinted block on its hint, and must still be the only good one.

use nalgebra::Point2;

use super::homography::{apply, dlt};

/// Largest number of 4-point choices per outline tried exhaustively (an outline of up to
/// 14 blocks); larger outlines try runs of 4 neighbours.
const MAX_SUBSEQUENCES: usize = 1001;

/// A correspondence between detections and layout blocks.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// `(detection index, layout index)` pairs.
    pub pairs: Vec<(usize, usize)>,
    /// RMS distance of the matched centres (px).
    pub rms_px: f64,
}

/// Why no assignment could be made.
#[derive(Debug, Clone, PartialEq)]
pub enum MatchError {
    /// Fewer than 4 detections or layout blocks.
    TooFew,
    /// Two different assignments fit equally well.
    Ambiguous,
    /// No candidate matched at least 4 blocks.
    NoFit,
}

/// Counter-clockwise convex hull (Andrew's monotone chain), as indices.
pub fn convex_hull(points: &[Point2<f64>]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..points.len()).collect();
    idx.sort_by(|&a, &b| {
        points[a]
            .x
            .total_cmp(&points[b].x)
            .then(points[a].y.total_cmp(&points[b].y))
    });
    let cross = |o: usize, a: usize, b: usize| {
        let (o, a, b) = (points[o], points[a], points[b]);
        (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
    };
    let mut hull: Vec<usize> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let order: Vec<usize> = if pass == 0 {
            idx.clone()
        } else {
            idx.iter().rev().copied().collect()
        };
        for &i in &order {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], i) <= 0.0
            {
                hull.pop();
            }
            hull.push(i);
        }
        hull.pop();
    }
    hull
}

/// Matches `detected` centres (px) to `layout` centres (floor units); `hints` are
/// `(layout index, pixel)`; `block_px` is a block's typical size in the image.
pub fn assign(
    detected: &[Point2<f64>],
    layout: &[Point2<f64>],
    hints: &[(usize, Point2<f64>)],
    block_px: f64,
) -> Result<Assignment, MatchError> {
    if detected.len() < 4 || layout.len() < 4 {
        return Err(MatchError::TooFew);
    }
    let hd = convex_hull(detected);
    let hl = convex_hull(layout);
    if hd.len() < 4 || hl.len() < 4 {
        return Err(MatchError::NoFit);
    }
    let reach = block_px.max(4.0);
    let mut best: Vec<Assignment> = Vec::new();
    // Candidate point sequences in hull order: every ordered choice of 4 hull points
    // while that stays small (a block on a straight stretch of the outline, or one
    // out of view, then does not break the order), else runs of 4 neighbours.
    let sequences = |hull: &[usize]| -> Vec<Vec<usize>> {
        let n = hull.len();
        if n < 4 {
            return Vec::new();
        }
        let choose4 = n * (n - 1) * (n - 2) * (n - 3) / 24;
        if choose4 <= MAX_SUBSEQUENCES {
            let mut out = Vec::with_capacity(choose4);
            for a in 0..n {
                for b in a + 1..n {
                    for c in b + 1..n {
                        for d in c + 1..n {
                            out.push(vec![hull[a], hull[b], hull[c], hull[d]]);
                        }
                    }
                }
            }
            out
        } else {
            (0..n)
                .map(|s| (0..4).map(|k| hull[(s + k) % n]).collect())
                .collect()
        }
    };
    let (sd, sl) = (sequences(&hd), sequences(&hl));
    for rd in &sd {
        for rl in &sl {
            // A camera above the floor turns the layout's counter-clockwise order
            // (Y up) into a clockwise one in pixels (v down): the detected sequence
            // runs the other way round; every cyclic start is tried.
            for start in 0..4 {
                let src: Vec<Point2<f64>> = (0..4).map(|k| layout[rl[(start + k) % 4]]).collect();
                let dst: Vec<Point2<f64>> = (0..4).rev().map(|k| detected[rd[k]]).collect();
                let Some(h) = dlt(&src, &dst) else { continue };
                let Some(candidate) = claim(&h, detected, layout, reach) else {
                    continue;
                };
                if !hints
                    .iter()
                    .all(|(l, px)| (apply(&h, &layout[*l]) - px).norm() < reach)
                {
                    continue;
                }
                best.push(candidate);
            }
        }
    }
    best.sort_by(|a, b| {
        b.pairs
            .len()
            .cmp(&a.pairs.len())
            .then(a.rms_px.total_cmp(&b.rms_px))
    });
    let Some(first) = best.first().cloned() else {
        return Err(MatchError::NoFit);
    };
    if first.pairs.len() < 4 {
        return Err(MatchError::NoFit);
    }
    // Refit on everything the winner matched, so its error is that of all blocks.
    let mut sorted = first.pairs.clone();
    sorted.sort();
    let rival = best.iter().find(|c| {
        let mut p = c.pairs.clone();
        p.sort();
        p != sorted
            && c.pairs.len() == first.pairs.len()
            && c.rms_px < (first.rms_px * 3.0).max(0.25 * reach)
    });
    if rival.is_some() {
        return Err(MatchError::Ambiguous);
    }
    Ok(first)
}

/// Every layout block claims the nearest detection within `reach` of where `h` puts it.
fn claim(
    h: &nalgebra::Matrix3<f64>,
    detected: &[Point2<f64>],
    layout: &[Point2<f64>],
    reach: f64,
) -> Option<Assignment> {
    let mut pairs = Vec::new();
    let mut used = vec![false; detected.len()];
    let mut sq = 0.0;
    for (l, p) in layout.iter().enumerate() {
        let q = apply(h, p);
        if !q.x.is_finite() {
            return None;
        }
        let nearest = detected
            .iter()
            .enumerate()
            .filter(|(d, _)| !used[*d])
            .map(|(d, x)| (d, (x - q).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((d, dist)) = nearest {
            if dist < reach {
                used[d] = true;
                pairs.push((d, l));
                sq += dist * dist;
            }
        }
    }
    if pairs.len() < 4 {
        return None;
    }
    // Refit on all claimed pairs and measure the error there.
    let src: Vec<_> = pairs.iter().map(|&(_, l)| layout[l]).collect();
    let dst: Vec<_> = pairs.iter().map(|&(d, _)| detected[d]).collect();
    let rms_px = match dlt(&src, &dst) {
        Some(h2) => (src
            .iter()
            .zip(&dst)
            .map(|(s, d)| (apply(&h2, s) - d).norm_squared())
            .sum::<f64>()
            / pairs.len() as f64)
            .sqrt(),
        None => (sq / pairs.len() as f64).sqrt(),
    };
    Some(Assignment { pairs, rms_px })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    fn layout() -> Vec<Point2<f64>> {
        [
            (0.0, 0.0),
            (100.0, 10.0),
            (180.0, 90.0),
            (40.0, 120.0),
            (90.0, 60.0),
            (150.0, 20.0),
            (20.0, 70.0),
        ]
        .iter()
        .map(|&(x, y)| Point2::new(x, y))
        .collect()
    }

    fn view() -> Matrix3<f64> {
        // A perspective view, turned by 2 rad, v pointing down.
        Matrix3::new(1.9, -2.6, 400.0, -2.2, -1.7, 500.0, 0.0008, 0.0011, 1.0)
    }

    #[test]
    fn finds_the_assignment_under_rotation_and_perspective() {
        let l = layout();
        // Detections in a shuffled order, one block missing.
        let order = [4, 2, 6, 0, 5, 3];
        let detected: Vec<_> = order.iter().map(|&i| apply(&view(), &l[i])).collect();
        let a = assign(&detected, &l, &[], 20.0).expect("a fit");
        assert_eq!(a.pairs.len(), 6);
        for (d, li) in a.pairs {
            assert_eq!(order[d], li);
        }
    }

    #[test]
    fn a_grid_with_blocks_on_its_edges_matches() {
        // 3 × 3 grid minus the centre, slightly irregular so that it has no symmetry;
        // the edge midpoints lie (almost) on the outline.
        let l: Vec<_> = [
            (0.0, 0.0),
            (50.0, 0.0),
            (100.0, 0.0),
            (100.0, 50.0),
            (100.0, 100.0),
            (50.0, 100.0),
            (0.0, 100.0),
            (0.0, 60.0),
        ]
        .iter()
        .map(|&(x, y)| Point2::new(x, y))
        .collect();
        let detected: Vec<_> = l
            .iter()
            .enumerate()
            .map(|(i, p)| {
                apply(&view(), p)
                    + nalgebra::Vector2::new(0.2 * (i as f64).sin(), 0.2 * (i as f64).cos())
            })
            .collect();
        let a = assign(&detected, &l, &[], 20.0).expect("a fit");
        assert_eq!(a.pairs.len(), 8);
        assert!(a.pairs.iter().all(|&(d, l)| d == l));
    }

    #[test]
    fn a_symmetric_layout_is_ambiguous_until_hinted() {
        let l: Vec<_> = [(0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0)]
            .iter()
            .map(|&(x, y)| Point2::new(x, y))
            .collect();
        let detected: Vec<_> = l.iter().map(|p| apply(&view(), p)).collect();
        assert_eq!(assign(&detected, &l, &[], 20.0), Err(MatchError::Ambiguous));
        let hinted = assign(&detected, &l, &[(0, detected[0])], 20.0).expect("the hint decides");
        assert!(hinted.pairs.iter().all(|&(d, l)| d == l));
    }
}
