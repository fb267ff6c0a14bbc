//! Motion: gaps bridged, velocities smoothed, the gait frequency, and the travelling
//! velocity over whole gait cycles.
//!
//! - **Smoothed velocity** ([`savitzky_golay_velocity`]): the derivative of a
//!   quadratic fitted by least squares to a centred window of frames (Savitzky–Golay,
//!   order 2); at the clip's ends the window is shifted inside the clip.
//! - **Gait frequency** ([`estimate_frequency_on_floor`]): the shape of a gait
//!   repeats once per cycle, so the mean squared difference of the body's shape on
//!   the floor between frames `k` apart, `D(k)`, dips at the period: the first lag at
//!   which `D` has a local minimum below [`PERIOD_DIP`] of its highest value at
//!   shorter lags is the period, refined by a parabola through its neighbours and by
//!   the dips at its multiples. A tracked body's bands are noisy and a misplaced tail
//!   adds its own error, so `D` does not fall to zero at the period; a body whose
//!   shape does not repeat has no such dip (its `D` grows with the lag, or is flat).
//!   The fitted joints are no signal for it: two shapes a view cannot tell apart
//!   swap in them.
//! - **Travelling velocity** ([`cycle_velocity`]): the centroid's displacement over
//!   each whole gait cycle from the first frame, divided by the period; the mean over
//!   cycles and its standard deviation across them (PRODUCT.md). The displacement
//!   hangs on the centroid at the cycles' two ends alone, so a cycle end on a frame
//!   the tracker did not fit well (see [`trusted_path`]) takes the centroid from the
//!   frames fitted well around it. (On the sidewinding sample at 30°, a frame or a
//!   few per cycle put the centroid 4 to 17 cm off; with the clip started at 0.5 s,
//!   where they fall on the cycles' ends, the velocity was 1.3 cm/s, 5 %, off the
//!   truth.)

use nalgebra::{Point2, Vector2};

/// A lag is a period only if `D` there is below this share of `D`'s highest value at
/// shorter lags.
pub const PERIOD_DIP: f64 = 0.5;
/// Longest gait period looked for (s): a snake robot's cycle takes a few seconds.
pub const MAX_PERIOD_S: f64 = 30.0;
/// Most pairs of frames averaged for one lag's `D`.
pub const MAX_PAIRS: usize = 3000;

/// Mean velocity over the whole gait cycles of `centroids` (one per frame, from t = 0),
/// their spread (sample standard deviation across cycles) and the number of cycles.
pub fn cycle_velocity(
    centroids: &[Point2<f64>],
    fps: f64,
    freq_hz: f64,
) -> Option<(Vector2<f64>, Vector2<f64>, usize)> {
    let all = vec![true; centroids.len()];
    cycle_velocity_covered(centroids, &all, fps, freq_hz).map(|(v, s, n, _)| (v, s, n))
}

/// Most gait periods [`trusted_path`] looks for a trusted frame at the same phase.
pub const PERIODS_REACH: usize = 3;

/// Most frames [`trusted_path`] looks for a trusted frame (either side).
pub const TRUSTED_REACH: usize = 15;

/// `centroids` with each frame not `trusted` (its fit doubtful: often a body fitted
/// wrong, its centroid centimetres off) that lies more than `tolerance` off where the
/// trusted frames put the centroid given that place instead:
/// - with the gait `period` (in frames, rounded), from the trusted
///   frame a whole number of periods (up to [`PERIODS_REACH`]; exactly, the fewest
///   first, else give or take a frame, two, … up to a sixth of a period, at most
///   [`TRUSTED_REACH`] frames) later or earlier, less or plus the median displacement
///   over as many frames of the trusted frames around it (within as much): the path
///   repeats each cycle, its bends included;
/// - else between the nearest trusted frames before and after it (linearly), or,
///   with none within [`TRUSTED_REACH`] on one side (near an end of the clip, or
///   after a long doubtful stretch), on the least-squares line through the (up to
///   four) nearest trusted frames on the other.
///
/// Only trusted frames within [`TRUSTED_REACH`] count for the second; a frame with
/// no estimate keeps its own centroid, and so does a doubtful frame fitted right.
pub fn trusted_path(
    centroids: &[Point2<f64>],
    trusted: &[bool],
    period: Option<usize>,
    tolerance: f64,
) -> Vec<Point2<f64>> {
    let n = centroids.len();
    let good = |i: usize| i < n && trusted.get(i).copied().unwrap_or(false);
    // A sixth of a period, at most TRUSTED_REACH frames (a gait period of hours, from
    // a tiny --freq, would otherwise make every doubtful frame search for long).
    let reach = period.map_or(1, |p| (p / 6).clamp(1, TRUSTED_REACH));
    // The centroid of frame i from the trusted frame `p` frames from it, `later` or
    // earlier.
    let periodic = |i: usize, p: usize, later: bool| -> Option<Point2<f64>> {
        let other = if later { i + p } else { i.checked_sub(p)? };
        if !good(other) {
            return None;
        }
        // Pairs of trusted frames p apart, the one at i's end of the span within
        // `reach` of i: (earlier, later).
        let pairs: Vec<(usize, usize)> = (i.saturating_sub(reach)..=i + reach)
            .filter_map(|j| {
                if later {
                    Some((j, j + p))
                } else {
                    Some((j.checked_sub(p)?, j))
                }
            })
            .filter(|&(a, b)| good(a) && good(b))
            .collect();
        let along = |k: usize| {
            median(
                pairs
                    .iter()
                    .map(|&(a, b)| centroids[b][k] - centroids[a][k])
                    .collect(),
            )
        };
        let shift = Vector2::new(along(0)?, along(1)?);
        Some(if later {
            centroids[other] - shift
        } else {
            centroids[other] + shift
        })
    };
    (0..n)
        .map(|i| {
            if good(i) {
                return centroids[i];
            }
            // The nearest whole number of periods away that has an estimate; else
            // the same give or take a frame, two, ...
            let by_period = period.filter(|&p| p > 0 && p < n).and_then(|p| {
                (0..=reach)
                    .flat_map(|d| {
                        (1..=PERIODS_REACH).flat_map(move |k| {
                            [k * p + d, (k * p).saturating_sub(d)]
                                .into_iter()
                                .flat_map(|span| [(span, true), (span, false)])
                        })
                    })
                    .filter(|&(span, _)| span > 0 && span < n)
                    .find_map(|(span, later)| periodic(i, span, later))
            });
            let expected = by_period.or_else(|| {
                let before: Vec<usize> = (i.saturating_sub(TRUSTED_REACH)..i)
                    .rev()
                    .filter(|&j| good(j))
                    .take(4)
                    .collect();
                let after: Vec<usize> = (i + 1..(i + 1 + TRUSTED_REACH).min(n))
                    .filter(|&j| good(j))
                    .take(4)
                    .collect();
                match (before.first(), after.first()) {
                    (Some(&a), Some(&b)) => {
                        let f = (i - a) as f64 / (b - a) as f64;
                        Some(Point2::from(
                            centroids[a].coords.lerp(&centroids[b].coords, f),
                        ))
                    }
                    (Some(_), None) => line_at(centroids, &before, i),
                    (None, Some(_)) => line_at(centroids, &after, i),
                    (None, None) => None,
                }
            });
            match expected {
                Some(p) if (p - centroids[i]).norm() > tolerance => p,
                _ => centroids[i],
            }
        })
        .collect()
}

/// The median of `values` (the mean of the middle two of an even count; `None` if
/// empty).
pub fn median(mut values: Vec<f64>) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(values[n / 2]),
        _ => Some(0.5 * (values[n / 2 - 1] + values[n / 2])),
    }
}

/// The least-squares line through the centroids of `frames`, at frame `i` (`None`
/// with fewer than two frames).
fn line_at(centroids: &[Point2<f64>], frames: &[usize], i: usize) -> Option<Point2<f64>> {
    if frames.len() < 2 {
        return None;
    }
    let k = frames.len() as f64;
    let t_mean = frames.iter().map(|&j| j as f64).sum::<f64>() / k;
    let c_mean = frames
        .iter()
        .fold(Vector2::zeros(), |a, &j| a + centroids[j].coords)
        / k;
    let (mut num, mut den) = (Vector2::zeros(), 0.0);
    for &j in frames {
        let dt = j as f64 - t_mean;
        num += (centroids[j].coords - c_mean) * dt;
        den += dt * dt;
    }
    Some(Point2::from(c_mean + num / den * (i as f64 - t_mean)))
}

/// [`cycle_velocity`] over the cycles every frame of which is `covered` (the body
/// tracked, or bridged across a short gap): a cycle through frames where the body was
/// lost is left out. Returns the mean, the spread, the cycles used and the whole
/// cycles in the clip.
pub fn cycle_velocity_covered(
    centroids: &[Point2<f64>],
    covered: &[bool],
    fps: f64,
    freq_hz: f64,
) -> Option<(Vector2<f64>, Vector2<f64>, usize, usize)> {
    let duration = (centroids.len().checked_sub(1)?) as f64 / fps;
    let whole = (duration * freq_hz + 1e-9).floor() as usize;
    if whole == 0 || !(fps > 0.0 && freq_hz > 0.0) {
        return None;
    }
    let n = centroids.len();
    let at = |t: f64| -> Point2<f64> {
        let x = t * fps;
        let i = (x.floor() as usize).min(n - 1);
        let j = (i + 1).min(n - 1);
        let f = x - i as f64;
        Point2::from(centroids[i].coords * (1.0 - f) + centroids[j].coords * f)
    };
    let period = 1.0 / freq_hz;
    let seen = |t0: f64, t1: f64| {
        let i0 = ((t0 * fps).floor() as usize).min(n - 1);
        let i1 = ((t1 * fps).ceil() as usize).min(n - 1);
        (i0..=i1).all(|i| covered.get(i).copied().unwrap_or(false))
    };
    let per_cycle: Vec<Vector2<f64>> = (0..whole)
        .map(|c| (c as f64 * period, (c + 1) as f64 * period))
        .filter(|&(t0, t1)| seen(t0, t1))
        .map(|(t0, t1)| (at(t1) - at(t0)) / period)
        .collect();
    let cycles = per_cycle.len();
    if cycles == 0 {
        return None;
    }
    let mean = per_cycle.iter().fold(Vector2::zeros(), |a, v| a + v) / cycles as f64;
    let var = per_cycle.iter().fold(Vector2::zeros(), |a, v| {
        a + (v - mean).component_mul(&(v - mean))
    });
    let std = if cycles > 1 {
        (var / (cycles - 1) as f64).map(f64::sqrt)
    } else {
        Vector2::zeros()
    };
    Some((mean, std, cycles, whole))
}

/// Frames whose centroid is known or bridged: tracked, or inside a gap of at most
/// `max_gap` frames with tracked frames on both sides.
pub fn covered_frames(tracked: &[bool], max_gap: usize) -> Vec<bool> {
    let mut covered = tracked.to_vec();
    let mut i = 0;
    while i < tracked.len() {
        if tracked[i] {
            i += 1;
            continue;
        }
        let start = i;
        while i < tracked.len() && !tracked[i] {
            i += 1;
        }
        let interior = start > 0 && i < tracked.len();
        if interior && i - start <= max_gap {
            covered[start..i].iter_mut().for_each(|c| *c = true);
        }
    }
    covered
}

/// `values` with every `None` replaced by linear interpolation between its nearest
/// known neighbours (held constant beyond the first and last known); `None` if no
/// value is known.
pub fn fill_gaps<T: Clone>(
    values: &[Option<T>],
    lerp: impl Fn(&T, &T, f64) -> T,
) -> Option<Vec<T>> {
    let known: Vec<usize> = (0..values.len()).filter(|&i| values[i].is_some()).collect();
    let (&first, &last) = (known.first()?, known.last()?);
    let mut out = Vec::with_capacity(values.len());
    let mut next = 0;
    for (i, value) in values.iter().enumerate() {
        if let Some(v) = value {
            out.push(v.clone());
            continue;
        }
        while next < known.len() && known[next] < i {
            next += 1;
        }
        let filled = if i < first {
            values[first].clone()
        } else if i > last {
            values[last].clone()
        } else {
            let (a, b) = (known[next - 1], known[next]);
            match (&values[a], &values[b]) {
                (Some(va), Some(vb)) => Some(lerp(va, vb, (i - a) as f64 / (b - a) as f64)),
                _ => None,
            }
        };
        out.extend(filled);
    }
    Some(out)
}

/// Windows (frames) [`path_window`] chooses among; 1 is the frame alone.
pub const PATH_WINDOWS: [usize; 6] = [1, 5, 7, 9, 11, 15];
/// The weights of a quadratic least-squares fit to `values[start..start + w]`
/// evaluated at `i` (Savitzky–Golay, order 2): its value there is
/// `Σ weights[k] · values[start + k]`. `None` for a degenerate window.
fn quadratic_weights(start: usize, w: usize, i: usize) -> Option<Vec<f64>> {
    let mut s = [0.0f64; 5];
    for j in start..start + w {
        let x = j as f64 - i as f64;
        let mut p = 1.0;
        for sk in &mut s {
            *sk += p;
            p *= x;
        }
    }
    let a = nalgebra::Matrix3::new(s[0], s[1], s[2], s[1], s[2], s[3], s[2], s[3], s[4]);
    let row = a.try_inverse()?.row(0).into_owned();
    Some(
        (start..start + w)
            .map(|j| {
                let x = j as f64 - i as f64;
                row[0] + row[1] * x + row[2] * x * x
            })
            .collect(),
    )
}

/// `values` smoothed by a local quadratic over `w` frames (Savitzky–Golay, order 2;
/// at the ends of the series the window is shifted inside it); `values` as they are
/// where `w` is under 5 or longer than the series.
pub fn quadratic_smooth(values: &[f64], w: usize) -> Vec<f64> {
    let n = values.len();
    if w < 5 || w > n {
        return values.to_vec();
    }
    // The weights depend only on where the point sits in its window: the centred
    // ones serve every point away from the ends.
    let h = w / 2;
    let centred = quadratic_weights(0, w, h);
    (0..n)
        .map(|i| {
            let start = i.saturating_sub(h).min(n - w);
            let own;
            let weights = if i - start == h {
                centred.as_deref()
            } else {
                own = quadratic_weights(start, w, i);
                own.as_deref()
            };
            weights.map_or(values[i], |weights| {
                weights
                    .iter()
                    .enumerate()
                    .map(|(k, wk)| wk * values[start + k])
                    .sum()
            })
        })
        .collect()
}

/// Extra share of the noise's variance [`path_window`] lets a window's residuals
/// carry (their own sampling spread, and a little bias).
pub const PATH_RESIDUAL_SLACK: f64 = 0.25;

/// The widest of [`PATH_WINDOWS`], up to the first that fails, over which a path
/// `(xs, ys)` (one point per consecutive frame, each coordinate's standard error
/// `sds`) is a local quadratic within its noise; 1 where none is (and for a path
/// under `2w − 1` points for the window `w` tried). A window `w`'s residuals at the points it is
/// centred on, `x − x̂`, have a variance of `σ²(1 − c_w)` for a path that is a
/// quadratic across every window (`c_w`, the weight of the centre point, is the
/// fit's leverage there); a path that bends within the window adds the bias's
/// square. A window is taken while the residuals' variance over that factor stays
/// within `1 +` [`PATH_RESIDUAL_SLACK`] of the mean `σ²`. One test for the whole run,
/// not frame by frame: a sidewinding band starts and stops several times a cycle,
/// and its residuals are then many times its noise at every window.
pub fn path_window(xs: &[f64], ys: &[f64], sds: &[f64]) -> usize {
    let n = xs.len().min(ys.len()).min(sds.len());
    let noise = sds[..n].iter().map(|s| s * s).sum::<f64>() / n.max(1) as f64;
    if !(noise.is_finite() && noise > 0.0) {
        return 1;
    }
    let mut chosen = 1;
    for &w in PATH_WINDOWS.iter().filter(|&&w| w >= 5) {
        let h = w / 2;
        if n < w + 2 * h {
            break;
        }
        let Some(centre) = quadratic_weights(0, w, h).map(|weights| weights[h]) else {
            break;
        };
        let (sx, sy) = (quadratic_smooth(&xs[..n], w), quadratic_smooth(&ys[..n], w));
        let interior = h..n - h;
        let count = interior.len() as f64;
        let rss: f64 = interior
            .map(|i| (xs[i] - sx[i]).powi(2) + (ys[i] - sy[i]).powi(2))
            .sum();
        let variance = rss / (2.0 * count) / (1.0 - centre);
        if variance <= (1.0 + PATH_RESIDUAL_SLACK) * noise {
            chosen = w;
        } else {
            break;
        }
    }
    chosen
}

/// Savitzky–Golay (order 2) derivative of `values` sampled at `fps`, over windows of
/// `window` samples (made odd, at least 5, at most the series); per second.
pub fn savitzky_golay_velocity(values: &[f64], fps: f64, window: usize) -> Vec<f64> {
    let n = values.len();
    if n < 3 {
        return vec![0.0; n];
    }
    let mut w = window.max(5) | 1;
    if w > n {
        w = if n % 2 == 1 { n } else { n - 1 };
    }
    let half = w / 2;
    (0..n)
        .map(|i| {
            let start = i.saturating_sub(half).min(n - w);
            // Least-squares quadratic in x = j - i; its slope at x = 0.
            let (mut s, mut m) = ([0.0f64; 5], [0.0f64; 3]);
            for (j, &value) in values.iter().enumerate().skip(start).take(w) {
                let x = j as f64 - i as f64;
                let mut p = 1.0;
                for k in 0..5 {
                    s[k] += p;
                    if k < 3 {
                        m[k] += p * value;
                    }
                    p *= x;
                }
            }
            let a = nalgebra::Matrix3::new(s[0], s[1], s[2], s[1], s[2], s[3], s[2], s[3], s[4]);
            let b = nalgebra::Vector3::new(m[0], m[1], m[2]);
            a.lu().solve(&b).map_or(0.0, |c| c[1] * fps)
        })
        .collect()
}

/// The gait frequency (Hz) of a body's shape on the floor, one shape per frame (each
/// band's floor point, `None` where the band was not placed), sampled at `fps`;
/// `None` when no period shows up at least 1.5 times in the clip. The distance
/// between two shapes is taken over the bands
/// placed in both, after the best rigid motion of the floor's plane between them
/// (each centred on the centroid of those bands, then turned: 2D Procrustes), per
/// band, so that a body whose heading drifts still repeats and a band hidden for a
/// while costs only its own share. Pairs with fewer than three bands in common are
/// left out.
pub fn estimate_frequency_on_floor(shapes: &[Vec<Option<Point2<f64>>>], fps: f64) -> Option<f64> {
    let common = |a: usize, b: usize| -> Vec<(Vector2<f64>, Vector2<f64>)> {
        shapes[a]
            .iter()
            .zip(&shapes[b])
            .filter_map(|(p, q)| Some((p.as_ref()?.coords, q.as_ref()?.coords)))
            .collect()
    };
    // The shapes' size: mean squared distance of a band from its frame's centroid.
    let (mut size, mut bands) = (0.0, 0usize);
    for shape in shapes {
        let points: Vec<Vector2<f64>> = shape.iter().flatten().map(|p| p.coords).collect();
        if let Some(c) =
            (!points.is_empty()).then(|| points.iter().sum::<Vector2<f64>>() / points.len() as f64)
        {
            size += points.iter().map(|p| (p - c).norm_squared()).sum::<f64>();
            bands += points.len();
        }
    }
    let size = size / bands.max(1) as f64;
    frequency_of(shapes.len(), fps, size, |a, b| {
        let pairs = common(a, b);
        if pairs.len() < 3 {
            return None;
        }
        let m = pairs.len() as f64;
        let cp = pairs.iter().map(|(p, _)| p).sum::<Vector2<f64>>() / m;
        let cq = pairs.iter().map(|(_, q)| q).sum::<Vector2<f64>>() / m;
        let (mut dot, mut cross, mut norms) = (0.0, 0.0, 0.0);
        for (p, q) in &pairs {
            let (u, v) = (p - cp, q - cq);
            dot += u.dot(&v);
            cross += u.x * v.y - u.y * v.x;
            norms += u.norm_squared() + v.norm_squared();
        }
        Some((norms - 2.0 * dot.hypot(cross)).max(0.0) / m)
    })
}

/// The gait frequency (Hz) of `n` frames at `fps` whose shapes differ by `distance(a, b)`
/// (`None`: not comparable, left out), `spread` the shapes' own size in the same
/// units (a `D` below a billionth of it is rounding: no period). Lags up to
/// [`MAX_PERIOD_S`], each `D(k)` a mean over at most [`MAX_PAIRS`] pairs of frames
/// evenly spread over the clip: the work does not grow with the clip's length
/// squared.
fn frequency_of(
    n: usize,
    fps: f64,
    spread: f64,
    distance: impl Fn(usize, usize) -> Option<f64>,
) -> Option<f64> {
    let max_lag = ((n as f64 / 1.5) as usize).min((MAX_PERIOD_S * fps) as usize);
    if max_lag < 4 {
        return None;
    }
    let d: Vec<f64> = (0..=max_lag)
        .map(|k| {
            let pairs = n - k;
            let step = pairs.div_ceil(MAX_PAIRS).max(1);
            let (sum, count) = (0..pairs)
                .step_by(step)
                .filter_map(|t| distance(t, t + k))
                .fold((0.0, 0usize), |(s, c), v| (s + v, c + 1));
            if count == 0 {
                f64::NAN
            } else {
                sum / count as f64
            }
        })
        .collect();
    // A lag no pair of frames could measure, or no shape beyond rounding: no period.
    if d[1..].iter().any(|v| !v.is_finite()) {
        return None;
    }
    // The highest D at lags up to each lag.
    let peak: Vec<f64> = d
        .iter()
        .scan(0.0f64, |high, &v| {
            *high = high.max(v);
            Some(*high)
        })
        .collect();
    if !spread.is_finite() || peak[max_lag] <= 1e-9 * spread {
        return None;
    }
    let dip = |k: usize| d[k] < d[k - 1] && d[k] <= d[k + 1] && d[k] < PERIOD_DIP * peak[k];
    let refine = |k: usize| {
        let (a, b, c) = (d[k - 1], d[k], d[k + 1]);
        let den = a - 2.0 * b + c;
        let shift = if den > 0.0 { 0.5 * (a - c) / den } else { 0.0 };
        k as f64 + shift.clamp(-0.5, 0.5)
    };
    let first = (2..max_lag).find(|&k| dip(k))?;
    let mut period = refine(first);
    // Dips at multiples of the period sharpen it: fit lag = m · period.
    let (mut num, mut den) = (period, 1.0);
    for m in 2..=(max_lag as f64 / period) as usize {
        let guess = (m as f64 * period).round() as usize;
        let best = (guess.saturating_sub(2).max(2)..=(guess + 2).min(max_lag - 1))
            .filter(|&k| dip(k))
            .min_by(|&a, &b| d[a].total_cmp(&d[b]));
        if let Some(k) = best {
            num += refine(k) * m as f64;
            den += (m * m) as f64;
        }
    }
    period = num / den;
    Some(fps / period)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic stand-in for noise: uniform in [-1, 1], fixed by `seed`.
    fn jitter(seed: u64, n: usize) -> Vec<f64> {
        let mut x = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (0..n)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((x >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn a_smooth_noisy_path_takes_the_widest_window_and_is_damped() {
        let n = 120;
        let truth: Vec<f64> = (0..n)
            .map(|i| 3.0 + 0.4 * i as f64 - 0.002 * (i * i) as f64)
            .collect();
        let across: Vec<f64> = (0..n).map(|i| 1.0 - 0.1 * i as f64).collect();
        // Exact on the path itself, at any window.
        for w in PATH_WINDOWS {
            for (a, b) in quadratic_smooth(&truth, w).iter().zip(&truth) {
                assert!((a - b).abs() < 1e-9, "window {w}: {a} vs {b}");
            }
        }
        // Noise uniform in ±0.17 (sd 0.1), its sd known: the widest window, and the
        // RMS error well under half.
        let (ex, ey) = (jitter(7, n), jitter(8, n));
        let xs: Vec<f64> = truth.iter().zip(&ex).map(|(t, e)| t + 0.17 * e).collect();
        let ys: Vec<f64> = across.iter().zip(&ey).map(|(t, e)| t + 0.17 * e).collect();
        let sds = vec![0.1; n];
        let w = path_window(&xs, &ys, &sds);
        assert_eq!(w, 15);
        let rms = |v: &[f64], t: &[f64]| {
            (v.iter().zip(t).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / n as f64).sqrt()
        };
        let (before, after) = (rms(&xs, &truth), rms(&quadratic_smooth(&xs, w), &truth));
        assert!(after < 0.45 * before, "{before:.4} -> {after:.4}");
        // Told the noise is a third of what it is, the residuals give it away.
        assert_eq!(path_window(&xs, &ys, &vec![0.033; n]), 1);
    }

    #[test]
    fn a_path_that_stops_and_starts_is_left_as_measured() {
        // A band at rest for 8 frames, then moving on at 2 units a frame for 7, over
        // and over (a stretch landing and lifting off, as sidewinding's do twice a
        // cycle): a window of 5 would round every corner off by several times the
        // noise, so none is taken. (A single corner in a long smooth run is not
        // caught by the one test for the run: it is rounded off.)
        let n = 90;
        let truth: Vec<f64> = (0..n)
            .map(|i| {
                let (cycle, at): (usize, usize) = (i / 15, i % 15);
                14.0 * cycle as f64 + 2.0 * at.saturating_sub(8) as f64
            })
            .collect();
        let xs: Vec<f64> = truth
            .iter()
            .zip(jitter(3, n))
            .map(|(t, e)| t + 0.17 * e)
            .collect();
        let ys: Vec<f64> = jitter(4, n).iter().map(|e| 0.17 * e).collect();
        assert_eq!(path_window(&xs, &ys, &vec![0.1; n]), 1);
        // Short runs, and noise not known, are left as they are too.
        assert_eq!(path_window(&xs[..12], &ys[..12], &[0.1; 12]), 1);
        assert_eq!(path_window(&xs, &ys, &vec![f64::NAN; n]), 1);
        assert_eq!(quadratic_smooth(&[1.0, 5.0, 2.0], 5), [1.0, 5.0, 2.0]);
        assert_eq!(quadratic_smooth(&xs, 1), xs);
    }

    #[test]
    fn savitzky_golay_is_exact_on_quadratics() {
        let fps = 30.0;
        let x: Vec<f64> = (0..40)
            .map(|i| {
                let t = i as f64 / fps;
                1.0 + 2.0 * t - 3.0 * t * t
            })
            .collect();
        let v = savitzky_golay_velocity(&x, fps, 9);
        for (i, vi) in v.iter().enumerate() {
            let t = i as f64 / fps;
            assert!((vi - (2.0 - 6.0 * t)).abs() < 1e-9, "{i}: {vi}");
        }
    }

    /// [`frequency_of`] on vectors of values, plain squared differences.
    fn frequency_of_signal(signal: &[Vec<f64>], fps: f64) -> Option<f64> {
        let spread = signal.iter().flatten().map(|x| x * x).sum::<f64>() / signal.len() as f64;
        frequency_of(signal.len(), fps, spread, |a, b| {
            Some(
                signal[a]
                    .iter()
                    .zip(&signal[b])
                    .map(|(x, y)| (x - y) * (x - y))
                    .sum(),
            )
        })
    }

    #[test]
    fn frequency_of_a_periodic_shape() {
        let fps = 30.0;
        for freq in [0.5, 0.8, 1.0, 1.25] {
            let signal: Vec<Vec<f64>> = (0..180)
                .map(|i| {
                    let p = std::f64::consts::TAU * freq * i as f64 / fps;
                    vec![p.sin(), (2.0 * p).cos() * 0.3, (p + 1.0).sin()]
                })
                .collect();
            let f = frequency_of_signal(&signal, fps).expect("a period");
            assert!((f - freq).abs() / freq < 0.003, "{freq}: {f}");
        }
        let flat = vec![vec![1.0, 2.0]; 100];
        assert_eq!(frequency_of_signal(&flat, fps), None);
    }

    /// A travelling wave along a 13-band body, `period` frames long, whose heading
    /// turns and whose centroid moves, with `noise` cm either way (floor units: cm).
    fn wave(
        frames: usize,
        period: f64,
        wave: bool,
        seed: u64,
        noise_cm: f64,
    ) -> Vec<Vec<Option<Point2<f64>>>> {
        let mut state = seed;
        let mut noise = move || {
            // xorshift: a few millimetres either way.
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % 1000) as f64 / 1000.0 - 0.5
        };
        (0..frames)
            .map(|t| {
                let phase = std::f64::consts::TAU * t as f64 / period;
                let heading = 0.004 * t as f64;
                let (sin, cos) = heading.sin_cos();
                let centre = Vector2::new(0.8 * t as f64, -0.15 * t as f64);
                (0..13)
                    .map(|i| {
                        let along = 9.25 * i as f64;
                        let across = if wave {
                            8.0 * (std::f64::consts::TAU * along / 60.0 - phase).sin()
                        } else {
                            0.0
                        };
                        let local = Vector2::new(
                            along + 2.0 * noise_cm * noise(),
                            across + 2.0 * noise_cm * noise(),
                        );
                        Some(Point2::from(
                            centre
                                + Vector2::new(
                                    cos * local.x - sin * local.y,
                                    sin * local.x + cos * local.y,
                                ),
                        ))
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn a_long_clip_costs_no_more_than_its_capped_lags_and_pairs() {
        // An hour at 30 fps (108 000 frames) of a 1 Hz wave: lags up to 30 s, 3000
        // pairs each, about 2.7 million distances, not 7.8 billion.
        let frames = 108_000;
        let calls = std::cell::Cell::new(0usize);
        let f = frequency_of(frames, 30.0, 1.0, |a, b| {
            calls.set(calls.get() + 1);
            let phase = |t: usize| std::f64::consts::TAU * t as f64 / 30.0;
            Some(
                (phase(a).sin() - phase(b).sin()).powi(2)
                    + (phase(a).cos() - phase(b).cos()).powi(2),
            )
        })
        .expect("a period");
        assert!((f - 1.0).abs() < 1e-3, "{f}");
        assert!(calls.get() <= 901 * 3000, "{} distances", calls.get());
    }

    #[test]
    fn frequency_of_a_travelling_wave_on_the_floor() {
        // A sidewinding-like wave, 1 Hz at 30 fps, turning and moving across the floor.
        for (period, seed) in [(30.0, 1), (45.0, 2), (24.0, 3)] {
            let f = estimate_frequency_on_floor(&wave(180, period, true, seed, 0.3), 30.0)
                .expect("a period");
            let truth = 30.0 / period;
            assert!((f - truth).abs() / truth < 0.005, "{truth} Hz: {f}");
        }
        // A band never placed, and another missing in every third frame, cost only
        // their share: the period is still found.
        let mut gappy = wave(180, 30.0, true, 6, 0.3);
        for (t, shape) in gappy.iter_mut().enumerate() {
            shape[12] = None;
            if t % 3 == 0 {
                shape[5] = None;
            }
        }
        let f = estimate_frequency_on_floor(&gappy, 30.0).expect("a period");
        assert!((f - 1.0).abs() < 0.005, "{f}");
        // A shape that does not change (only noise, or exactly: a straight body
        // turning and moving, whose D is rounding) has no period; nor do four frames,
        // nor frames with fewer than three bands.
        assert_eq!(
            estimate_frequency_on_floor(&wave(180, 30.0, false, 4, 0.3), 30.0),
            None
        );
        assert_eq!(
            estimate_frequency_on_floor(&wave(180, 30.0, false, 7, 0.0), 30.0),
            None
        );
        assert_eq!(
            estimate_frequency_on_floor(&wave(4, 2.0, true, 5, 0.3), 30.0),
            None
        );
        let sparse: Vec<Vec<Option<Point2<f64>>>> = wave(180, 30.0, true, 8, 0.3)
            .into_iter()
            .map(|s| s.into_iter().take(2).collect())
            .collect();
        assert_eq!(estimate_frequency_on_floor(&sparse, 30.0), None);
    }

    #[test]
    fn gaps_are_bridged_linearly() {
        let v = [None, Some(1.0), None, None, Some(4.0), None];
        let filled = fill_gaps(&v, |a, b, f| a + (b - a) * f).expect("filled");
        assert_eq!(filled, vec![1.0, 1.0, 2.0, 3.0, 4.0, 4.0]);
        assert!(fill_gaps::<f64>(&[None, None], |a, _, _| *a).is_none());
    }

    /// Steady motion plus a bend that repeats each cycle (a cusp, as sidewinding's
    /// centroid has), 30 frames per cycle.
    fn gait_path(n: usize) -> Vec<Point2<f64>> {
        (0..n)
            .map(|i| {
                let phase = std::f64::consts::PI * i as f64 / 30.0;
                Point2::new(0.8 * i as f64 + 3.0 * phase.sin().abs(), -0.1 * i as f64)
            })
            .collect()
    }

    #[test]
    fn misfit_frames_take_the_centroid_the_trusted_frames_put_there() {
        let truth = gait_path(181);
        let mut seen = truth.clone();
        let mut trusted = vec![true; seen.len()];
        // A frame or two fitted wrong at the same phase of every cycle, the first
        // frame among them (so no trusted frame lies a whole number of periods from
        // them: they are taken from frames a period give or take a frame away, and
        // the bend of the path over that frame is their error); and doubtful frames
        // fitted right, which stay as they are.
        for c in 0..6 {
            for i in [30 * c, 30 * c + 15, 30 * c + 16] {
                seen[i].x += 10.0;
                trusted[i] = false;
            }
            trusted[30 * c + 7] = false;
            seen[30 * c + 7].y += 0.5;
        }
        let path = trusted_path(&seen, &trusted, Some(30), 2.0);
        for (i, (p, t)) in path.iter().zip(&truth).enumerate() {
            let (expected, within) = match (i % 30, trusted[i]) {
                (7, _) => (seen[i], 1e-9),
                (_, true) => (*t, 1e-9),
                _ => (*t, 0.1),
            };
            assert!(
                (p - expected).norm() < within,
                "frame {i}: {p} vs {expected}"
            );
        }
        let (v, std, cycles) = cycle_velocity(&path, 30.0, 1.0).expect("cycles");
        assert_eq!(cycles, 6);
        assert!((v - Vector2::new(24.0, -3.0)).norm() < 0.05, "{v}");
        assert!(std.norm() < 0.05, "{std}");
        // Taken as they are, the misfits on the cycles' ends are what is measured.
        let (raw, _, _) = cycle_velocity(&seen, 30.0, 1.0).expect("cycles");
        assert!((raw - v).norm() > 1.0, "{raw}");
        // Without the period, between trusted frames
        // (linearly): close on this path, the bend between them aside.
        let path = trusted_path(&seen, &trusted, None, 2.0);
        for i in [15, 16, 45, 46] {
            assert!((path[i] - truth[i]).norm() < 3.5, "frame {i}: {}", path[i]);
            assert!((seen[i] - truth[i]).norm() > 9.0);
        }
        // Nothing trusted: nothing changes.
        let none = vec![false; seen.len()];
        assert_eq!(trusted_path(&seen, &none, Some(30), 2.0), seen);
    }

    #[test]
    fn cycle_velocity_of_uniform_motion() {
        let c: Vec<Point2<f64>> = (0..=90)
            .map(|i| Point2::new(0.1 * i as f64, -0.05 * i as f64))
            .collect();
        let (v, std, cycles) = cycle_velocity(&c, 30.0, 1.0).expect("cycles");
        assert_eq!(cycles, 3);
        assert!((v - Vector2::new(3.0, -1.5)).norm() < 1e-9);
        assert!(std.norm() < 1e-9);
    }
}
