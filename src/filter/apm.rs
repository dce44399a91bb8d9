//! Attention Priority Map (APM, paper 002 §IV-C, Eq. 1): regions that triggered more events over
//! the last `n^A` events attract attention; only events there go on to clustering.
//!
//! **Minimal implementation for the IM pipeline (issue 8).** Another branch builds the full
//! `filter::apm`; this file follows the same interface the IM pipeline uses —
//! [`Apm::new`]`(sensor, ApmParams)`, [`Apm::attend`]`(&event) -> bool` and the [`Stage`] filter —
//! so that the two can be reconciled by keeping that interface.
//!
//! With each event at `x = (u, v)` the map is raised over the `l`-sized window around it
//! (Eq. 1): `Ω_ij += l − D(x, y) + 1` for `i ∈ [u − (l−1)/2, u + (l−1)/2]`,
//! `j ∈ [v − (l−1)/2, v + (l−1)/2]` (`D` the Manhattan distance; the window is clipped at the
//! sensor's edges). Only the last `n^A` events count: when an event leaves the buffer `B^A` its
//! contribution is subtracted the same way. The map is normalised by its maximum (`Ω / max Ω ∈
//! [0, 1]`), and an event attracts attention if, after its own update and the eviction,
//! `Ω(u, v) / max Ω ≥ ω`.
//!
//! Ω is kept in integers (exact). Its maximum is maintained exactly without scanning the map: Ω
//! is cut into 4×4 tiles, each with its maximum, and a histogram of the tile maxima gives the
//! global one. An event's window touches at most 3×3 tiles (for `l ≤ 9`; `⌈(l + 3)/4⌉²` in
//! general): only their maxima are recomputed (16 contiguous-by-row cells each) and moved
//! between histogram bins, and the global maximum only moves down past empty bins.

use alloc::collections::VecDeque;
use alloc::vec;
use alloc::vec::Vec;

use crate::event::{Event, SensorSize};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// Parameters of [`Apm`] (paper 002 Table 2: `l`, `n^A`, `ω`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ApmParams {
    /// Window size `l` in pixels (the window spans `(l − 1)/2` on each side). Spec name `l`;
    /// default 9; Table 2 search space [5, 40]. Must be in 1..=255.
    pub window: u16,
    /// Buffer size `n^A`: events that make up the map. Spec name `n`; default 300; Table 2
    /// [50, 500]. Must be ≥ 1.
    pub buffer: usize,
    /// Attention threshold `ω` on the normalised map. Spec name `omega`; default 0.35; Table 2
    /// [0, 1]. Must be in [0, 1].
    pub threshold: f64,
}

impl Default for ApmParams {
    fn default() -> Self {
        ApmParams {
            window: 9,
            buffer: 300,
            threshold: 0.35,
        }
    }
}

impl ApmParams {
    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(1..=255).contains(&self.window) {
            return Err(ParamError::new("apm", "l", self.window, "1..=255"));
        }
        if self.buffer == 0 || self.buffer > 1 << 20 {
            return Err(ParamError::new("apm", "n", self.buffer, "1..=1048576"));
        }
        if !(0.0..=1.0).contains(&self.threshold) {
            return Err(ParamError::new("apm", "omega", self.threshold, "[0, 1]"));
        }
        Ok(())
    }
}

/// The attention priority map (spec name `apm`); as a stage, a filter keeping the events that
/// attract attention. See the [module docs](self).
#[derive(Clone, Debug)]
pub struct Apm {
    params: ApmParams,
    sensor: SensorSize,
    /// Ω, row-major with rows padded to a multiple of 4 cells (padding stays 0).
    omega: Vec<u32>,
    /// Padded row length.
    stride: usize,
    /// Maximum of each 4×4 tile, row-major by tile.
    tile_max: Vec<u32>,
    /// Tiles per tile row.
    tiles_x: usize,
    /// `hist[v]`: number of tiles whose maximum is `v`.
    hist: Vec<u32>,
    max: u32,
    buffer: VecDeque<(u16, u16)>,
    stats: StageStats,
}

impl Apm {
    /// A map for `sensor`; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: ApmParams) -> Result<Self, ParamError> {
        params.validate()?;
        let peak = params.buffer * (usize::from(params.window) + 1);
        let stride = usize::from(sensor.width()).div_ceil(4) * 4;
        let rows = usize::from(sensor.height()).div_ceil(4) * 4;
        let tiles_x = stride / 4;
        let tiles = tiles_x * (rows / 4);
        let mut hist = vec![0u32; peak + 1];
        hist[0] = tiles as u32;
        Ok(Apm {
            params,
            sensor,
            omega: vec![0; stride * rows],
            stride,
            tile_max: vec![0; tiles],
            tiles_x,
            hist,
            max: 0,
            buffer: VecDeque::with_capacity(params.buffer + 1),
            stats: StageStats::default(),
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> ApmParams {
        self.params
    }

    /// `Ω(x, y)` normalised by the map's maximum (0 where the map is empty or off the sensor).
    pub fn priority(&self, x: u16, y: u16) -> f64 {
        if !self.sensor.contains(x, y) || self.max == 0 {
            return 0.0;
        }
        f64::from(self.omega[self.cell(x, y)]) / f64::from(self.max)
    }

    #[inline]
    fn cell(&self, x: u16, y: u16) -> usize {
        usize::from(y) * self.stride + usize::from(x)
    }

    /// The largest value of Ω (integer units of Eq. 1).
    pub fn max(&self) -> u32 {
        self.max
    }

    fn apply(&mut self, x: u16, y: u16, add: bool) {
        let l = i32::from(self.params.window);
        let half = (l - 1) / 2;
        let (w, h) = (
            i32::from(self.sensor.width()),
            i32::from(self.sensor.height()),
        );
        let (u, v) = (i32::from(x), i32::from(y));
        let (x0, x1) = ((u - half).max(0), (u + half).min(w - 1));
        let (y0, y1) = ((v - half).max(0), (v + half).min(h - 1));
        // Row weights at dy = 0 for the clipped columns: l + 1 − |dx|.
        let mut base = [0u32; 256];
        let cols = (x1 - x0 + 1) as usize;
        for (k, b) in base[..cols].iter_mut().enumerate() {
            *b = (l + 1 - (x0 + k as i32 - u).abs()) as u32;
        }
        let weights = &base[..cols];
        for j in y0..=y1 {
            let dy = (j - v).unsigned_abs();
            let start = j as usize * self.stride + x0 as usize;
            let cells = &mut self.omega[start..start + cols];
            if add {
                for (c, &b) in cells.iter_mut().zip(weights) {
                    *c += b - dy;
                }
            } else {
                for (c, &b) in cells.iter_mut().zip(weights) {
                    *c -= b - dy;
                }
            }
        }
        // The touched tiles' maxima, and the histogram of tile maxima.
        for ty in (y0 / 4) as usize..=(y1 / 4) as usize {
            for tx in (x0 / 4) as usize..=(x1 / 4) as usize {
                let mut m = [0u32; 4];
                for r in 0..4 {
                    let start = (ty * 4 + r) * self.stride + tx * 4;
                    let row: &[u32; 4] = self.omega[start..start + 4].try_into().expect("4");
                    for (mk, &c) in m.iter_mut().zip(row) {
                        *mk = (*mk).max(c);
                    }
                }
                let new = m[0].max(m[1]).max(m[2].max(m[3]));
                let t = ty * self.tiles_x + tx;
                let old = self.tile_max[t];
                if new != old {
                    self.tile_max[t] = new;
                    self.hist[old as usize] -= 1;
                    self.hist[new as usize] += 1;
                    self.max = self.max.max(new);
                }
            }
        }
        while self.max > 0 && self.hist[self.max as usize] == 0 {
            self.max -= 1;
        }
    }

    /// Adds `e` to the map (evicting the oldest of the last `n^A` events) and tells whether it
    /// attracts attention. Events off the sensor touch nothing and do not.
    pub fn attend(&mut self, e: &Event) -> bool {
        if !self.sensor.contains(e.x, e.y) {
            return false;
        }
        self.apply(e.x, e.y, true);
        self.buffer.push_back((e.x, e.y));
        if self.buffer.len() > self.params.buffer
            && let Some((ox, oy)) = self.buffer.pop_front()
        {
            self.apply(ox, oy, false);
        }
        let value = f64::from(self.omega[self.cell(e.x, e.y)]);
        value >= self.params.threshold * f64::from(self.max)
    }
}

impl Stage for Apm {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        let before = out.len();
        for e in input {
            if self.attend(e) {
                out.push(*e);
            }
        }
        let kept = (out.len() - before) as u64;
        self.stats.items_in += input.len() as u64;
        self.stats.items_out += kept;
        self.stats.filtered += input.len() as u64 - kept;
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "apm"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;

    fn ev(t: i64, x: u16, y: u16) -> Event {
        Event::new(Timestamp(t), x, y, true)
    }

    #[test]
    fn equation_1_weights_and_eviction() {
        let sensor = SensorSize::new(20, 20).unwrap();
        let params = ApmParams {
            window: 5,
            buffer: 2,
            threshold: 0.0,
        };
        let mut apm = Apm::new(sensor, params).unwrap();
        apm.attend(&ev(0, 10, 10));
        // Centre: l − 0 + 1 = 6; (±1, 0): 5; (±2, ±2): 6 − 4 = 2; outside the window: 0.
        assert_eq!(apm.max(), 6);
        assert_eq!(apm.omega[apm.cell(10, 10)], 6);
        assert_eq!(apm.omega[apm.cell(11, 10)], 5);
        assert_eq!(apm.omega[apm.cell(12, 12)], 2);
        assert_eq!(apm.omega[apm.cell(13, 10)], 0);
        apm.attend(&ev(1, 11, 10));
        assert_eq!(apm.max(), 11);
        // A third event evicts the first: its contribution is gone.
        apm.attend(&ev(2, 0, 0));
        assert_eq!(apm.omega[apm.cell(10, 10)], 5);
        assert_eq!(apm.max(), 6);
        assert_eq!(apm.omega.iter().map(|&v| u64::from(v)).sum::<u64>(), {
            // Two windows' worth remain: (11,10) full, (0,0) clipped to its 3×3 quadrant.
            let full: u64 = (-2i32..=2)
                .flat_map(|dy| (-2i32..=2).map(move |dx| (6 - dx.abs() - dy.abs()) as u64))
                .sum();
            let clipped: u64 = (0i32..=2)
                .flat_map(|dy| (0i32..=2).map(move |dx| (6 - dx - dy) as u64))
                .sum();
            full + clipped
        });
    }

    #[test]
    fn the_maximum_is_always_the_maps() {
        let sensor = SensorSize::new(40, 30).unwrap();
        let params = ApmParams {
            window: 7,
            buffer: 25,
            threshold: 0.5,
        };
        let mut apm = Apm::new(sensor, params).unwrap();
        let mut rng = crate::rng::SeededRng::new(2);
        for k in 0..5_000 {
            // Bursts in one place, then scattered: the maximum rises and collapses.
            let (x, y) = if (k / 400) % 2 == 0 {
                (20 + rng.below(3) as u16, 15 + rng.below(3) as u16)
            } else {
                (rng.below(40) as u16, rng.below(30) as u16)
            };
            apm.attend(&ev(k, x, y));
            assert_eq!(apm.max(), *apm.omega.iter().max().unwrap(), "event {k}");
        }
    }

    #[test]
    fn dense_regions_attract_attention_and_isolated_events_do_not() {
        let sensor = SensorSize::new(64, 64).unwrap();
        let mut apm = Apm::new(sensor, ApmParams::default()).unwrap();
        let mut t = 0;
        for k in 0..200u16 {
            apm.attend(&ev(t, 30 + k % 3, 30 + (k / 3) % 3));
            t += 1;
        }
        assert!(apm.attend(&ev(t, 31, 31)));
        assert!(!apm.attend(&ev(t + 1, 5, 5)));
        assert!(apm.priority(31, 31) > 0.9);
    }
}
