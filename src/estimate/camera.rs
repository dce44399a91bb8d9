//! [`PinholeCamera`]: projection of camera-frame points to pixels and back to normalised image
//! coordinates, with OpenCV's radial-tangential distortion (`k1 k2 p1 p2 k3`, the order of ECD
//! `calib.txt`). `no_std`.
//!
//! Camera frame: `x` right, `y` down, `z` along the optical axis (the frame [`NavState`] and
//! [`Pose`](crate::event::Pose) orientations refer to). Estimators work in normalised
//! coordinates `(X/Z, Y/Z)`; observations are undistorted once on arrival.
//!
//! [`NavState`]: super::imu::NavState

use nalgebra::Vector3;

/// Intrinsics, distortion and image size of a pinhole camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeCamera {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// `[k1, k2, p1, p2, k3]`; all zero for an ideal pinhole.
    pub distortion: [f64; 5],
    /// Image width, pixels.
    pub width: u16,
    /// Image height, pixels.
    pub height: u16,
}

impl PinholeCamera {
    /// The simulated DVS of paper 000 §4.1: 240 × 180 pixels, `f = 200` px (62° horizontal
    /// field of view, close to the DAVIS240C of the Event Camera Dataset), no distortion.
    pub const DVS240: PinholeCamera = PinholeCamera {
        fx: 200.0,
        fy: 200.0,
        cx: 119.5,
        cy: 89.5,
        distortion: [0.0; 5],
        width: 240,
        height: 180,
    };

    /// `true` if the distortion coefficients are all zero.
    pub fn is_ideal(&self) -> bool {
        self.distortion.iter().all(|&k| k == 0.0)
    }

    /// Mean focal length: the factor from normalised-coordinate residuals to pixels.
    #[inline]
    pub fn focal(&self) -> f64 {
        0.5 * (self.fx + self.fy)
    }

    /// Applies the distortion model to normalised coordinates.
    #[inline]
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        if self.is_ideal() {
            return (x, y);
        }
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Pixel of a camera-frame point, or `None` if it is not in front of the camera
    /// (`Z ≤ 1 mm`). The pixel may lie outside the image; see [`contains`](Self::contains).
    #[inline]
    pub fn project(&self, pc: &Vector3<f64>) -> Option<(f64, f64)> {
        if pc.z.is_nan() || pc.z <= 1e-3 {
            return None;
        }
        let (x, y) = self.distort(pc.x / pc.z, pc.y / pc.z);
        Some((self.fx * x + self.cx, self.fy * y + self.cy))
    }

    /// `true` if the pixel lies on the image with `margin` pixels to spare.
    #[inline]
    pub fn contains(&self, u: f64, v: f64, margin: f64) -> bool {
        u >= margin
            && v >= margin
            && u <= f64::from(self.width) - 1.0 - margin
            && v <= f64::from(self.height) - 1.0 - margin
    }

    /// Normalised, undistorted coordinates of a pixel (fixed-point inversion of the distortion,
    /// 20 iterations: sub-millipixel for the ECD lens).
    pub fn normalize(&self, u: f64, v: f64) -> (f64, f64) {
        let xd = (u - self.cx) / self.fx;
        let yd = (v - self.cy) / self.fy;
        if self.is_ideal() {
            return (xd, yd);
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let (dx, dy) = self.distort(x, y);
            x += xd - dx;
            y += yd - dy;
        }
        (x, y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_and_normalize_invert_each_other_with_distortion() {
        let cam = PinholeCamera {
            distortion: [-0.368, 0.151, -0.0003, -0.00076, 0.0],
            ..PinholeCamera::DVS240
        };
        for &(x, y, z) in &[(0.3, -0.2, 1.0), (-1.0, 0.4, 3.0), (0.0, 0.0, 2.0)] {
            let p = Vector3::new(x, y, z);
            let (u, v) = cam.project(&p).unwrap();
            let (nx, ny) = cam.normalize(u, v);
            assert!((nx - x / z).abs() < 1e-6 && (ny - y / z).abs() < 1e-6);
        }
        assert!(cam.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
        assert!(PinholeCamera::DVS240.contains(0.0, 0.0, 0.0));
        assert!(!PinholeCamera::DVS240.contains(239.5, 10.0, 0.0));
    }
}
