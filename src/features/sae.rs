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
        filter_pass(same, opposite, sae.plane_mut(polarity), i, t, self.window)
    }
}

/// The filter's rule on one pixel, for either storage width: tests `t` against the pixel's
/// latest times, records it, writes it into `sae` on a pass.
#[inline(always)]
fn filter_pass<T: Copy + Ord + Into<i64>>(
    same: &mut [T],
    opposite: &[T],
    sae: &mut [T],
    i: usize,
    t: T,
    window: i64,
) -> bool {
    let last = same[i];
    let pass = t.into() > last.into().saturating_add(window) || opposite[i] > last;
    same[i] = t;
    if pass {
        sae[i] = t;
    }
    pass
}

/// The SAE and the filter's latest-event surface of one detector, both polarities, in one
/// storage type `T` (`u32` relative times or `i64` microseconds, see [`DetectorMaps`]).
#[derive(Clone, Debug)]
pub(crate) struct Planes<T> {
    sae: [Vec<T>; 2],
    latest: [Vec<T>; 2],
}

impl<T: Copy + Ord + Default + Into<i64>> Planes<T> {
    fn new(n: usize) -> Self {
        Planes {
            sae: [vec![T::default(); n], vec![T::default(); n]],
            latest: [vec![T::default(); n], vec![T::default(); n]],
        }
    }

    /// The [`RefractoryFilter`] rule at row-major index `i` for an event at (stored) time `t`.
    #[inline(always)]
    pub(crate) fn pass(&mut self, i: usize, t: T, polarity: bool, window: i64) -> bool {
        let [off, on] = &mut self.latest;
        let (same, opposite) = if polarity { (on, off) } else { (off, on) };
        filter_pass(
            same,
            opposite,
            &mut self.sae[usize::from(polarity)],
            i,
            t,
            window,
        )
    }

    /// The SAE plane of `polarity`, row-major.
    #[inline(always)]
    pub(crate) fn plane(&self, polarity: bool) -> &[T] {
        &self.sae[usize::from(polarity)]
    }
}

/// The maps of one event's time, in the width they are held in: `u32` codes with the event's
/// code, or `i64` microseconds with its time.
pub(crate) enum Stamped<'a> {
    /// `u32` codes relative to the origin.
    Narrow(&'a mut Planes<u32>, u32),
    /// `i64` microseconds.
    Wide(&'a mut Planes<i64>, i64),
}

/// The corner detectors' maps (SAE and filter, both polarities), held as `u32` codes — times
/// relative to an origin — while that is exact, and as `i64` microseconds from the first event
/// that would break it on.
///
/// Why: the detectors' cost is dominated by reads of these maps; as `i64` a 346×260 sensor's four
/// planes take 2.9 MB, more than the 2 MiB L2 of this machine class, as `u32` 1.4 MB.
///
/// Exactness: every decision reads the maps only through order comparisons, `SAE > 0` and the
/// filter's `t > t_last + window`. With `t0` the first event that reaches the maps and `W` the
/// window (≥ 0), the origin is `o = t0 − W − 1` if `t0 > W + 1`, else `o = 0`; an event time `t`
/// is coded `t − o`, and the initial time 0 is coded 0. While every event is in
/// `lo ..= o + u32::MAX` with `lo = t0` if `o > 0` (else 0), the coding is exact: it is the
/// identity shifted by `o` on event times (order, ties and `t > t_last + W` preserved), the
/// initial 0 stays below every event (code 0 < `W + 1` ≤ every event's code, as 0 < `t0` ≤ t), and
/// the filter against an untouched pixel (`t > 0 + W`, true for every `t ≥ t0 > W + 1`) agrees
/// with `t − o > W` (⇔ `t ≥ t0`). With `o = 0` the coding is the identity. The first event
/// outside that range (earlier than `lo`, or 2³² µs ≈ 71.6 minutes after the origin), or a
/// negative window, switches the maps to `i64` (decoded exactly) for the rest of the stream.
#[derive(Clone, Debug)]
pub(crate) struct DetectorMaps {
    sensor: SensorSize,
    window: i64,
    narrow: Planes<u32>,
    wide: Option<Planes<i64>>,
    origin: i64,
    /// The exact range of event times for `narrow`; empty (`lo > hi`) before the first event
    /// and once the maps are wide.
    lo: i64,
    hi: i64,
    started: bool,
}

impl DetectorMaps {
    /// Maps for `sensor` and a filter window of `window` µs, every pixel at time 0.
    pub(crate) fn new(sensor: SensorSize, window: i64) -> Self {
        DetectorMaps {
            sensor,
            window,
            narrow: Planes::new(sensor.pixel_count()),
            wide: None,
            origin: 0,
            lo: i64::MAX,
            hi: i64::MIN,
            started: false,
        }
    }

    /// Sets every pixel back to time 0 (and the coding to its initial state).
    pub(crate) fn reset(&mut self) {
        *self = DetectorMaps::new(self.sensor, self.window);
    }

    /// The maps, in their width, for an event at time `t`.
    #[inline(always)]
    pub(crate) fn stamp(&mut self, t: i64) -> Stamped<'_> {
        if t >= self.lo && t <= self.hi {
            return Stamped::Narrow(&mut self.narrow, (t - self.origin) as u32);
        }
        self.stamp_slow(t)
    }

    #[inline(never)]
    fn stamp_slow(&mut self, t: i64) -> Stamped<'_> {
        if self.wide.is_none() && !self.started && self.window >= 0 && t >= 0 {
            self.started = true;
            let w1 = self.window.saturating_add(1);
            self.origin = if t > w1 { t - w1 } else { 0 };
            self.lo = if self.origin > 0 { t } else { 0 };
            self.hi = self.origin.saturating_add(i64::from(u32::MAX));
            if t >= self.lo && t <= self.hi {
                return Stamped::Narrow(&mut self.narrow, (t - self.origin) as u32);
            }
        }
        if self.wide.is_none() {
            let decode = |v: &Vec<u32>| -> Vec<i64> { v.iter().map(|&c| self.decode(c)).collect() };
            let wide = Planes {
                sae: [decode(&self.narrow.sae[0]), decode(&self.narrow.sae[1])],
                latest: [
                    decode(&self.narrow.latest[0]),
                    decode(&self.narrow.latest[1]),
                ],
            };
            self.wide = Some(wide);
            self.narrow = Planes::new(0);
            self.lo = i64::MAX;
            self.hi = i64::MIN;
        }
        Stamped::Wide(self.wide.as_mut().expect("wide maps"), t)
    }

    fn decode(&self, code: u32) -> i64 {
        if code == 0 {
            0
        } else {
            self.origin + i64::from(code)
        }
    }

    /// Whether the maps are held as `i64`.
    pub(crate) fn is_wide(&self) -> bool {
        self.wide.is_some()
    }

    /// The SAE as [`PolaritySurfaces`] (decoded times; a copy).
    pub(crate) fn surfaces(&self) -> PolaritySurfaces {
        let planes = match &self.wide {
            Some(w) => w.sae.clone(),
            None => [
                self.narrow.sae[0].iter().map(|&c| self.decode(c)).collect(),
                self.narrow.sae[1].iter().map(|&c| self.decode(c)).collect(),
            ],
        };
        PolaritySurfaces {
            sensor: self.sensor,
            planes,
        }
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
