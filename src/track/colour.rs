//! Finding the skin bands by their colour.
//!
//! A pixel is *band-coloured* when its chromaticity `c = (r, g, b)/(r + g + b)` lies in
//! a cone around the band colour's chromaticity, seen from grey `(⅓, ⅓, ⅓)`:
//!
//! - along the colour's direction `d = c_band − grey`, the pixel's share
//!   `a = (c − grey)·d / |d|²` is at least [`MIN_SATURATION_SHARE`] (a pixel half
//!   mixed with the grey skin or the carpet's faint tint does not count) and at most
//!   [`MAX_SATURATION_SHARE`];
//! - across it, `|c − grey − a·d| ≤ CONE_HALF_WIDTH · a·|d|` (the hue is the band's);
//! - its brightness `r + g + b` is within a factor of [`BRIGHTNESS_FACTOR`] of the
//!   band colour's, so shading on the round body and flicker, which scale all three
//!   channels alike, keep a band's pixels while black noise does not.
//!
//! The test is tabulated once per colour on a 32-level grid of each channel (a
//! 32 768-entry lookup table), so classifying a pixel costs one load.
//!
//! Two searches use it:
//! - [`find_candidates`] labels band-coloured blobs on a half-size frame (for the first
//!   frame, and whenever tracking is lost), keeping only blobs of a band's size;
//! - [`refine_centre`] finds a band's sub-pixel centre in a full-resolution window
//!   around a predicted position: the mean of the band-coloured pixels in a circle,
//!   re-centred until it stops moving (a mean shift);
//! - [`soften`] then takes the centre and shape the body fit sees from the same
//!   window with every pixel weighed by how much of the band colour it holds
//!   ([`ColourTable::membership`]): a ramp in the saturation share rather than the
//!   class test's step, so that a band's rim, coarsened by video's half-resolution
//!   colour (4:2:0) and blurred by its compression, counts in proportion instead of
//!   all or nothing as it falls either side of a threshold.
//!
//! [`covered_centre`] then gives the centre a band's floor point is taken from: its
//! pixels, and the pixels at its rim by how much of the band each holds
//! ([`ColourTable::tint`]), so that a band lit from one side is not found nearer its
//! lit edge.

use nalgebra::Point2;

use crate::config::Rgb;
use crate::video::Frame;

/// Smallest share of the band colour's saturation a band pixel has.
pub const MIN_SATURATION_SHARE: f64 = 0.4;
/// Largest share (more saturated than the paint itself is not the paint).
pub const MAX_SATURATION_SHARE: f64 = 1.8;
/// Half-width of the hue cone, as a fraction of the pixel's saturation.
pub const CONE_HALF_WIDTH: f64 = 0.35;
/// Brightness range, as a factor either side of the band colour's brightness.
pub const BRIGHTNESS_FACTOR: f64 = 4.0;

/// [`ColourTable::membership`]: a pixel's weight rises from 0 at this saturation
/// share (above the carpet's and the skin's faint tints, which reach about 0.2 along a
/// band colour on the synthetic trials) ...
pub const SOFT_FROM: f64 = 0.3;
/// ... to 1 at this one: the class test's step at [`MIN_SATURATION_SHARE`] made a
/// ramp 0.2 wide about it.
pub const SOFT_TO: f64 = 0.5;
/// Mean-shift steps [`soften`] takes from the class test's centre.
pub const SOFT_STEPS: usize = 3;

/// Classes in a [`ColourTable`].
pub const NONE: u8 = 0;

/// Entries of the lookup table: 32 levels of each channel.
const TABLE_LEN: usize = 1 << 15;

/// Band-colour classes of every quantised sRGB colour.
#[derive(Clone)]
pub struct ColourTable {
    /// The class of each 5-bit-per-channel colour, indexed `r << 10 | g << 5 | b`.
    table: Box<[u8; TABLE_LEN]>,
    /// Each class's colour less its grey, as a unit vector (RGB): the direction
    /// of [`ColourTable::tint`].
    tints: Vec<[f64; 3]>,
    /// Each class's cone, for [`ColourTable::membership`] (none for a grey).
    cones: Vec<Option<Cone>>,
}

/// A band colour's cone, as the class test and [`ColourTable::membership`] use it.
#[derive(Debug, Clone, Copy)]
struct Cone {
    /// The colour's brightness `r + g + b`.
    brightness: f64,
    /// Its chromaticity less grey, `d`.
    d: [f64; 3],
    /// `|d|²`.
    dd: f64,
    /// `|d|`.
    norm: f64,
}

impl Cone {
    fn of(rgb: [f64; 3]) -> Option<Cone> {
        let d = chroma(rgb)?;
        let dd: f64 = d.iter().map(|x| x * x).sum();
        (dd >= 1e-6).then(|| Cone {
            brightness: rgb.iter().sum::<f64>().max(1.0),
            d,
            dd,
            norm: dd.sqrt(),
        })
    }

    /// The saturation share `a` of `rgb` along the cone, if its brightness and hue
    /// are the cone's (any share; the callers bound it).
    fn share(&self, rgb: [f64; 3]) -> Option<f64> {
        let (c, a) = self.along(rgb)?;
        self.within(&c, a).then_some(a)
    }

    /// The brightness test, then the chromaticity `c` of `rgb` and its share `a`
    /// along the cone (the first half of [`Cone::share`]).
    #[inline]
    fn along(&self, rgb: [f64; 3]) -> Option<([f64; 3], f64)> {
        let sum: f64 = rgb.iter().sum();
        let ratio = sum / self.brightness;
        if !(1.0 / BRIGHTNESS_FACTOR..=BRIGHTNESS_FACTOR).contains(&ratio) {
            return None;
        }
        let c = chroma(rgb)?;
        let d = self.d;
        let a = (c[0] * d[0] + c[1] * d[1] + c[2] * d[2]) / self.dd;
        Some((c, a))
    }

    /// Whether chromaticity `c` of share `a` lies in the hue cone (the second half
    /// of [`Cone::share`]).
    #[inline]
    fn within(&self, c: &[f64; 3], a: f64) -> bool {
        let d = self.d;
        let perp: f64 = (0..3)
            .map(|k| (c[k] - a * d[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        perp <= CONE_HALF_WIDTH * a * self.norm
    }
}

impl std::fmt::Debug for ColourTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ColourTable").finish_non_exhaustive()
    }
}

fn chroma(rgb: [f64; 3]) -> Option<[f64; 3]> {
    let sum = rgb[0] + rgb[1] + rgb[2];
    (sum > 0.0).then(|| rgb.map(|c| c / sum - 1.0 / 3.0))
}

impl ColourTable {
    /// A table for `colours`: class `k + 1` is `colours[k]`; a colour in two cones
    /// gets the one it matches best.
    pub fn new(colours: &[Rgb]) -> ColourTable {
        // A colour without a hue (grey) has no cone: nothing is of it.
        let cones: Vec<Option<Cone>> = colours
            .iter()
            .map(|c| Cone::of(c.0.map(f64::from)))
            .collect();
        let mut table = Box::new([NONE; TABLE_LEN]);
        for (index, slot) in table.iter_mut().enumerate() {
            let level = |shift: usize| ((index >> shift) & 31) as f64 * 8.0 + 3.5;
            let rgb = [level(10), level(5), level(0)];
            let mut best: Option<(f64, u8)> = None;
            for (k, cone) in cones.iter().enumerate() {
                let share = cone
                    .and_then(|cone| cone.share(rgb))
                    .filter(|a| (MIN_SATURATION_SHARE..=MAX_SATURATION_SHARE).contains(a));
                if let Some(a) = share {
                    let score = (a - 1.0).abs();
                    if best.is_none_or(|(s, _)| score < s) {
                        best = Some((score, k as u8 + 1));
                    }
                }
            }
            *slot = best.map_or(NONE, |(_, class)| class);
        }
        let tints = colours
            .iter()
            .map(|c| {
                let rgb = c.0.map(f64::from);
                let grey = (rgb[0] + rgb[1] + rgb[2]) / 3.0;
                let d = rgb.map(|x| x - grey);
                let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-9);
                d.map(|x| x / norm)
            })
            .collect();
        ColourTable {
            table,
            tints,
            cones,
        }
    }

    /// How much of class `class`'s colour a BGR pixel holds: the pixel less its
    /// grey, along the class colour less its grey. Linear in the pixel, so a pixel
    /// that is part band, part grey skin holds the band's share of it by area, and
    /// a band in shade holds less in proportion. 0 for an unknown class.
    #[inline]
    pub fn tint(&self, class: u8, bgr: &[u8]) -> f64 {
        let Some(d) = (class as usize)
            .checked_sub(1)
            .and_then(|k| self.tints.get(k))
        else {
            return 0.0;
        };
        let (r, g, b) = (f64::from(bgr[2]), f64::from(bgr[1]), f64::from(bgr[0]));
        let grey = (r + g + b) / 3.0;
        (r - grey) * d[0] + (g - grey) * d[1] + (b - grey) * d[2]
    }

    /// How much of class `class`'s colour a BGR pixel is, from 0 to 1: its
    /// saturation share `a` along the class colour ramped from [`SOFT_FROM`] to
    /// [`SOFT_TO`], where its hue and brightness pass the class test (0 elsewhere,
    /// and above [`MAX_SATURATION_SHARE`]). Computed, not tabulated: the ramp is
    /// finer than the table's 32 levels.
    pub fn membership(&self, class: u8, bgr: &[u8]) -> f64 {
        let Some(cone) = (class as usize)
            .checked_sub(1)
            .and_then(|k| self.cones.get(k).copied().flatten())
        else {
            return 0.0;
        };
        let rgb = [f64::from(bgr[2]), f64::from(bgr[1]), f64::from(bgr[0])];
        // The share's range first: most pixels about a band (skin, floor) fail it,
        // and the hue test costs a square root.
        match cone.along(rgb) {
            Some((c, a)) if a > SOFT_FROM && a <= MAX_SATURATION_SHARE && cone.within(&c, a) => {
                ((a - SOFT_FROM) / (SOFT_TO - SOFT_FROM)).min(1.0)
            }
            _ => 0.0,
        }
    }

    /// The class of a BGR pixel.
    #[inline]
    pub fn class_bgr(&self, bgr: &[u8]) -> u8 {
        self.class_of(
            bgr[2] as usize >> 3,
            bgr[1] as usize >> 3,
            bgr[0] as usize >> 3,
        )
    }

    /// The class of a colour of 5-bit levels `(r, g, b)` (each below 32).
    #[inline]
    fn class_of(&self, r: usize, g: usize, b: usize) -> u8 {
        self.table[((r << 10) | (g << 5) | b) & (TABLE_LEN - 1)]
    }

    /// Share of `frame`'s pixels of class `class`.
    pub fn share(&self, frame: &Frame, class: u8) -> f64 {
        let n = frame
            .bgr
            .chunks_exact(3)
            .step_by(7)
            .filter(|p| self.class_bgr(p) == class)
            .count();
        n as f64 * 7.0 / (frame.width as f64 * frame.height as f64).max(1.0)
    }
}

/// A blob of band colour.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Its class in the [`ColourTable`].
    pub class: u8,
    /// Its centre (full-resolution pixels).
    pub centre: Point2<f64>,
    /// Its area in full-resolution pixels.
    pub area_px: f64,
}

/// Band-coloured blobs of `frame`, found on a half-size image (each half-size pixel
/// the mean of 2 × 2): pixels of one class closer than 2 half-size pixels join one
/// blob (a band broken by shading stays one), blobs of `min_area_px..=max_area_px`
/// full-resolution pixels are kept.
pub fn find_candidates(
    frame: &Frame,
    table: &ColourTable,
    min_area_px: f64,
    max_area_px: f64,
) -> Vec<Candidate> {
    find_candidates_in(frame, table, min_area_px, max_area_px, None)
}

/// [`find_candidates`] within `roi = (u0, v0, u1, v1)` (full-resolution pixels).
pub fn find_candidates_in(
    frame: &Frame,
    table: &ColourTable,
    min_area_px: f64,
    max_area_px: f64,
    roi: Option<(f64, f64, f64, f64)>,
) -> Vec<Candidate> {
    let (w, h) = (frame.width as usize / 2, frame.height as usize / 2);
    let fw = frame.width as usize;
    let (x0, y0, x1, y1) = match roi {
        Some((u0, v0, u1, v1)) => {
            let clamp = |v: f64, n: usize| ((v / 2.0).floor().max(0.0) as usize).min(n);
            (
                clamp(u0, w),
                clamp(v0, h),
                clamp(u1 + 2.0, w),
                clamp(v1 + 2.0, h),
            )
        }
        None => (0, 0, w, h),
    };
    if x1 <= x0 || y1 <= y0 {
        return Vec::new();
    }
    // Class and label arrays of the region only (half-size pixels x0..x1, y0..y1).
    let (rw, rh) = (x1.saturating_sub(x0), y1.saturating_sub(y0));
    let mut class = vec![NONE; rw * rh];
    // Each byte of a row pair summed down the pair first (a loop the compiler
    // vectorises), then each cell's two columns: the same sums as the four pixels'.
    let mut pair = vec![0u16; rw * 6];
    for y in y0..y1 {
        // The two full-resolution rows of half-size row y, from pixel 2·x0 to 2·x1.
        let row = |r: usize| &frame.bgr[(r * fw + 2 * x0) * 3..(r * fw + 2 * x1) * 3];
        let (top, bottom) = (row(2 * y), row(2 * y + 1));
        for ((sum, a), b) in pair.iter_mut().zip(top).zip(bottom) {
            *sum = u16::from(*a) + u16::from(*b);
        }
        let out = &mut class[(y - y0) * rw..(y - y0 + 1) * rw];
        for (s, cell) in pair.chunks_exact(6).zip(out.iter_mut()) {
            // The 5-bit level of the mean of the four pixels: (sum / 4) >> 3.
            let level = |c: usize| usize::from(s[c] + s[c + 3]) >> 5;
            *cell = table.class_of(level(2), level(1), level(0));
        }
    }
    let mut label = vec![u32::MAX; rw * rh];
    let mut found = Vec::new();
    let mut stack = Vec::new();
    for start in 0..rw * rh {
        if class[start] == NONE || label[start] != u32::MAX {
            continue;
        }
        let k = class[start];
        let id = found.len() as u32;
        label[start] = id;
        stack.push(start);
        let (mut n, mut su, mut sv) = (0usize, 0.0, 0.0);
        while let Some(p) = stack.pop() {
            let (lx, ly) = ((p % rw) as i64, (p / rw) as i64);
            n += 1;
            su += (lx + x0 as i64) as f64;
            sv += (ly + y0 as i64) as f64;
            for dy in -2..=2i64 {
                for dx in -2..=2i64 {
                    let (nx, ny) = (lx + dx, ly + dy);
                    if nx < 0 || ny < 0 || nx >= rw as i64 || ny >= rh as i64 {
                        continue;
                    }
                    let q = ny as usize * rw + nx as usize;
                    if class[q] == k && label[q] == u32::MAX {
                        label[q] = id;
                        stack.push(q);
                    }
                }
            }
        }
        // A half-size pixel (x, y) covers full-resolution pixels 2x, 2x + 1.
        found.push(Candidate {
            class: k,
            centre: Point2::new(2.0 * su / n as f64 + 0.5, 2.0 * sv / n as f64 + 0.5),
            area_px: 4.0 * n as f64,
        });
    }
    found.retain(|c| (min_area_px..=max_area_px).contains(&c.area_px));
    found
}

/// The pixels `u` in `lo..=hi` of a row `dv2` (squared) from a disc's centre row that
/// lie in the disc about `cx` of squared radius `r2`: `(u − cx)² + dv2 ≤ r2`, decided
/// by that very expression (the square root only guesses the ends). `None` if none.
fn disc_row(cx: f64, dv2: f64, r2: f64, lo: i64, hi: i64) -> Option<(i64, i64)> {
    let inside = |u: i64| {
        let du = u as f64 - cx;
        // Not outside: as the disc's test `du² + dv² > r²` decides, NaN included.
        (du * du + dv2).partial_cmp(&r2) != Some(std::cmp::Ordering::Greater)
    };
    if lo > hi {
        return None;
    }
    let reach = (r2 - dv2).max(0.0).sqrt();
    let mut first = ((cx - reach).ceil() as i64).clamp(lo, hi);
    let mut last = ((cx + reach).floor() as i64).clamp(lo, hi);
    while first > lo && inside(first - 1) {
        first -= 1;
    }
    while first <= last && !inside(first) {
        first += 1;
    }
    while last < hi && inside(last + 1) {
        last += 1;
    }
    while last >= first && !inside(last) {
        last -= 1;
    }
    (first <= last).then_some((first, last))
}

/// `found` (a [`refine_centre`] within `radius`) re-centred with every pixel of the
/// circle weighed by its [`ColourTable::membership`] of class `class`: the weighted
/// mean, re-centred [`SOFT_STEPS`] times, and the weighted covariance about it.
/// `found` as it is where the circle holds no weight. The pixel count stays the
/// class test's.
///
/// Why: the class test is a step at a saturation share of [`MIN_SATURATION_SHARE`].
/// Video keeps colour at half resolution (4:2:0) and compresses it; FFmpeg's
/// conversion to BGR, which OpenCV uses, repeats each chroma value over its 2 × 2
/// block (measured on the synthetic clips: pixels within a block differ in chroma
/// by 0.003 levels on average, against 0.5–0.7 between blocks). Which rim pixels
/// pass the step moves with where the band falls on the pixel grid. A weight that
/// rises with the share counts the rim more nearly in proportion. Measured on the synthetic trials (README,
/// Accuracy): the raised helical head 4.3–5.1 → 3.6–4.2 mm RMS at 30°, 4.8 → 3.8
/// on the helical sample.
pub fn soften(
    frame: &Frame,
    table: &ColourTable,
    class: u8,
    found: Refined,
    radius: f64,
) -> Refined {
    let mut out = found;
    // Each pixel's weight is worked out once: the steps' circles overlap almost
    // wholly. Kept for a box about the first circle, NaN until asked for.
    let reach = radius.ceil() as i64 + 3;
    let (bu, bv) = (
        found.centre.x.round() as i64 - reach,
        found.centre.y.round() as i64 - reach,
    );
    let side = 2 * reach + 1;
    let mut known = vec![f64::NAN; (side * side) as usize];
    for _ in 0..SOFT_STEPS {
        let centre = out.centre;
        let weigh = |bgr: &[u8]| table.membership(class, bgr);
        let [sw, su, sv, suu, suv, svv] =
            cached_moments(frame, centre, radius, (bu, bv, side), &mut known, weigh);
        if sw <= 0.0 {
            break;
        }
        let (mu, mv) = (su / sw, sv / sw);
        out = Refined {
            centre: Point2::new(centre.x + mu, centre.y + mv),
            pixels: found.pixels,
            cov: [suu / sw - mu * mu, suv / sw - mu * mv, svv / sw - mv * mv],
        };
    }
    out
}

/// A band's centre found near a prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refined {
    /// Mean of the band's pixels in the window (full-resolution pixels).
    pub centre: Point2<f64>,
    /// Number of band pixels in the window.
    pub pixels: usize,
    /// Covariance `[uu, uv, vv]` of those pixels (px²).
    pub cov: [f64; 3],
}

/// The weighted moments `[Σw, Σw·du, Σw·dv, Σw·du², Σw·du·dv, Σw·dv²]` of the
/// frame's pixels within `radius` of `centre` (offsets `du, dv` from it), each pixel
/// weighed by `weight` of its column, row and BGR bytes (pixels of weight 0 or less
/// left out).
fn window_moments(
    frame: &Frame,
    centre: Point2<f64>,
    radius: f64,
    mut weight: impl FnMut(i64, i64, &[u8]) -> f64,
) -> [f64; 6] {
    let mut m = [0.0; 6];
    disc_rows(frame, centre, radius, |v, dv, first, pixels| {
        for (u, bgr) in (first..).zip(pixels.chunks_exact(3)) {
            let k = weight(u, v, bgr);
            if k > 0.0 {
                add_moments(&mut m, k, u as f64 - centre.x, dv);
            }
        }
    });
    m
}

/// Adds a pixel of weight `k` at offset `(du, dv)` to `m` ([`window_moments`]).
#[inline]
fn add_moments(m: &mut [f64; 6], k: f64, du: f64, dv: f64) {
    m[0] += k;
    m[1] += k * du;
    m[2] += k * dv;
    m[3] += k * du * du;
    m[4] += k * du * dv;
    m[5] += k * dv * dv;
}

/// Each row `v` of the frame's pixels within `radius` of `centre`, top to bottom:
/// `row(v, dv, first, pixels)` with `dv` the row's offset from the centre and
/// `pixels` the BGR bytes of its pixels in the disc, the first in column `first`.
fn disc_rows(
    frame: &Frame,
    centre: Point2<f64>,
    radius: f64,
    mut row: impl FnMut(i64, f64, i64, &[u8]),
) {
    let (w, h) = (frame.width as i64, frame.height as i64);
    let r2 = radius * radius;
    let (u0, u1) = (
        ((centre.x - radius).floor() as i64).max(0),
        ((centre.x + radius).ceil() as i64).min(w - 1),
    );
    let (v0, v1) = (
        ((centre.y - radius).floor() as i64).max(0),
        ((centre.y + radius).ceil() as i64).min(h - 1),
    );
    for v in v0..=v1 {
        let dv = v as f64 - centre.y;
        let Some((first, last)) = disc_row(centre.x, dv * dv, r2, u0, u1) else {
            continue;
        };
        let at = (v * w) as usize;
        row(
            v,
            dv,
            first,
            &frame.bgr[(at + first as usize) * 3..(at + last as usize + 1) * 3],
        );
    }
}

/// [`window_moments`] with each pixel's weight `weigh(bgr)` kept in `known`, a
/// `side × side` box of weights (NaN until worked out) whose corner is the pixel
/// `(bu, bv)`; pixels outside the box are weighed afresh. The same sums in the same
/// order as [`window_moments`], so the same moments to the last bit.
fn cached_moments(
    frame: &Frame,
    centre: Point2<f64>,
    radius: f64,
    (bu, bv, side): (i64, i64, i64),
    known: &mut [f64],
    weigh: impl Fn(&[u8]) -> f64,
) -> [f64; 6] {
    let mut m = [0.0; 6];
    disc_rows(frame, centre, radius, |v, dv, first, pixels| {
        let n = pixels.len() / 3;
        let j = v - bv;
        if (0..side).contains(&j) && first >= bu && first + n as i64 - bu <= side {
            // The whole row in the box: its weights side by side.
            let at = (j * side + first - bu) as usize;
            for (t, slot) in known[at..at + n].iter_mut().enumerate() {
                if slot.is_nan() {
                    *slot = weigh(&pixels[3 * t..3 * t + 3]);
                }
                let k = *slot;
                if k > 0.0 {
                    add_moments(&mut m, k, (first + t as i64) as f64 - centre.x, dv);
                }
            }
        } else {
            for (u, bgr) in (first..).zip(pixels.chunks_exact(3)) {
                let i = u - bu;
                let k = if (0..side).contains(&i) && (0..side).contains(&j) {
                    let slot = &mut known[(j * side + i) as usize];
                    if slot.is_nan() {
                        *slot = weigh(bgr);
                    }
                    *slot
                } else {
                    weigh(bgr)
                };
                if k > 0.0 {
                    add_moments(&mut m, k, u as f64 - centre.x, dv);
                }
            }
        }
    });
    m
}

/// Mean of the pixels of class `class` within `radius` of `start`, re-centred on it
/// until it moves less than 0.02 px (at most 6 times); `None` with fewer than
/// `min_pixels` such pixels.
pub fn refine_centre(
    frame: &Frame,
    table: &ColourTable,
    class: u8,
    start: Point2<f64>,
    radius: f64,
    min_pixels: usize,
) -> Option<Refined> {
    let mut centre = start;
    let mut last = None;
    for _ in 0..6 {
        if !(centre.x.is_finite() && centre.y.is_finite()) {
            return None;
        }
        let [k, su, sv, suu, suv, svv] = window_moments(frame, centre, radius, |_, _, bgr| {
            if table.class_bgr(bgr) == class {
                1.0
            } else {
                0.0
            }
        });
        // A count: the weights are ones.
        let n = k as usize;
        if n < min_pixels.max(1) {
            return None;
        }
        let (mu, mv) = (su / k, sv / k);
        let next = Point2::new(centre.x + mu, centre.y + mv);
        let moved = (next - centre).norm();
        centre = next;
        last = Some(Refined {
            centre,
            pixels: n,
            cov: [suu / k - mu * mu, suv / k - mu * mv, svv / k - mv * mv],
        });
        if moved < 0.02 {
            break;
        }
    }
    last
}

/// The centre of the band of class `class` within `radius` of `centre` (a
/// [`refine_centre`]), by coverage: each pixel of the class counts whole, and each
/// pixel not of the class but next to one that is counts by how much of the band it
/// holds, its [`ColourTable::tint`] over that of the band beside it (the most of
/// its neighbours of the class), the background's tint (the median of the pixels
/// within a few pixels of the band's box but not next to it) taken off both.
/// `centre` where the window holds no pixel of the class.
///
/// A light from one side leaves one edge of a band darker than the other. A pixel
/// there, half band and half floor, looks more like the floor than a pixel half
/// band on the lit edge does, and falls out of the class where the lit one stays
/// in: the class's pixels are centred towards the lit edge. On the synthetic
/// trials (light from one side and above) that put the helical bands' floor points
/// about 1 mm off towards the light at 0° (rendered with the light straight above
/// instead, the bias went); counted by coverage, the two edges count alike.
pub fn covered_centre(
    frame: &Frame,
    table: &ColourTable,
    class: u8,
    centre: Point2<f64>,
    radius: f64,
) -> Point2<f64> {
    const OUTSIDE: u8 = 0;
    const OTHER: u8 = 1;
    const BAND: u8 = 2;
    // The margin (px) about the band's pixels the background is taken from.
    const RING: usize = 3;
    let (w, h) = (frame.width as i64, frame.height as i64);
    let r = radius.ceil() as i64 + 1;
    let (u0, v0) = (centre.x.round() as i64 - r, centre.y.round() as i64 - r);
    let side = (2 * r + 1) as usize;
    let pixel = |i: usize, j: usize| {
        let p = (((v0 + j as i64) * w + u0 + i as i64) * 3) as usize;
        &frame.bgr[p..p + 3]
    };
    // Which pixels of the circle (and of the frame) are of the class.
    let mut state = vec![OUTSIDE; side * side];
    let (mut lo_i, mut lo_j, mut hi_i, mut hi_j) = (side, side, 0, 0);
    for j in 0..side {
        let v = v0 + j as i64;
        let dv = v as f64 - centre.y;
        let reach = radius * radius - dv * dv;
        if reach < 0.0 || !(0..h).contains(&v) {
            continue;
        }
        let half = reach.sqrt();
        let first = ((centre.x - half).ceil() as i64).max(u0).max(0);
        let last = ((centre.x + half).floor() as i64)
            .min(u0 + side as i64 - 1)
            .min(w - 1);
        for u in first..=last {
            let i = (u - u0) as usize;
            state[j * side + i] = if table.class_bgr(pixel(i, j)) == class {
                (lo_i, lo_j, hi_i, hi_j) = (lo_i.min(i), lo_j.min(j), hi_i.max(i), hi_j.max(j));
                BAND
            } else {
                OTHER
            };
        }
    }
    if lo_i > hi_i {
        return centre;
    }
    // Only the band's box and a margin of RING about it matter from here.
    let (lo_i, lo_j) = (lo_i.saturating_sub(RING), lo_j.saturating_sub(RING));
    let (hi_i, hi_j) = ((hi_i + RING).min(side - 1), (hi_j + RING).min(side - 1));
    // The most tint of the class's pixels among each pixel and its eight
    // neighbours (−∞ away from the band): the class's tints, their most over each
    // row's three, then over each column's three.
    let (bw, bh) = (hi_i - lo_i + 1, hi_j - lo_j + 1);
    let mut own = vec![f64::NEG_INFINITY; bw * bh];
    for j in 0..bh {
        for i in 0..bw {
            if state[(lo_j + j) * side + lo_i + i] == BAND {
                own[j * bw + i] = table.tint(class, pixel(lo_i + i, lo_j + j));
            }
        }
    }
    // Maxima by comparison: the tints are numbers or −∞, never NaN.
    let most = |a: f64, b: f64| if b > a { b } else { a };
    let mut across = vec![f64::NEG_INFINITY; bw * bh];
    for (row, out) in own.chunks_exact(bw).zip(across.chunks_exact_mut(bw)) {
        for i in 0..bw {
            let mut m = row[i];
            if i > 0 {
                m = most(m, row[i - 1]);
            }
            if i + 1 < bw {
                m = most(m, row[i + 1]);
            }
            out[i] = m;
        }
    }
    let mut beside = vec![f64::NEG_INFINITY; bw * bh];
    for j in 0..bh {
        let here = &across[j * bw..(j + 1) * bw];
        let out = &mut beside[j * bw..(j + 1) * bw];
        out.copy_from_slice(here);
        if j > 0 {
            for (o, &a) in out.iter_mut().zip(&across[(j - 1) * bw..j * bw]) {
                *o = most(*o, a);
            }
        }
        if j + 1 < bh {
            for (o, &a) in out.iter_mut().zip(&across[(j + 1) * bw..(j + 2) * bw]) {
                *o = most(*o, a);
            }
        }
    }
    // The background's tint: the median of the pixels about the band, not next
    // to it.
    let mut background = Vec::with_capacity(bw * bh);
    for j in 0..bh {
        for i in 0..bw {
            if beside[j * bw + i] == f64::NEG_INFINITY
                && state[(lo_j + j) * side + lo_i + i] == OTHER
            {
                background.push(table.tint(class, pixel(lo_i + i, lo_j + j)));
            }
        }
    }
    let bg = if background.is_empty() {
        0.0
    } else {
        let middle = background.len() / 2;
        *background.select_nth_unstable_by(middle, f64::total_cmp).1
    };
    let (mut sw, mut su, mut sv) = (0.0, 0.0, 0.0);
    for j in 0..bh {
        for i in 0..bw {
            let full = beside[j * bw + i];
            let at = state[(lo_j + j) * side + lo_i + i];
            if full == f64::NEG_INFINITY || at == OUTSIDE {
                continue;
            }
            let (ci, cj) = (lo_i + i, lo_j + j);
            let cover = if at == BAND {
                1.0
            } else if full - bg > 1e-6 {
                ((table.tint(class, pixel(ci, cj)) - bg) / (full - bg)).clamp(0.0, 1.0)
            } else {
                continue;
            };
            let (du, dv) = (
                (u0 + ci as i64) as f64 - centre.x,
                (v0 + cj as i64) as f64 - centre.y,
            );
            sw += cover;
            su += cover * du;
            sv += cover * dv;
        }
    }
    if sw <= 0.0 {
        return centre;
    }
    Point2::new(centre.x + su / sw, centre.y + sv / sw)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `disc_row` gives exactly the pixels the disc's own test takes, row by row,
    /// for centres on and off pixel centres, radii on the grid, and rows clipped by
    /// the window or outside it.
    #[test]
    fn disc_rows_hold_exactly_the_pixels_inside() {
        let mut checked = 0;
        for &cx in &[10.0, 10.5, 10.25, 9.999_999, -3.0, 40.0] {
            for &radius in &[0.0, 0.5, 1.0, 3.0, 4.0, 7.3] {
                let r2: f64 = radius * radius;
                for dv in -9..=9 {
                    let dv2 = f64::from(dv) * f64::from(dv) + 0.25;
                    for &(lo, hi) in &[(0, 30), (8, 12), (11, 11), (12, 8), (-5, 50)] {
                        let brute: Vec<i64> = (lo..=hi)
                            .filter(|&u| {
                                let du = u as f64 - cx;
                                du * du + dv2 <= r2
                            })
                            .collect();
                        let span = disc_row(cx, dv2, r2, lo, hi);
                        let got: Vec<i64> = span.map_or(vec![], |(a, b)| (a..=b).collect());
                        assert_eq!(got, brute, "cx {cx} r {radius} dv2 {dv2} lo {lo} hi {hi}");
                        checked += 1;
                    }
                }
            }
        }
        assert_eq!(checked, 6 * 6 * 19 * 5);
    }

    const YELLOW: Rgb = Rgb([242, 194, 0]);
    const RED: Rgb = Rgb([216, 30, 30]);

    fn bgr(rgb: [u8; 3]) -> [u8; 3] {
        [rgb[2], rgb[1], rgb[0]]
    }

    #[test]
    fn classes_follow_hue_not_brightness() {
        let table = ColourTable::new(&[YELLOW, RED]);
        // Shaded and lit band colours keep their class.
        for scale in [0.35, 0.6, 1.0] {
            let y = YELLOW.0.map(|c| (c as f64 * scale) as u8);
            assert_eq!(table.class_bgr(&bgr(y)), 1, "yellow at {scale}");
            let r = RED.0.map(|c| (c as f64 * scale) as u8);
            assert_eq!(table.class_bgr(&bgr(r)), 2, "red at {scale}");
        }
        // Samples from the sample clip: red band, carpet, grey skin, blue block.
        assert_eq!(table.class_bgr(&bgr([0xb8, 0x11, 0x15])), 2);
        assert_eq!(table.class_bgr(&bgr([0xdb, 0xbc, 0x0c])), 1);
        for other in [
            [0x90, 0x85, 0x74],
            [0x39, 0x39, 0x39],
            [30, 75, 210],
            [0, 0, 0],
        ] {
            assert_eq!(table.class_bgr(&bgr(other)), NONE, "{other:?}");
        }
    }

    fn disc_frame(centre: Point2<f64>, radius: f64) -> Frame {
        let (w, h) = (80u32, 60u32);
        let mut bgr_data = vec![0u8; (w * h * 3) as usize];
        for v in 0..h {
            for u in 0..w {
                let inside = (u as f64 - centre.x).hypot(v as f64 - centre.y) <= radius;
                let colour = if inside {
                    bgr(YELLOW.0)
                } else {
                    [0x74, 0x85, 0x90]
                };
                let p = ((v * w + u) * 3) as usize;
                bgr_data[p..p + 3].copy_from_slice(&colour);
            }
        }
        Frame {
            width: w,
            height: h,
            bgr: bgr_data,
        }
    }

    #[test]
    fn mean_shift_finds_a_disc_from_a_poor_start() {
        let centre = Point2::new(40.3, 25.6);
        let frame = disc_frame(centre, 5.0);
        let table = ColourTable::new(&[YELLOW]);
        let found = refine_centre(&frame, &table, 1, Point2::new(45.0, 29.0), 10.0, 5);
        let found = found.expect("disc found");
        assert!((found.centre - centre).norm() < 0.2, "{:?}", found.centre);
        assert!(refine_centre(&frame, &table, 1, Point2::new(5.0, 5.0), 6.0, 5).is_none());
        let blobs = find_candidates(&frame, &table, 10.0, 500.0);
        assert_eq!(blobs.len(), 1);
        assert!((blobs[0].centre - centre).norm() < 1.0, "{:?}", blobs[0]);
    }

    /// A band on a tube lying across the image, lit from above it: the shade falls
    /// from 1 at the tube's top edge to 0.35 at its bottom one (the renderer's
    /// ambient share), on a carpet-coloured floor; the edges at y = 12.1 and 27.9
    /// leave the rows there 0.4 covered (pixel j covers j ± 0.5). The band's centre
    /// is at y = 20.
    fn shaded_band_frame() -> Frame {
        let (w, h) = (40u32, 40u32);
        let floor = [150.0, 138.0, 122.0];
        let (top, bottom) = (12.1, 27.9);
        let mut data = vec![0u8; (w * h * 3) as usize];
        for v in 0..h {
            let y = v as f64;
            let cover = ((y + 0.5).min(bottom) - (y - 0.5).max(top)).clamp(0.0, 1.0);
            let shade = 1.0 - 0.65 * ((y - top) / (bottom - top)).clamp(0.0, 1.0);
            for u in 0..w {
                // The band over columns 15-24, the grey skin of the tube either side.
                let paint = if (15..25).contains(&u) {
                    YELLOW.0.map(f64::from)
                } else {
                    [58.0, 58.0, 64.0]
                };
                let rgb: [u8; 3] = std::array::from_fn(|k| {
                    (cover * paint[k] * shade + (1.0 - cover) * floor[k]).round() as u8
                });
                let p = ((v * w + u) * 3) as usize;
                data[p..p + 3].copy_from_slice(&bgr(rgb));
            }
        }
        Frame {
            width: w,
            height: h,
            bgr: data,
        }
    }

    #[test]
    fn a_band_lit_from_one_side_is_centred_by_coverage() {
        let frame = shaded_band_frame();
        let table = ColourTable::new(&[YELLOW]);
        let found =
            refine_centre(&frame, &table, 1, Point2::new(20.0, 20.0), 12.0, 5).expect("band found");
        // The class's pixels: the lit edge's row in, the dark edge's out, so
        // rows 12-27 and a centre half a row towards the light.
        assert!((found.centre.y - 19.5).abs() < 0.02, "{:?}", found.centre);
        // By coverage the dark edge's row counts by what it holds of the band
        // (against the window's median background: here the tube's skin, which
        // the floor's faint tint lies above, so a little less than its 0.4).
        let covered = covered_centre(&frame, &table, 1, found.centre, 12.0);
        assert!(
            covered.y > found.centre.y + 0.1 && covered.y < 20.0,
            "{covered:?}"
        );
        assert!((covered.x - found.centre.x).abs() < 1e-9);
        // Nothing of the class in the window: the centre as given.
        let away = covered_centre(&frame, &table, 1, Point2::new(20.0, 3.0), 2.0);
        assert_eq!(away, Point2::new(20.0, 3.0));
        // A pixel's tint is linear in it: half band, half grey holds half.
        let grey = [100u8, 100, 100];
        let half: [u8; 3] = std::array::from_fn(|k| ((YELLOW.0[k] as u16 + 100) / 2) as u8);
        let t = |rgb: [u8; 3]| table.tint(1, &bgr(rgb));
        assert!((t(half) - 0.5 * (t(YELLOW.0) + t(grey))).abs() < 1.0);
        assert!(t(grey).abs() < 1e-9);
        assert_eq!(table.tint(2, &bgr(YELLOW.0)), 0.0);
    }

    #[test]
    fn membership_ramps_with_the_share_and_ignores_shade() {
        let table = ColourTable::new(&[YELLOW, RED]);
        let m = |class: u8, rgb: [u8; 3]| table.membership(class, &bgr(rgb));
        // The paint, lit or in shade, is whole; grey, another hue and another
        // class's paint are not.
        assert_eq!(m(1, YELLOW.0), 1.0);
        assert_eq!(m(1, YELLOW.0.map(|c| (f64::from(c) * 0.4) as u8)), 1.0);
        assert_eq!(m(2, RED.0), 1.0);
        assert_eq!(m(1, [120, 120, 120]), 0.0);
        assert_eq!(m(1, [30, 75, 210]), 0.0);
        assert_eq!(m(1, RED.0), 0.0);
        assert_eq!(m(3, YELLOW.0), 0.0);
        // Mixed with a grey of its brightness, the share is the paint's part: 0
        // up to SOFT_FROM, then rising, whole from SOFT_TO.
        let grey = [145.0, 145.0, 145.0];
        let mix = |alpha: f64| -> [u8; 3] {
            std::array::from_fn(|k| {
                (alpha * f64::from(YELLOW.0[k]) + (1.0 - alpha) * grey[k]).round() as u8
            })
        };
        let mut last = 0.0;
        for step in 0..=40 {
            let alpha = f64::from(step) / 40.0;
            let w = m(1, mix(alpha));
            assert!(w >= last, "not rising at {alpha}: {w} after {last}");
            let ramp = ((alpha - SOFT_FROM) / (SOFT_TO - SOFT_FROM)).clamp(0.0, 1.0);
            assert!((w - ramp).abs() < 0.06, "at {alpha}: {w} against {ramp}");
            last = w;
        }
    }

    /// A yellow band 8 × 12 px centred at `centre` on a carpet-coloured floor,
    /// each pixel mixed by how much of it the band covers (8 × 8 samples), then its
    /// colour kept at half resolution as H.264 video keeps it: each pixel keeps its
    /// own luma (BT.601), its chroma the 2 × 2 blocks' means interpolated bilinearly
    /// between the blocks' centres, as an interpolating decoder brings it back (this
    /// machine's FFmpeg conversion repeats each block's value instead: see the
    /// comment at the end of the test below).
    fn band_in_4_2_0(centre: Point2<f64>) -> Frame {
        let (w, h) = (32u32, 32u32);
        let floor = [150.0, 138.0, 122.0];
        let paint = YELLOW.0.map(f64::from);
        let inside = |x: f64, y: f64| (x - centre.x).abs() < 4.0 && (y - centre.y).abs() < 6.0;
        let mut rgb = vec![[0.0f64; 3]; (w * h) as usize];
        for v in 0..h {
            for u in 0..w {
                let mut cover = 0.0;
                for a in 0..8 {
                    for b in 0..8 {
                        let x = f64::from(u) - 0.5 + (f64::from(a) + 0.5) / 8.0;
                        let y = f64::from(v) - 0.5 + (f64::from(b) + 0.5) / 8.0;
                        if inside(x, y) {
                            cover += 1.0 / 64.0;
                        }
                    }
                }
                rgb[(v * w + u) as usize] =
                    std::array::from_fn(|k| cover * paint[k] + (1.0 - cover) * floor[k]);
            }
        }
        let luma = |c: [f64; 3]| 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2];
        // Each 2 × 2 block's mean chroma, sited at the block's centre.
        let (bw, bh) = (w / 2, h / 2);
        let mut chroma = vec![(0.0, 0.0); (bw * bh) as usize];
        for bv in 0..bh {
            for bu in 0..bw {
                let (mut cb, mut cr) = (0.0, 0.0);
                for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let c = rgb[((2 * bv + dv) * w + 2 * bu + du) as usize];
                    let y = luma(c);
                    cb += (c[2] - y) / 1.772 / 4.0;
                    cr += (c[0] - y) / 1.402 / 4.0;
                }
                chroma[(bv * bw + bu) as usize] = (cb, cr);
            }
        }
        // Back to full resolution as a decoder does, bilinearly between the sites.
        let at = |x: f64, y: f64| {
            let (x, y) = (
                x.clamp(0.0, f64::from(bw - 1)),
                y.clamp(0.0, f64::from(bh - 1)),
            );
            let (x0, y0) = (x.floor() as u32, y.floor() as u32);
            let (x1, y1) = ((x0 + 1).min(bw - 1), (y0 + 1).min(bh - 1));
            let (fx, fy) = (x - f64::from(x0), y - f64::from(y0));
            let c = |u: u32, v: u32| chroma[(v * bw + u) as usize];
            let mix = |k: fn((f64, f64)) -> f64| {
                (1.0 - fy) * ((1.0 - fx) * k(c(x0, y0)) + fx * k(c(x1, y0)))
                    + fy * ((1.0 - fx) * k(c(x0, y1)) + fx * k(c(x1, y1)))
            };
            (mix(|p| p.0), mix(|p| p.1))
        };
        let mut data = vec![0u8; (w * h * 3) as usize];
        for v in 0..h {
            for u in 0..w {
                let y = luma(rgb[(v * w + u) as usize]);
                let (cb, cr) = at((f64::from(u) - 0.5) / 2.0, (f64::from(v) - 0.5) / 2.0);
                let r = y + 1.402 * cr;
                let b = y + 1.772 * cb;
                let g = (y - 0.299 * r - 0.114 * b) / 0.587;
                let p = ((v * w + u) * 3) as usize;
                data[p..p + 3]
                    .copy_from_slice(&[b, g, r].map(|x| x.round().clamp(0.0, 255.0) as u8));
            }
        }
        Frame {
            width: w,
            height: h,
            bgr: data,
        }
    }

    #[test]
    fn soft_weights_place_a_band_in_half_resolution_colour_better_than_the_class_test() {
        let table = ColourTable::new(&[YELLOW]);
        let (mut hard, mut soft) = (Vec::new(), Vec::new());
        for i in 0..8 {
            for j in 0..8 {
                let centre = Point2::new(15.0 + f64::from(i) / 8.0, 15.0 + f64::from(j) / 8.0);
                let frame = band_in_4_2_0(centre);
                let found = refine_centre(&frame, &table, 1, Point2::new(16.0, 16.0), 10.0, 5)
                    .expect("band found");
                let softened = soften(&frame, &table, 1, found, 10.0);
                assert_eq!(softened.pixels, found.pixels);
                hard.push((found.centre - centre).norm_squared());
                soft.push((softened.centre - centre).norm_squared());
            }
        }
        let rms = |e: &[f64]| (e.iter().sum::<f64>() / e.len() as f64).sqrt();
        let (hard, soft) = (rms(&hard), rms(&soft));
        #[allow(clippy::print_stderr)]
        {
            eprintln!("band centre error over 64 sub-pixel places: class test {hard:.3} px, soft {soft:.3} px");
        }
        // Measured: 0.184 px by the class test, 0.038 px soft. The class test
        // moves by up to a third of a pixel with where the rim falls on the grid:
        // a rim pixel's interpolated chroma passes the step or not. The ramp counts
        // it by its share. With each block's chroma repeated instead, as FFmpeg's
        // conversion to BGR here gives it, 0.415 and 0.333 px: the ramp gains less
        // there (README, Accuracy: the chroma interpolation tried and dropped).
        assert!(
            soft < 0.5 * hard,
            "soft {soft:.3} px against the class test's {hard:.3} px"
        );
        assert!(soft < 0.1, "soft {soft:.3} px");
        // No weight in the window: the centre as found.
        let frame = band_in_4_2_0(Point2::new(15.0, 15.0));
        let found =
            refine_centre(&frame, &table, 1, Point2::new(16.0, 16.0), 10.0, 5).expect("band found");
        let far = Refined {
            centre: Point2::new(2.0, 2.0),
            ..found
        };
        assert_eq!(soften(&frame, &table, 1, far, 1.0), far);
    }
}
