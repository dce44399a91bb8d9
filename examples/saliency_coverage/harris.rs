//! A small reference Harris corner detector on accumulated event images, for judging samplers:
//! which corners of the full stream's image are still found in the image of the kept events.
//!
//! - Image: events per pixel over a window (both polarities).
//! - Response: Gaussian pre-smoothing σ_d = 1 px, central-difference gradients, structure tensor
//!   smoothed with σ_i = 1.5 px, `R = det M − 0.04 (tr M)²` (Harris & Stephens 1988).
//! - Corners: 3 × 3 local maxima of `R` above `QUALITY · max R` (OpenCV's "quality level"),
//!   at least `BORDER` px from the image edge, taken strongest first at least `MIN_DISTANCE` px
//!   apart.
//!
//! `scripts/saliency_coverage.py` implements the same detector in numpy and checks it against
//! this one, and repeats the measurement with OpenCV's good-features-to-track (via dv-processing).

/// Corners weaker than this fraction of the strongest response are not corners.
pub const QUALITY: f64 = 0.01;
/// Smallest distance between two reported corners, pixels.
pub const MIN_DISTANCE: f64 = 5.0;
/// Corners this close to the image edge are ignored, pixels.
pub const BORDER: usize = 4;
/// A reference corner counts as found within this distance, pixels (Chebyshev for
/// [`found`], Euclidean for [`matched`]).
pub const TOLERANCE: usize = 3;

/// A single-channel image, row-major.
#[derive(Clone, Debug)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f64>,
}

impl Image {
    pub fn zeros(width: usize, height: usize) -> Self {
        Image {
            width,
            height,
            data: vec![0.0; width * height],
        }
    }

    fn at(&self, x: usize, y: usize) -> f64 {
        self.data[y * self.width + x]
    }
}

fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-((i * i) as f64) / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    k.into_iter().map(|v| v / sum).collect()
}

/// Separable Gaussian blur, borders replicated.
pub fn blur(img: &Image, sigma: f64) -> Image {
    let k = gaussian_kernel(sigma);
    let r = (k.len() / 2) as i64;
    let (w, h) = (img.width as i64, img.height as i64);
    let mut tmp = Image::zeros(img.width, img.height);
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let xx = (x + i as i64 - r).clamp(0, w - 1);
                s += kv * img.at(xx as usize, y as usize);
            }
            tmp.data[(y * w + x) as usize] = s;
        }
    }
    let mut out = Image::zeros(img.width, img.height);
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let yy = (y + i as i64 - r).clamp(0, h - 1);
                s += kv * tmp.at(x as usize, yy as usize);
            }
            out.data[(y * w + x) as usize] = s;
        }
    }
    out
}

/// The Harris response of `img`.
pub fn response(img: &Image) -> Image {
    let smooth = blur(img, 1.0);
    let (w, h) = (img.width, img.height);
    let (mut xx, mut yy, mut xy) = (Image::zeros(w, h), Image::zeros(w, h), Image::zeros(w, h));
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let gx = (smooth.at(x + 1, y) - smooth.at(x - 1, y)) / 2.0;
            let gy = (smooth.at(x, y + 1) - smooth.at(x, y - 1)) / 2.0;
            let i = y * w + x;
            xx.data[i] = gx * gx;
            yy.data[i] = gy * gy;
            xy.data[i] = gx * gy;
        }
    }
    let (a, b, c) = (blur(&xx, 1.5), blur(&yy, 1.5), blur(&xy, 1.5));
    let mut r = Image::zeros(w, h);
    for i in 0..w * h {
        let (a, b, c) = (a.data[i], b.data[i], c.data[i]);
        r.data[i] = a * b - c * c - 0.04 * (a + b) * (a + b);
    }
    r
}

fn max_of(r: &Image) -> f64 {
    r.data.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// Corners of a response map, strongest first.
pub fn corners(r: &Image) -> Vec<(usize, usize)> {
    let (w, h) = (r.width, r.height);
    let threshold = QUALITY * max_of(r);
    if threshold <= 0.0 || w <= 2 * BORDER || h <= 2 * BORDER {
        return Vec::new();
    }
    let mut candidates = Vec::new();
    for y in BORDER..h - BORDER {
        for x in BORDER..w - BORDER {
            let v = r.at(x, y);
            if v <= threshold {
                continue;
            }
            let is_max = (y - 1..=y + 1).all(|yy| (x - 1..=x + 1).all(|xx| r.at(xx, yy) <= v));
            if is_max {
                candidates.push((v, x, y));
            }
        }
    }
    candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut out: Vec<(usize, usize)> = Vec::new();
    for (_, x, y) in candidates {
        let far = out.iter().all(|&(px, py)| {
            let (dx, dy) = (px as f64 - x as f64, py as f64 - y as f64);
            dx * dx + dy * dy >= MIN_DISTANCE * MIN_DISTANCE
        });
        if far {
            out.push((x, y));
        }
    }
    out
}

/// How many `reference` corners are still *detectable* in the response `r` of the sampled
/// image: `R` reaches `QUALITY · max R` within `TOLERANCE` px (the detector would fire there,
/// before its non-maximum and minimum-distance pruning).
pub fn found(reference: &[(usize, usize)], r: &Image) -> usize {
    let threshold = QUALITY * max_of(r);
    if threshold <= 0.0 {
        return 0;
    }
    reference
        .iter()
        .filter(|&&(x, y)| {
            let (x0, x1) = (
                x.saturating_sub(TOLERANCE),
                (x + TOLERANCE).min(r.width - 1),
            );
            let (y0, y1) = (
                y.saturating_sub(TOLERANCE),
                (y + TOLERANCE).min(r.height - 1),
            );
            (y0..=y1).any(|yy| (x0..=x1).any(|xx| r.at(xx, yy) >= threshold))
        })
        .count()
}

/// How many `reference` corners have a `detected` corner within `TOLERANCE` px (Euclidean):
/// the strict reading, which also counts the detector's own instability under resampling.
pub fn matched(reference: &[(usize, usize)], detected: &[(usize, usize)]) -> usize {
    let tol = (TOLERANCE * TOLERANCE) as f64;
    reference
        .iter()
        .filter(|&&(x, y)| {
            detected.iter().any(|&(dx, dy)| {
                let (a, b) = (dx as f64 - x as f64, dy as f64 - y as f64);
                a * a + b * b <= tol
            })
        })
        .count()
}
