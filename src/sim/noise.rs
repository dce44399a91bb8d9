//! Noise injected into a real or synthetic stream, every event labelled signal or noise, so
//! that denoisers can be judged against known truth
//! ([`metrics::denoise`](crate::metrics::denoise)): background activity (Poisson per pixel at a
//! given rate, [`add_background_activity`]) and hot pixels ([`add_hot_pixels`]). The two
//! compose: add hot pixels to the output of the first, or background activity to a labelled
//! stream with [`add_background_activity_to`].
//!
//! A real recording already contains the sensor's own noise; injected into it, that noise is
//! labelled signal. Scores against such labels measure how a filter treats the *added* noise and
//! everything else, which is what a comparison between filters needs.

use alloc::vec::Vec;

use crate::event::{Event, SensorSize, TimeDelta, Timestamp};
use crate::rng::SeededRng;

/// An event and whether it is injected noise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Labelled {
    /// The event.
    pub event: Event,
    /// `true` if it was injected as noise.
    pub noise: bool,
}

/// `signal` with every event labelled signal.
pub fn label_signal(signal: &[Event]) -> Vec<Labelled> {
    signal
        .iter()
        .map(|&event| Labelled {
            event,
            noise: false,
        })
        .collect()
}

/// Adds background-activity noise to `signal` (time-sorted): every pixel of `sensor` fires as an
/// independent Poisson process of `rate_hz` events per second (random polarity), over
/// `[start, start + duration)`. Equivalently, and how it is drawn: one Poisson process of rate
/// `rate_hz · pixels` whose events land on uniformly random pixels. The result is sorted by
/// time; at equal times signal comes before noise.
pub fn add_background_activity(
    signal: &[Event],
    sensor: SensorSize,
    rate_hz: f64,
    start: Timestamp,
    duration: TimeDelta,
    seed: u64,
) -> Vec<Labelled> {
    add_background_activity_to(
        &label_signal(signal),
        sensor,
        rate_hz,
        start,
        duration,
        seed,
    )
}

/// [`add_background_activity`] on a stream that is already labelled (for example one that
/// already carries hot pixels): its labels are kept, the new events are labelled noise, and at
/// equal times the existing events come first.
pub fn add_background_activity_to(
    stream: &[Labelled],
    sensor: SensorSize,
    rate_hz: f64,
    start: Timestamp,
    duration: TimeDelta,
    seed: u64,
) -> Vec<Labelled> {
    let mut rng = SeededRng::new(seed);
    let total_rate = rate_hz * sensor.pixel_count() as f64;
    let mut noise = Vec::new();
    if total_rate > 0.0 {
        let end_s = duration.as_secs_f64();
        let mut t = rng.exponential(total_rate);
        while t < end_s {
            let p = rng.below(sensor.pixel_count() as u64) as usize;
            let x = (p % usize::from(sensor.width())) as u16;
            let y = (p / usize::from(sensor.width())) as u16;
            let us = (t * 1e6) as i64;
            noise.push(Event::new(start + TimeDelta(us), x, y, rng.chance(0.5)));
            t += rng.exponential(total_rate);
        }
    }
    merge(stream, &noise)
}

/// Hot pixels injected by [`add_hot_pixels`]: where they are.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HotPixels {
    /// The stream with the hot pixels' events merged in, labelled noise.
    pub stream: Vec<Labelled>,
    /// The hot pixels, in the order they were drawn (distinct).
    pub pixels: Vec<(u16, u16)>,
}

/// Adds `count` hot pixels to `stream` (time-sorted): distinct pixels drawn uniformly from
/// `sensor`, each firing as an independent Poisson process of `rate_hz` events per second
/// (random polarity) over `[start, start + duration)` — the way a leaky pixel fires whatever the
/// scene does, hundreds to thousands of times a second. `count` is capped at the sensor's pixel
/// count. The new events are labelled noise; at equal times existing events come first.
pub fn add_hot_pixels(
    stream: &[Labelled],
    sensor: SensorSize,
    count: usize,
    rate_hz: f64,
    start: Timestamp,
    duration: TimeDelta,
    seed: u64,
) -> HotPixels {
    let mut rng = SeededRng::new(seed);
    let n = sensor.pixel_count();
    let count = count.min(n);
    // Distinct pixels: a partial Fisher–Yates shuffle over the pixel indices.
    let mut order: Vec<u32> = (0..n as u32).collect();
    for i in 0..count {
        let j = i + rng.below((n - i) as u64) as usize;
        order.swap(i, j);
    }
    let w = usize::from(sensor.width());
    let pixels: Vec<(u16, u16)> = order[..count]
        .iter()
        .map(|&p| ((p as usize % w) as u16, (p as usize / w) as u16))
        .collect();
    let mut noise = Vec::new();
    if rate_hz > 0.0 {
        let end_s = duration.as_secs_f64();
        for &(x, y) in &pixels {
            let mut t = rng.exponential(rate_hz);
            while t < end_s {
                let us = (t * 1e6) as i64;
                noise.push(Event::new(start + TimeDelta(us), x, y, rng.chance(0.5)));
                t += rng.exponential(rate_hz);
            }
        }
    }
    // Stable: at equal times, hot pixels stay in the order they were drawn.
    noise.sort_by_key(|e| e.t);
    HotPixels {
        stream: merge(stream, &noise),
        pixels,
    }
}

/// Merges time-sorted `noise` into time-sorted `stream`, `stream` first at equal times.
fn merge(stream: &[Labelled], noise: &[Event]) -> Vec<Labelled> {
    let mut out = Vec::with_capacity(stream.len() + noise.len());
    let (mut i, mut j) = (0, 0);
    while i < stream.len() || j < noise.len() {
        let take_stream = j == noise.len() || (i < stream.len() && stream[i].event.t <= noise[j].t);
        if take_stream {
            out.push(stream[i]);
            i += 1;
        } else {
            out.push(Labelled {
                event: noise[j],
                noise: true,
            });
            j += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn injects_the_requested_rate_sorted_and_labelled() {
        let sensor = SensorSize::new(100, 50).unwrap();
        let signal = [
            Event::new(Timestamp(10), 1, 1, true),
            Event::new(Timestamp(500_000), 2, 2, false),
        ];
        let out = add_background_activity(
            &signal,
            sensor,
            5.0,
            Timestamp(0),
            TimeDelta::from_secs(2),
            9,
        );
        let noise = out.iter().filter(|l| l.noise).count();
        // Expected 5 Hz × 5000 px × 2 s = 50 000, Poisson sd ≈ 224.
        assert!((49_000..51_000).contains(&noise), "{noise}");
        assert_eq!(out.len() - noise, 2);
        assert!(out.windows(2).all(|p| p[0].event.t <= p[1].event.t));
        assert!(out.iter().all(|l| sensor.contains(l.event.x, l.event.y)));
        assert_eq!(
            out,
            add_background_activity(
                &signal,
                sensor,
                5.0,
                Timestamp(0),
                TimeDelta::from_secs(2),
                9
            )
        );
    }

    #[test]
    fn hot_pixels_fire_at_their_rate_on_distinct_pixels() {
        let sensor = SensorSize::new(40, 30).unwrap();
        let signal = add_background_activity(
            &[Event::new(Timestamp(7), 3, 3, true)],
            sensor,
            1.0,
            Timestamp(0),
            TimeDelta::from_secs(1),
            3,
        );
        let hot = add_hot_pixels(
            &signal,
            sensor,
            12,
            500.0,
            Timestamp(0),
            TimeDelta::from_secs(2),
            4,
        );
        let mut distinct = hot.pixels.clone();
        distinct.sort_unstable();
        distinct.dedup();
        assert_eq!(distinct.len(), 12);
        let added = hot.stream.len() - signal.len();
        // Expected 12 × 500 Hz × 2 s = 12 000, Poisson sd ≈ 110.
        assert!((11_500..12_500).contains(&added), "{added}");
        assert!(hot.stream.windows(2).all(|p| p[0].event.t <= p[1].event.t));
        // The original labels survive; every added event is noise on a hot pixel.
        assert_eq!(hot.stream.iter().filter(|l| !l.noise).count(), 1);
        let on_hot = hot
            .stream
            .iter()
            .filter(|l| hot.pixels.contains(&(l.event.x, l.event.y)))
            .count();
        assert!(on_hot >= added);
        let all = add_hot_pixels(&[], sensor, 5000, 0.0, Timestamp(0), TimeDelta(1), 1);
        assert_eq!(all.pixels.len(), sensor.pixel_count());
        assert!(all.stream.is_empty());
    }
}
