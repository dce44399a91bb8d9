//! The scene of paper 000 §4.1: a 10 m × 10 m indoor warehouse (4 m high) with 30 high-contrast
//! planar surfaces — checkerboard panels — whose corners are the landmarks.

use alloc::vec::Vec;

use nalgebra::Vector3;

use crate::rng::SeededRng;

/// Width and depth of the warehouse, m.
pub const ROOM_SIZE: f64 = 10.0;
/// Height of the warehouse, m.
pub const ROOM_HEIGHT: f64 = 4.0;
/// Number of panels.
pub const PANELS: usize = 30;

/// Intensity of the dark checker cells (of a full-white 1.0).
pub const DARK: f64 = 0.12;
/// Intensity of the light checker cells.
pub const LIGHT: f64 = 0.9;

/// A rectangular checkerboard panel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Panel {
    /// Centre, world, m.
    pub center: Vector3<f64>,
    /// Unit vector along the panel's width.
    pub u: Vector3<f64>,
    /// Unit vector along the panel's height.
    pub v: Vector3<f64>,
    /// Unit normal, pointing to the side the texture is on.
    pub normal: Vector3<f64>,
    /// Half the width, m.
    pub half_w: f64,
    /// Half the height, m.
    pub half_h: f64,
    /// Checker cells across and up.
    pub cells: (u8, u8),
}

impl Panel {
    /// Ray parameter and texture intensity where the ray `origin + s·dir` hits the textured
    /// side, if it does (`s > 0`).
    #[inline]
    pub fn hit(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<(f64, f64)> {
        let den = dir.dot(&self.normal);
        if den >= -1e-9 {
            return None; // parallel, or seen from behind
        }
        let s = (self.center - origin).dot(&self.normal) / den;
        if s <= 0.0 {
            return None;
        }
        let q = origin + dir * s - self.center;
        let (a, b) = (q.dot(&self.u), q.dot(&self.v));
        if a.abs() > self.half_w || b.abs() > self.half_h {
            return None;
        }
        let i = libm::floor((a + self.half_w) / (2.0 * self.half_w) * f64::from(self.cells.0));
        let j = libm::floor((b + self.half_h) / (2.0 * self.half_h) * f64::from(self.cells.1));
        let dark = (i as i64 + j as i64) % 2 == 0;
        Some((s, if dark { DARK } else { LIGHT }))
    }

    /// The four outer corners.
    pub fn corners(&self) -> [Vector3<f64>; 4] {
        let (a, b) = (self.u * self.half_w, self.v * self.half_h);
        [
            self.center - a - b,
            self.center + a - b,
            self.center + a + b,
            self.center - a + b,
        ]
    }
}

/// A landmark: a checker corner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Landmark {
    /// World position, m.
    pub position: Vector3<f64>,
    /// The panel it is on.
    pub panel: u16,
}

/// The warehouse: panels and their corners.
#[derive(Clone, Debug, PartialEq)]
pub struct Warehouse {
    /// The 30 panels.
    pub panels: Vec<Panel>,
    /// Every checker corner (cell corners including the panel's outer corners).
    pub landmarks: Vec<Landmark>,
}

impl Warehouse {
    /// The warehouse of `seed`: 24 panels on the walls (6 per wall, random sizes, heights and
    /// spacing) and 6 free-standing panels (4 in the corners facing the centre, 2 near the
    /// middle of two walls), each with 3–5 × 2–4 checker cells.
    pub fn generate(seed: u64) -> Self {
        let mut rng = SeededRng::new(seed ^ 0x5741_5245_484f_5553);
        let mut panels = Vec::with_capacity(PANELS);
        let up = Vector3::z();
        let cells = |rng: &mut SeededRng| (3 + rng.below(3) as u8, 2 + rng.below(3) as u8);
        // Walls: (point on wall, inward normal, direction along the wall).
        let walls = [
            (Vector3::new(0.0, 0.0, 0.0), Vector3::y(), Vector3::x()),
            (
                Vector3::new(ROOM_SIZE, ROOM_SIZE, 0.0),
                -Vector3::y(),
                -Vector3::x(),
            ),
            (
                Vector3::new(0.0, ROOM_SIZE, 0.0),
                Vector3::x(),
                -Vector3::y(),
            ),
            (
                Vector3::new(ROOM_SIZE, 0.0, 0.0),
                -Vector3::x(),
                Vector3::y(),
            ),
        ];
        for (origin, n, along) in walls {
            for k in 0..6 {
                let half_w = 0.35 + 0.3 * rng.unit();
                let half_h = 0.3 + 0.25 * rng.unit();
                let slot = (k as f64 + 0.5) / 6.0 * ROOM_SIZE + (rng.unit() - 0.5) * 0.4;
                let height = 0.8 + 1.8 * rng.unit();
                let center = origin + along * slot + n * 0.02 + up * height;
                // u × v = n for a right-handed texture frame seen from the room.
                let u = up.cross(&n);
                panels.push(Panel {
                    center,
                    u,
                    v: up,
                    normal: n,
                    half_w,
                    half_h,
                    cells: cells(&mut rng),
                });
            }
        }
        let c = Vector3::new(ROOM_SIZE / 2.0, ROOM_SIZE / 2.0, 0.0);
        let free = [
            Vector3::new(1.2, 1.2, 0.0),
            Vector3::new(ROOM_SIZE - 1.2, 1.2, 0.0),
            Vector3::new(ROOM_SIZE - 1.2, ROOM_SIZE - 1.2, 0.0),
            Vector3::new(1.2, ROOM_SIZE - 1.2, 0.0),
            Vector3::new(ROOM_SIZE / 2.0, 0.9, 0.0),
            Vector3::new(ROOM_SIZE / 2.0, ROOM_SIZE - 0.9, 0.0),
        ];
        for f in free {
            let mut n = c - f;
            n.z = 0.0;
            let n = n.normalize();
            let turn = (rng.unit() - 0.5) * 0.6;
            let n = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), turn) * n;
            panels.push(Panel {
                center: f + up * (1.0 + 1.0 * rng.unit()),
                u: up.cross(&n),
                v: up,
                normal: n,
                half_w: 0.4 + 0.2 * rng.unit(),
                half_h: 0.35 + 0.2 * rng.unit(),
                cells: cells(&mut rng),
            });
        }
        let mut landmarks = Vec::new();
        for (pi, p) in panels.iter().enumerate() {
            for i in 0..=p.cells.0 {
                for j in 0..=p.cells.1 {
                    let a = (f64::from(i) / f64::from(p.cells.0) * 2.0 - 1.0) * p.half_w;
                    let b = (f64::from(j) / f64::from(p.cells.1) * 2.0 - 1.0) * p.half_h;
                    landmarks.push(Landmark {
                        position: p.center + p.u * a + p.v * b,
                        panel: pi as u16,
                    });
                }
            }
        }
        Warehouse { panels, landmarks }
    }

    /// Intensity seen along a ray: the nearest panel, else the room (floor 0.3, walls 0.5,
    /// ceiling 0.6), and the distance.
    pub fn shade(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> f64 {
        let (mut best, mut value) = room_hit(origin, dir);
        for p in &self.panels {
            if let Some((s, i)) = p.hit(origin, dir) {
                if s < best {
                    best = s;
                    value = i;
                }
            }
        }
        value
    }

    /// `true` if nothing lies between `from` and the landmark `index` (other panels, or its own
    /// panel seen from behind).
    pub fn visible(&self, from: &Vector3<f64>, index: usize) -> bool {
        let l = &self.landmarks[index];
        let own = &self.panels[usize::from(l.panel)];
        if (from - own.center).dot(&own.normal) <= 0.0 {
            return false;
        }
        let d = l.position - from;
        let dist = d.norm();
        let dir = d / dist;
        self.panels.iter().enumerate().all(|(k, p)| {
            k == usize::from(l.panel) || p.hit(from, &dir).is_none_or(|(s, _)| s >= dist - 1e-6)
        })
    }
}

/// Distance and intensity of the room's surfaces along a ray from inside the room.
pub(crate) fn room_hit(o: &Vector3<f64>, d: &Vector3<f64>) -> (f64, f64) {
    let mut best = (f64::INFINITY, 0.5);
    let mut try_plane = |s: f64, value: f64| {
        if s > 0.0 && s < best.0 {
            best = (s, value);
        }
    };
    if d.z < 0.0 {
        try_plane(-o.z / d.z, 0.3);
    } else if d.z > 0.0 {
        try_plane((ROOM_HEIGHT - o.z) / d.z, 0.6);
    }
    if d.x < 0.0 {
        try_plane(-o.x / d.x, 0.5);
    } else if d.x > 0.0 {
        try_plane((ROOM_SIZE - o.x) / d.x, 0.5);
    }
    if d.y < 0.0 {
        try_plane(-o.y / d.y, 0.5);
    } else if d.y > 0.0 {
        try_plane((ROOM_SIZE - o.y) / d.y, 0.5);
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thirty_panels_inside_the_room_with_visible_corners() {
        let w = Warehouse::generate(0);
        assert_eq!(w.panels.len(), PANELS);
        assert_eq!(w, Warehouse::generate(0));
        for p in &w.panels {
            for c in p.corners() {
                assert!(c.x >= 0.0 && c.x <= ROOM_SIZE && c.y >= 0.0 && c.y <= ROOM_SIZE);
                assert!(c.z > 0.0 && c.z < ROOM_HEIGHT);
            }
            assert!((p.u.cross(&p.v) - p.normal).norm() < 1e-12);
        }
        let centre = Vector3::new(5.0, 5.0, 1.5);
        let seen = (0..w.landmarks.len())
            .filter(|&i| w.visible(&centre, i))
            .count();
        assert!(
            seen > w.landmarks.len() / 2,
            "{seen} of {}",
            w.landmarks.len()
        );
        // A ray at a panel's centre hits it.
        let p = &w.panels[0];
        let o = p.center + p.normal * 2.0;
        assert!(p.hit(&o, &(-p.normal)).is_some());
        assert!(p.hit(&(p.center - p.normal * 2.0), &p.normal).is_none());
    }
}
