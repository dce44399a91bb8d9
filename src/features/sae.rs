//! Surfaces of Active Events (SAE): per pixel and per polarity, the timestamp of the latest event
//! (Benosman et al. 2013), sized from the sensor.
//!
//! The corner detectors keep two of these: the surface proper, written only for events that pass
//! their 50 ms filter, and the filter's own "latest event" surface, written for every event that
//! reaches the filter (see [`fa_harris`](super::fa_harris)). Both start at 0, as in the reference
//! implementations, so an untouched pixel looks like an event at time 0.
//!
//! Layout: row-major (`y · width + x`), one plane per polarity, `i64` microseconds.

use alloc::vec;
use alloc::vec::Vec;

use crate::event::{SensorSize, Timestamp};

/// Per-polarity timestamp maps of one sensor. See the [module docs](self).
#[derive(Clone, Debug)]
pub struct PolaritySurfaces {
    sensor: SensorSize,
    /// `planes[p]` for polarity `p` (0 = OFF, 1 = ON), `width · height` each.
    planes: [Vec<i64>; 2],
}

impl PolaritySurfaces {
    /// Surfaces for `sensor`, every pixel at time 0.
    pub fn new(sensor: SensorSize) -> Self {
        let n = sensor.pixel_count();
        PolaritySurfaces {
            sensor,
            planes: [vec![0; n], vec![0; n]],
        }
    }

    /// The sensor the surfaces cover.
    pub fn sensor(&self) -> SensorSize {
        self.sensor
    }

    /// Sets every pixel back to time 0.
    pub fn reset(&mut self) {
        for p in &mut self.planes {
            p.fill(0);
        }
    }

    /// Row length of a plane (the sensor width).
    #[inline]
    pub fn stride(&self) -> usize {
        usize::from(self.sensor.width())
    }

    /// The plane of `polarity` as a row-major slice.
    #[inline]
    pub fn plane(&self, polarity: bool) -> &[i64] {
        &self.planes[usize::from(polarity)]
    }

    /// The plane of `polarity`, mutable.
    #[inline]
    pub fn plane_mut(&mut self, polarity: bool) -> &mut [i64] {
        &mut self.planes[usize::from(polarity)]
    }

    /// Both planes, mutable: `(polarity, opposite)`.
    #[inline]
    pub fn planes_mut(&mut self, polarity: bool) -> (&mut [i64], &mut [i64]) {
        let [off, on] = &mut self.planes;
        if polarity { (on, off) } else { (off, on) }
    }

    /// The time at `(x, y)` for `polarity`; `None` off the sensor.
    pub fn get(&self, polarity: bool, x: u16, y: u16) -> Option<Timestamp> {
        self.sensor
            .contains(x, y)
            .then(|| Timestamp(self.plane(polarity)[self.sensor.index(x, y)]))
    }

    /// Writes `t` at `(x, y)` for `polarity`; ignored off the sensor.
    pub fn set(&mut self, polarity: bool, x: u16, y: u16, t: Timestamp) {
        if self.sensor.contains(x, y) {
            let i = self.sensor.index(x, y);
            self.plane_mut(polarity)[i] = t.0;
        }
    }
}

/// The 50 ms same-polarity filter that FA-Harris and Arc* put in front of their SAE (both
/// references: `filter_threshold_ = 0.050` s).
///
/// An event passes if `t > t_last_same + window` (strictly) or `t_last_opposite > t_last_same`;
/// `t_last_same` is updated to `t` for every event that reaches the filter; the SAE of the
/// event's polarity is written with `t` only for passing events. All maps start at 0.
#[derive(Clone, Debug)]
pub struct RefractoryFilter {
    latest: PolaritySurfaces,
    window: i64,
}

impl RefractoryFilter {
    /// The filter for `sensor` with a window of `window_us` microseconds.
    pub fn new(sensor: SensorSize, window_us: i64) -> Self {
        RefractoryFilter {
            latest: PolaritySurfaces::new(sensor),
            window: window_us,
        }
    }

    /// Forgets all history.
    pub fn reset(&mut self) {
        self.latest.reset();
    }

    /// Tests the event at row-major index `i` (on the sensor), records its time, and on a pass
    /// writes it into `sae`'s plane of its polarity.
    #[inline(always)]
    pub fn pass(&mut self, i: usize, t: i64, polarity: bool, sae: &mut PolaritySurfaces) -> bool {
        let (same, opposite) = self.latest.planes_mut(polarity);
        let last = same[i];
        let pass = t > last.saturating_add(self.window) || opposite[i] > last;
        same[i] = t;
        if pass {
            sae.plane_mut(polarity)[i] = t;
        }
        pass
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn get_set_and_bounds() {
        let mut s = PolaritySurfaces::new(SensorSize::new(5, 3).unwrap());
        assert_eq!(s.get(true, 4, 2), Some(Timestamp(0)));
        s.set(true, 4, 2, Timestamp(7));
        s.set(true, 5, 2, Timestamp(9)); // off the sensor: ignored
        assert_eq!(s.get(true, 4, 2), Some(Timestamp(7)));
        assert_eq!(s.get(false, 4, 2), Some(Timestamp(0)));
        assert_eq!(s.get(true, 5, 0), None);
        assert_eq!(s.plane(true)[2 * 5 + 4], 7);
        s.reset();
        assert_eq!(s.get(true, 4, 2), Some(Timestamp(0)));
    }

    #[test]
    fn refractory_filter_semantics() {
        let sensor = SensorSize::new(4, 4).unwrap();
        let mut sae = PolaritySurfaces::new(sensor);
        let mut f = RefractoryFilter::new(sensor, 50_000);
        // Fresh pixel: the map is 0, so t must exceed 50 ms.
        assert!(!f.pass(0, 50_000, true, &mut sae));
        assert_eq!(
            sae.plane(true)[0],
            0,
            "a blocked event does not write the SAE"
        );
        // t_last is now 50 000: the next must be > 100 000.
        assert!(!f.pass(0, 100_000, true, &mut sae));
        assert!(f.pass(0, 150_001, true, &mut sae));
        assert_eq!(sae.plane(true)[0], 150_001);
        // Opposite polarity newer than the last same-polarity event: passes at once.
        assert!(f.pass(0, 150_002, false, &mut sae)); // OFF: 150 002 > 0 + 50 000
        assert!(f.pass(0, 150_003, true, &mut sae)); // ON: t_last_off 150 002 > t_last_on 150 001
        assert!(!f.pass(0, 150_004, true, &mut sae)); // ON again: blocked
        assert_eq!(sae.plane(true)[0], 150_003);
    }
}
