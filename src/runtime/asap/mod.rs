//! Adaptive batching between a source and a stage: packets sized — and, under overload, events
//! thinned — from the processing time the runtime measures itself.
//!
//! Paper 002 (§III, Algorithm 1 line 10) feeds its intrusion-monitoring pipeline through ASAP
//! (Tapia, Gómez Eguíluz, Martínez-de Dios, Ollero, ICRA 2020 workshop), which sizes event
//! packets from processing-time feedback and thins events when processing would overflow.
//! [`BatchMode`] offers:
//!
//! - **`Time`**: a packet holds the events with `t < t_first + period` (half-open); the first event
//!   at or beyond closes it and opens the next. (ASAP's reference code also takes that boundary
//!   event into the closing packet; the half-open form makes packets of consecutive periods
//!   disjoint in time.) No thinning.
//! - **`Size`**: a packet closes at exactly `n` events. No thinning.
//! - **`Asap`**: the published AUTO scheme. After each packet, the processing time `t` (seconds,
//!   clamped to `[t_min, t_max]`) sets the next packet's size
//!   `s = clamp(A·atan(κ·ln t) + B, s_min, s_max)` with `A = (s_max − s_min) /
//!   (atan(κ ln t_max) − atan(κ ln t_min))` and `B = s_max − A·atan(κ ln t_max)`, and an upper
//!   bound on the keep probability `γ_max = g_max − (t − t_min)/(t_max − t_min)·(g_max − g_min)`.
//!   γ is interpolated between `γ_max` (input rate at its tracked minimum) and `g_min` (at its
//!   tracked maximum); each event is kept with probability γ; a packet closes when it holds `s`
//!   kept events. Defaults `t_min` = 1 ms, `t_max` = 9 ms, `s_min` = 1000, `s_max` = 8000, κ = 5,
//!   `g_min` = 0.2, `g_max` = 0.8. Two defects of the reference code are fixed, not copied:
//!   its "rate" counted loop passes per second — here it is events per second of event time over
//!   each packet's input; and its interpolation ratio left `[0, 1]` because the decaying maximum
//!   (×0.99) and growing minimum (÷0.99) trackers cross at a steady rate — here they decay towards
//!   the current rate but never past it, so `rate_min ≤ rate ≤ rate_max` and the ratio stays in
//!   `[0, 1]`. Note that the scheme thins by design even when there is no overload: γ never
//!   exceeds `g_max`.
//! - **`Controller`**: this crate's own controller, built to thin only what is necessary (below).
//!
//! # The controller
//!
//! It keeps the pipeline's utilisation — the stage's share of the host's time, `u = γ·c·r` —
//! below a target ρ (default 0.8, configurable: [`ControllerParams::target_utilisation`]),
//! where `c` is the stage's measured time per event it is given, `r` the wall-clock arrival
//! rate (events per second, averaged over windows of at least 10 ms) and γ the fraction kept;
//! the host's own work on every input event (`a` per event: the batcher's copying and drawing,
//! the hand-over downstream) comes on top, and the two together stay under 0.95 of the host.
//! The backlog `B` is the events waiting — held in the batcher, and upstream as the host
//! reports. Only `B' = max(0, B − r·T)`, the backlog beyond the packet's worth a
//! steady host always shows, is to be drained, over the horizon τ (default 50 ms). (Measuring
//! the upstream backlog from birth times instead, `r ×` the time the pushed packet waited, was
//! tried and dropped: on a busy machine the source thread is woken late and releases events
//! that are old already, which that measure takes for a backlog — it thinned at 0.5× load.)
//! While thinning, the keep probability is
//!
//! `γ = min(1, min(ρ, 0.95 − a·(r + B'/τ)) / (c · (r + B'/τ)))`
//!
//! and when thinning engages, the backlog it finds is **shed** — until the first packet with
//! nothing stale, and while the backlog (held and reported by the host) exceeds one packet's
//! input, the events that are already too old to make two packet spans are dropped: those
//! born more than 1.2 T before their packet forms ([`ControllerParams::shed_after_packets`]: served at
//! utilisation ρ an event is out ≈ ρ·T after its packet forms, so one older than
//! (2 − ρ)·T = 1.2 T cannot make 2 T; at a steady rate the oldest event of a packet is ≈ T old
//! when it closes). That backlog is the onset of an overload, built in the packets that
//! establish it; delivering it would delay every event behind it by as much. It is kept only
//! with probability `gamma_floor` and counted, as every thinned event, in its packet's gap.
//!
//! **Cost.** On the thread host, `c` is read from each packet's *service time*: the wall time
//! since the group last finished a packet or woke up to input, whichever is later — the stage,
//! the batcher, the hand-over downstream and any time the thread was runnable but not running
//! (on a shared machine that is part of the capacity); on tokio, the stage's own time. The
//! first three packets only warm the estimate up (their smallest cost wins; nothing is thinned
//! meanwhile); after that `c` is service time over delivered events in a window of about 100 ms
//! of service (a ratio of sums, as utilisation is: every preempted packet counts, but a 20 ms
//! preemption raises the estimate by at most 20%, which the hysteresis below absorbs). To
//! *establish* an overload (the hysteresis below) and to size packets, `c` is the larger of
//! that and the same ratio over the last ≈ 10 ms of service; γ and the release read the slow
//! window alone (the larger of two noisy ratios is biased high, and each preemption would thin
//! more: in one loaded A/B against `main`, with γ from the larger, the example kept 5–10 % less
//! at 1–4× — another change was in that build too; with γ from the slow window the next A/B was
//! level with `main`). A stage whose cost rises as it
//! fills its state (BAF passes more events once its map has neighbours: in
//! `examples/asap_overload.rs` the first packets cost 0.2–0.6 µs per event, the fifth 1.5 µs)
//! leaves its cheap first packets in the slow window for ≈ 100 ms of service; near capacity an
//! estimate biased low hides the overload for as long (on the injected clock, a stage ramping
//! from 0.1 to 1 of its cost over ten packets was thinned from 41.5 / 23 ms at 1.2× / 1.5×, and
//! the p99 latency was 2.95 / 2.18 packet spans; with the fast window 26.5 / 17.5 ms and 1.86
//! spans). A rise in cost is so detected within a few packets; a preemption raises the fast
//! estimate for ≈ 10 ms of service, which the hysteresis's backlog evidence absorbs as it did
//! the slow one's (the preemption tests are unchanged and pass).
//!
//! **Where the service goes.** The service time of a packet is split: the stage's own time
//! (`busy`, per delivered event: `c`) and the rest (per *input* event: `a`), because thinning
//! changes them differently — the host copies, draws and accounts for every input event,
//! thinned or not. γ keeps the stage at ρ and lets `a·r` come on top (an earlier form kept the
//! host's whole time at ρ, so that the kept fraction was `(ρ − a·r)/(c·r)`: at 8× in
//! `examples/asap_overload.rs`, `r` ≈ 5 M ev/s, `a·r` was 0.1–0.15 of the host and the
//! controller kept only 0.80–0.89 of `ρ·capacity/r`). The ceiling of 0.95 on the host's whole
//! time matters only where thinning itself would take most of the host (at `a` = 10 ns per
//! event, beyond ≈ 15 M ev/s). `a` is kept small: the thinning is branch-free (at γ ≈ 0.4 a
//! branch on each draw is mispredicted about every other event), the keep decision an integer
//! comparison on the generator's draw (the same decisions as `unit() < γ`), and the events are
//! moved in bulk (README, "Runtime and adaptive batching", for the measured cost). Every
//! decision counts the host's *whole* cost (`c + a` per event, as if everything were kept)
//! to establish an overload, to release it and to size packets: those are about whether the
//! host keeps up.
//!
//! **Hysteresis.** Nothing is thinned (γ = 1) until an overload is established: either the
//! arrival rate alone exceeds the host's capacity (`(c + a)·r > 1`) over 3 consecutive packets
//! with a backlog beyond one packet's input that has grown by half of one since the first of
//! them, or a backlog keeps the demand `(c + a)·(r + B'/τ)` above 1 for 30 ms *without
//! shrinking* over that window. A
//! backlog left by a preemption drains on its own (however long the preemption), so it thins
//! nothing; one that grows means the host cannot keep up. Thinning stops after 8 consecutive
//! packets with the demand at or below ρ. So below capacity nothing is thinned, between ρ and 1
//! nothing either (the host keeps up, with less headroom), and above capacity the kept
//! fraction approaches `ρ·capacity/r` — where "capacity" is the stage's at the events it is
//! actually fed (a stage such as BAF passes fewer of a thinned stream, so each kept event costs
//! less downstream).
//!
//! **Packets** close at `n = clamp(r·T, s_min, s_max)` input events (T = 2 ms, `s_min` = 256,
//! `s_max` = 8000; `s_min` during the warm-up, and while not thinning at most `T/c`, what the
//! host processes in T, so that the packets that establish an overload are short), or on time:
//! when their events' birth times span T, or when the oldest has waited T and nothing more is
//! queued ([`Batcher::deadline`]; the thread host waits for input only until then and calls
//! [`Batcher::poll`]). While the cost estimate is young (less than ≈ 100 ms of service measured
//! since the warm-up) and thinning has not engaged, packets are `s_min`: the latency of an
//! event grows with the span of its packet, and at the start of an overload, before it is
//! established (tens of milliseconds near capacity), the events that wait for that decision
//! are then late by less. (First only while the arrival rate alone overloaded the stage as
//! well — on the injected clock p99 went from 2.05 to 1.86–1.92 spans at 1.05–1.1× with the
//! cost ramp above —, but the warm-up's cheap samples, BAF's empty map, hid that overload too:
//! at 2× on the real pipeline the first packets after the warm-up held 2 300 events, took
//! 3 ms each and left the onset late by 4.8 ms. Only while the estimate is young: behind a
//! long preemption, at utilisation 0.9, `s_min` packets for as long as a rate overload showed
//! made most packets `s_min` for the hundreds of milliseconds the backlog takes to drain — the
//! same latency in milliseconds, packets half as long.) The rate is measured on the packets' birth
//! times at the source (behind a backlog the batcher receives at the host's pace, which would
//! hide the overload); its first estimate comes after 0.5 ms of birth time, later windows span
//! 10 ms. (The first window was 2 ms: at 8× in the overload example the host reached 2 ms of
//! birth time only after 13 ms of service in `s_min` packets, with the rate unknown, and the
//! events of those packets were up to 11 ms late; on the injected clock at 8× with a constant
//! cost p99 was 2.56 spans, then 1.86.)
//!
//! **Parts.** A packet is handed to the stage in four parts ([`ControllerParams::parts`], each
//! of at least [`MIN_PART_INPUT`] input events), which the host runs one after the other,
//! handing each part's output on as soon as it is ready. The packet stays the unit of every
//! decision (γ, shedding, size) and of the cost feedback (the batcher sums the feedback of a
//! packet's parts and the controller learns once per packet), and the stage's output does not
//! depend on how its input is cut (the stage contract); only *when* output is handed on
//! changes. With whole packets an event waited up to T for its packet to close and then ρ·T for
//! all of it to be processed: latency ≈ (1 + ρ)·T plus one source slice — at ρ = 0.8 1.86–1.92
//! spans on the injected clock, and on a real host 2.0–2.5 at 1× (every jitter of the host
//! landed on a margin of 0.1 span). In parts, the events of a packet's first part — the oldest,
//! which set the p99 — are out ρ·T/4 after it closes, the last part's after ρ·T but they waited
//! only T/4 for the close: ≈ (1 + ρ/4)·T, 1.22 spans on the injected clock at 1.1–8× (the test
//! `an_abrupt_overload_keeps_p99_latency_within_two_packet_spans`). A part costs a stage call and
//! a hand-over, a few µs — at 8× about 2 700 parts a second.
//!
//! Thinning draws from a seeded generator, so a run is reproducible for given feedback. Every
//! thinned event is counted, per packet, in the packet's [`Gap`], which the pipeline reports
//! downstream like any other loss.

mod controller;
mod mode;
mod published;
mod stats;

use std::collections::VecDeque;
use std::ops::Range;
use std::time::{Duration, Instant};

pub use controller::ControllerParams;
use controller::ControllerState;
pub use mode::{BatchMode, ParseBatchModeError};
pub use published::AsapParams;
use published::AsapState;
pub use stats::BatcherStats;

use super::Gap;
use crate::event::{Timed, Timestamp};
use crate::rng::SeededRng;

/// One packet formed by a [`Batcher`] — under the controller, one part of a packet
/// ([`ControllerParams::parts`]): what the host hands the stage in one call.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch<T> {
    /// The kept events, in order.
    pub items: Vec<T>,
    /// When its oldest input event entered the pipeline.
    pub born: Instant,
    /// The events thinned out of this batch's input, if any.
    pub thinned: Option<Gap>,
    /// Events that went into the batch before thinning.
    pub input: usize,
    /// The keep probability applied.
    pub gamma: f64,
}

/// Forms packets from a stream of events under a [`BatchMode`], and learns from the processing
/// time of each packet.
///
/// Push input with [`push`](Self::push), take closed packets with
/// [`next_batch`](Self::next_batch), report each packet's processing time with
/// [`feedback`](Self::feedback), and at the end take what is left with
/// [`finish`](Self::finish). Times are passed in, so the logic is deterministic under test.
#[derive(Debug)]
pub struct Batcher<T> {
    mode: BatchMode,
    buf: VecDeque<T>,
    /// `(events, born, arrival)` per pushed packet still (partly) in `buf`.
    segments: VecDeque<(usize, Instant, Instant)>,
    ready: VecDeque<Batch<T>>,
    rng: SeededRng,
    asap: Option<AsapState>,
    /// ASAP's look-ahead of the keep decisions for the packet being filled.
    probe: Option<Probe>,
    controller: Option<ControllerState>,
    /// `(parts not yet fed back, input events)` of each formed packet, oldest first (the
    /// controller learns once per packet, from the sum over its parts).
    parts_in_flight: VecDeque<(usize, usize)>,
    /// The feedback summed over the fed-back parts of the oldest packet in flight.
    part_feedback: PartFeedback,
    stats: BatcherStats,
}

/// Feedback summed over the parts of one packet.
#[derive(Clone, Copy, Debug, Default)]
struct PartFeedback {
    busy: Duration,
    service: Duration,
    delivered: usize,
}

/// Fewest input events in one part of a controller packet ([`ControllerParams::parts`]): a part
/// costs the host a stage call and a hand-over downstream (a few µs).
pub const MIN_PART_INPUT: usize = 64;

/// Most packets whose parts' feedback the batcher waits for.
const MAX_PACKETS_IN_FLIGHT: usize = 1024;

#[derive(Clone, Debug)]
struct Probe {
    rng: SeededRng,
    scanned: usize,
    kept: usize,
}

impl<T: Timed + Clone> Batcher<T> {
    /// A batcher in `mode`.
    pub fn new(mode: BatchMode) -> Self {
        let seed = match mode {
            BatchMode::Asap(p) => p.seed,
            BatchMode::Controller(p) => p.seed,
            _ => 0,
        };
        let asap = match mode {
            BatchMode::Asap(p) => Some(AsapState::new(p)),
            _ => None,
        };
        let controller = match mode {
            BatchMode::Controller(_) => Some(ControllerState::new()),
            _ => None,
        };
        Batcher {
            mode,
            buf: VecDeque::new(),
            segments: VecDeque::new(),
            ready: VecDeque::new(),
            rng: SeededRng::new(seed),
            asap,
            probe: None,
            controller,
            parts_in_flight: VecDeque::new(),
            part_feedback: PartFeedback::default(),
            stats: BatcherStats::default(),
        }
    }

    /// The mode.
    pub fn mode(&self) -> BatchMode {
        self.mode
    }

    /// Counts and traces so far.
    pub fn stats(&self) -> &BatcherStats {
        &self.stats
    }

    /// The keep probability now.
    pub fn gamma(&self) -> f64 {
        match (&self.asap, &self.controller) {
            (Some(a), _) => a.gamma,
            (_, Some(c)) => c.gamma(),
            _ => 1.0,
        }
    }

    /// Events held, not yet in a packet.
    pub fn held(&self) -> usize {
        self.buf.len()
    }

    /// Takes in a packet of events that entered the pipeline at `born` and reached the batcher
    /// at `now`, with `backlog` more events waiting upstream (the controller drains it).
    pub fn push(&mut self, items: &[T], born: Instant, now: Instant, backlog: usize) {
        if items.is_empty() {
            return;
        }
        self.stats.input += items.len() as u64;
        if let (BatchMode::Controller(p), Some(c)) = (self.mode, self.controller.as_mut()) {
            c.observe_push(p, items.len(), born, backlog);
        }
        self.buf.extend(items.iter().cloned());
        self.segments.push_back((items.len(), born, now));
        self.close_ready(now);
    }

    /// The next closed packet, if any.
    pub fn next_batch(&mut self) -> Option<Batch<T>> {
        self.ready.pop_front()
    }

    /// Reports how long the stage took on the last batch (`delivered` events after thinning).
    /// Every batch taken is to be fed back, in order: the controller sums a packet's parts.
    pub fn feedback(&mut self, busy: Duration, delivered: usize) {
        self.feedback_with_service(busy, busy, delivered);
    }

    /// Reports the stage's time on the last packet (`busy`, what ASAP's size law reads) and the
    /// host's whole service time for it (`service`: the wall time since the host last finished
    /// a packet or woke up to input, whichever is later — the stage plus the batcher, the
    /// hand-over downstream and any time the thread was runnable but descheduled), which is
    /// what the controller's cost estimate reads: the capacity that matters is the host's.
    pub fn feedback_with_service(&mut self, busy: Duration, service: Duration, delivered: usize) {
        // A controller packet handed on in parts is learnt from once, when its last part is fed
        // back: the cost estimate, its warm-up and its windows count packets, as without parts.
        let (busy, service, delivered, input) = match self.parts_in_flight.front_mut() {
            Some((left, _)) if *left > 1 => {
                *left -= 1;
                let acc = &mut self.part_feedback;
                acc.busy += busy;
                acc.service += service;
                acc.delivered += delivered;
                return;
            }
            Some(&mut (_, input)) => {
                self.parts_in_flight.pop_front();
                let acc = std::mem::take(&mut self.part_feedback);
                (
                    acc.busy + busy,
                    acc.service + service,
                    acc.delivered + delivered,
                    input,
                )
            }
            None => (busy, service, delivered, delivered),
        };
        match (self.mode, self.asap.as_mut(), self.controller.as_mut()) {
            (BatchMode::Asap(p), Some(a), _) => a.feedback(p, busy),
            (_, _, Some(c)) => c.observe_service(busy, service, delivered, input),
            _ => {}
        }
    }

    /// Closes whatever is held into one last packet (end of stream) and returns the first
    /// packet not yet taken — that last one if [`next_batch`](Self::next_batch) has been
    /// drained before, as a host does.
    ///
    /// The held events are not cut again first: the feedback of the packets just taken can
    /// shrink ASAP's size (or make the controller's held events due), and a cut here left
    /// more than one packet behind, of which a host that takes one last packet lost the rest
    /// — uncounted (`tests/runtime_asap.rs`'s packetisation-invariance test lost 772 of
    /// 24 493 output events so in 1 of 20 runs on a loaded machine).
    pub fn finish(&mut self, now: Instant) -> Option<Batch<T>> {
        if !self.buf.is_empty() {
            let n = self.buf.len();
            self.form(n, now, 1);
        }
        self.ready.pop_front()
    }

    fn controller_params(&self) -> Option<ControllerParams> {
        match self.mode {
            BatchMode::Controller(p) => Some(p),
            _ => None,
        }
    }

    /// Controller, shedding the backlog found when thinning engaged: how many of the first `n`
    /// held events are to be shed — those of pushed packets born more than
    /// `shed_after_packets`·T before `now` (a prefix: packets are pushed in birth order).
    fn stale_prefix(&mut self, n: usize, now: Instant) -> usize {
        let queued = self.buf.len();
        let (Some(p), Some(c)) = (self.controller_params(), self.controller.as_mut()) else {
            return 0;
        };
        // A multiple that is not a finite duration (NaN, infinite, out of range) sheds nothing;
        // a negative one is taken as zero.
        let Some(after) = p.shed_after_packets.filter(|k| !k.is_nan()).and_then(|k| {
            Duration::try_from_secs_f64(p.packet_time.as_secs_f64() * k.max(0.0)).ok()
        }) else {
            return 0;
        };
        if !c.sheds(p, queued) {
            return 0;
        }
        let mut stale = 0;
        for &(count, born, _) in &self.segments {
            if stale >= n || now.saturating_duration_since(born) <= after {
                break;
            }
            stale += count;
        }
        if stale == 0 {
            c.caught_up();
        }
        stale.min(n)
    }

    /// Forms every packet the held events allow.
    fn close_ready(&mut self, now: Instant) {
        loop {
            let n = match self.mode {
                BatchMode::Size(n) => (self.buf.len() >= n).then_some(n),
                BatchMode::Time(period) => self.buf.front().and_then(|first| {
                    let end = first.time().saturating_add(period);
                    self.buf.iter().position(|e| e.time() >= end)
                }),
                BatchMode::Asap(_) => self.asap_cut(),
                BatchMode::Controller(p) => {
                    let target = self.controller.as_ref().map_or(1, |c| c.target(p));
                    if self.buf.len() >= target {
                        Some(target)
                    } else if !self.buf.is_empty() && self.span_due(p, now) {
                        Some(self.buf.len())
                    } else {
                        None
                    }
                }
            };
            match n {
                Some(n) if n > 0 => {
                    let parts = self.parts_for(n);
                    self.form(n, now, parts)
                }
                _ => return,
            }
        }
    }

    /// Controller: whether the held events close on time — their birth times span T, or the
    /// oldest has waited T and no more input is queued upstream (more events coming at once
    /// would fill the packet further).
    fn span_due(&self, p: ControllerParams, now: Instant) -> bool {
        let (Some(oldest), Some(newest)) = (self.segments.front(), self.segments.back()) else {
            return false;
        };
        let backlog = self.controller.as_ref().map_or(0, |c| c.backlog());
        newest.1.saturating_duration_since(oldest.1) >= p.packet_time
            || (backlog == 0 && now.saturating_duration_since(oldest.1) >= p.packet_time)
    }

    /// When the held events must close on time if no more input arrives (the controller only;
    /// the other modes close on event time or counts). A host calls [`poll`](Self::poll) then.
    pub fn deadline(&self) -> Option<Instant> {
        match self.mode {
            BatchMode::Controller(p) if !self.buf.is_empty() => {
                self.segments.front().map(|s| s.1 + p.packet_time)
            }
            _ => None,
        }
    }

    /// Closes what is due at `now` with no input queued upstream (a host calls this when its
    /// input stayed empty until [`deadline`](Self::deadline)); take the packets with
    /// [`next_batch`](Self::next_batch).
    pub fn poll(&mut self, now: Instant) {
        if let Some(c) = self.controller.as_mut() {
            c.observe_poll();
        }
        self.close_ready(now);
    }

    /// ASAP: how many held events make a packet of `size` kept events at the current γ, by
    /// replaying — on a copy of the generator, resumed where the last call stopped — the keep
    /// decisions `form` will draw. `None` if the held events are not enough yet.
    fn asap_cut(&mut self) -> Option<usize> {
        let (size, gamma) = {
            let a = self.asap.as_ref()?;
            (a.size, a.gamma.clamp(0.0, 1.0))
        };
        if gamma >= 1.0 {
            return (self.buf.len() >= size).then_some(size);
        }
        let probe = self.probe.get_or_insert_with(|| Probe {
            rng: self.rng.clone(),
            scanned: 0,
            kept: 0,
        });
        let threshold = keep_threshold(gamma);
        while probe.scanned < self.buf.len() {
            probe.scanned += 1;
            if keeps(&mut probe.rng, threshold) {
                probe.kept += 1;
                if probe.kept == size {
                    return Some(probe.scanned);
                }
            }
        }
        None
    }

    /// Parts the controller hands a packet of `n` input events to the stage in
    /// ([`ControllerParams::parts`], each of at least [`MIN_PART_INPUT`] input events); one in
    /// the other modes.
    fn parts_for(&self, n: usize) -> usize {
        match self.mode {
            BatchMode::Controller(p) => (n / MIN_PART_INPUT).clamp(1, p.parts.max(1)),
            _ => 1,
        }
    }

    /// Moves the first `n` held events into a packet, thinning at the current γ, and hands it
    /// on as `parts` consecutive batches (their input as equal as may be), each with the gap of
    /// its own thinned events.
    fn form(&mut self, n: usize, now: Instant, parts: usize) {
        let gamma = self.current_gamma(now);
        let stale = self.stale_prefix(n, now);
        let span = (
            self.buf.front().map(|e| e.time()),
            self.buf.get(n - 1).map(|e| e.time()),
        );
        let floor = self.controller_params().map_or(0.0, |p| p.gamma_floor);
        let parts = parts.clamp(1, n.max(1));
        let (mut kept_total, mut lost_total, mut shed_total) = (0usize, 0u64, 0u64);
        let mut start = 0;
        for part in 0..parts {
            let end = n * (part + 1) / parts;
            let len = end - start;
            let born = self.take_segments(len);
            let mut items = Vec::with_capacity(len);
            let (front, back) = self.buf.as_slices();
            let split = front.len().min(len);
            items.extend_from_slice(&front[..split]);
            items.extend_from_slice(&back[..len - split]);
            self.buf.drain(..len);
            // The shed prefix of the packet, as far as it reaches into this part.
            let stale_here = stale.saturating_sub(start).min(len);
            let mut thinned = Thinned::default();
            let mut kept = 0;
            if stale_here > 0 {
                kept = thin_into_place(
                    &mut items,
                    0..stale_here,
                    kept,
                    floor,
                    &mut self.rng,
                    &mut thinned,
                );
            }
            shed_total += thinned.lost;
            if gamma < 1.0 {
                kept = thin_into_place(
                    &mut items,
                    stale_here..len,
                    kept,
                    gamma,
                    &mut self.rng,
                    &mut thinned,
                );
            } else {
                // Everything after the shed prefix is kept: close the hole the prefix left.
                items.drain(kept..stale_here);
                kept = len - (stale_here - kept);
            }
            items.truncate(kept);
            kept_total += kept;
            lost_total += thinned.lost;
            self.ready.push_back(Batch {
                items,
                born,
                thinned: thinned.gap(),
                input: len,
                gamma,
            });
            start = end;
        }
        if self.controller.is_some() {
            // Bounded: a caller that never feeds back (misuse: the controller learns nothing
            // then) must not grow it without end.
            if self.parts_in_flight.len() == MAX_PACKETS_IN_FLIGHT {
                self.parts_in_flight.pop_front();
            }
            self.parts_in_flight.push_back((parts, n));
        }
        // The look-ahead is spent: the next packet's decisions start from the generator's state.
        self.probe = None;
        self.stats.packets += 1;
        self.stats.thinned += lost_total;
        self.stats.shed += shed_total;
        *self.stats.sizes.entry(kept_total as u32).or_default() += 1;
        if let Some(first) = span.0 {
            self.stats.trace(first, gamma);
        }
        if let (Some(first), Some(last)) = span {
            let us = (last - first).as_micros().max(0) as u64;
            self.stats.spans.record(Duration::from_micros(us), 1);
        }
        if let (BatchMode::Asap(p), Some(a), (Some(first), Some(last))) =
            (self.mode, self.asap.as_mut(), span)
        {
            a.after_packet(p, n, first, last);
        }
    }

    /// Consumes the segment records of the next `n` held events; returns when the oldest of
    /// them entered the pipeline.
    fn take_segments(&mut self, n: usize) -> Instant {
        let born = self.segments.front().map_or_else(Instant::now, |s| s.1);
        let mut remaining = n;
        while remaining > 0 {
            let Some(front) = self.segments.front_mut() else {
                break;
            };
            let take = front.0.min(remaining);
            front.0 -= take;
            remaining -= take;
            if front.0 == 0 {
                self.segments.pop_front();
            }
        }
        born
    }

    /// The keep probability for the packet being formed (the controller computes it
    /// from its current estimates).
    fn current_gamma(&mut self, now: Instant) -> f64 {
        match self.mode {
            BatchMode::Time(_) | BatchMode::Size(_) => 1.0,
            // The γ the cut was drawn with; the rate update follows the packet (`asap_rate`).
            BatchMode::Asap(_) => self.asap.as_ref().map_or(1.0, |a| a.gamma.clamp(0.0, 1.0)),
            BatchMode::Controller(p) => {
                let queued = self.buf.len();
                let c = self.controller.as_mut().expect("controller state");
                let (gamma, engaged) = c.decide_gamma(p, queued, now);
                if engaged {
                    self.stats.thinning_episodes += 1;
                }
                gamma
            }
        }
    }
}

/// The events thinned out of a packet being formed: how many, and the earliest and latest of
/// their times (a packet's [`Gap`]).
#[derive(Clone, Copy, Debug)]
struct Thinned {
    lost: u64,
    first: i64,
    last: i64,
}

impl Default for Thinned {
    fn default() -> Self {
        Thinned {
            lost: 0,
            first: i64::MAX,
            last: i64::MIN,
        }
    }
}

impl Thinned {
    fn gap(self) -> Option<Gap> {
        (self.lost > 0).then_some(Gap {
            lost: self.lost,
            first: Timestamp(self.first),
            last: Timestamp(self.last),
        })
    }
}

/// Keeps each of `items[range]` with probability `p` — one draw per event, the decision
/// `rng.unit() < p` taken on the integer behind it ([`keep_threshold`]) — moving the kept ones,
/// in order, to just after the first `kept` (the slots between hold the thinned ones, swapped
/// behind), counts the others in `thinned` and returns the new kept count.
///
/// Branch-free: at γ ≈ 0.4 a branch on the draw is mispredicted about every other event, and the
/// host pays this for every input event, thinned or not (in `examples/asap_overload.rs` at 8×
/// that is ≈ 5 M events per second).
fn thin_into_place<T: Timed>(
    items: &mut [T],
    range: Range<usize>,
    mut kept: usize,
    p: f64,
    rng: &mut SeededRng,
    thinned: &mut Thinned,
) -> usize {
    let threshold = keep_threshold(p);
    let Thinned {
        mut lost,
        mut first,
        mut last,
    } = *thinned;
    for i in range {
        let keep = keeps(rng, threshold);
        let t = items[i].time().0;
        first = if keep { first } else { first.min(t) };
        last = if keep { last } else { last.max(t) };
        lost += u64::from(!keep);
        items.swap(kept, i);
        kept += usize::from(keep);
    }
    *thinned = Thinned { lost, first, last };
    kept
}

/// One keep decision: the next draw against a [`keep_threshold`] (the look-ahead of ASAP's cut
/// and the thinning itself must draw the same decisions).
#[inline(always)]
fn keeps(rng: &mut SeededRng, threshold: u64) -> bool {
    (rng.next_u64() >> 11) < threshold
}

/// The integer form of `rng.unit() < p`: `unit()` is `m·2⁻⁵³` for the top 53 bits `m` of a draw,
/// so the event is kept iff `m < ⌈p·2⁵³⌉` (exact: scaling by a power of two loses nothing) —
/// the same decisions, and the same stream, as the float comparison (NaN or `p ≤ 0`: never).
fn keep_threshold(p: f64) -> u64 {
    const ONE: u64 = 1 << 53;
    if p >= 1.0 {
        ONE
    } else if p > 0.0 {
        (p * ONE as f64).ceil() as u64
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::{Event, TimeDelta, Timestamp};

    fn ev(t: i64) -> Event {
        Event::new(Timestamp(t), 0, 0, true)
    }

    #[test]
    fn parses_the_cli_forms() {
        assert_eq!("size:5000".parse(), Ok(BatchMode::Size(5000)));
        assert_eq!("time:10ms".parse(), Ok(BatchMode::Time(TimeDelta(10_000))));
        assert_eq!("time:250us".parse(), Ok(BatchMode::Time(TimeDelta(250))));
        assert_eq!("time:0.5s".parse(), Ok(BatchMode::Time(TimeDelta(500_000))));
        assert!(matches!("asap".parse(), Ok(BatchMode::Asap(_))));
        assert!(matches!("auto".parse(), Ok(BatchMode::Controller(_))));
        for bad in ["", "size:0", "time:10", "time:-1ms", "time:0.1us", "fast"] {
            assert!(bad.parse::<BatchMode>().is_err(), "{bad}");
        }
    }

    #[test]
    fn the_asap_size_law_hits_its_end_points() {
        let now = Instant::now();
        let mut b = Batcher::<Event>::new(BatchMode::Asap(AsapParams::default()));
        b.feedback(Duration::from_micros(500), 1);
        assert_eq!(
            b.asap.as_ref().unwrap().size,
            1000,
            "t below t_min clamps to s_min"
        );
        b.feedback(Duration::from_millis(20), 1);
        assert_eq!(
            b.asap.as_ref().unwrap().size,
            8000,
            "t above t_max clamps to s_max"
        );
        let g = b.asap.as_ref().unwrap().gamma_max;
        assert!((g - 0.2).abs() < 1e-12, "γ_max at t_max is g_min: {g}");
        b.feedback(Duration::from_millis(5), 1);
        let s = b.asap.as_ref().unwrap().size;
        // Independent evaluation of the law at 5 ms.
        let phi = |t: f64| (5.0 * t.ln()).atan();
        let a = 7000.0 / (phi(9e-3) - phi(1e-3));
        let expected = (a * phi(5e-3) + 8000.0 - a * phi(9e-3)).round() as usize;
        assert_eq!(s, expected);
        assert!((1000..8000).contains(&s));
        let _ = now;
    }

    #[test]
    fn asap_interpolation_stays_in_bounds_at_a_steady_rate() {
        let mut b = Batcher::new(BatchMode::Asap(AsapParams {
            s_min: 100,
            s_max: 100,
            ..AsapParams::default()
        }));
        let now = Instant::now();
        let mut t = 0;
        for _ in 0..2000 {
            let packet: Vec<Event> = (0..50).map(|i| ev(t + i * 10)).collect();
            t += 500;
            b.push(&packet, now, now, 0);
            while let Some(batch) = b.next_batch() {
                assert!((0.2..=0.8).contains(&batch.gamma), "γ = {}", batch.gamma);
                b.feedback(Duration::from_millis(3), batch.items.len());
            }
        }
        let a = b.asap.as_ref().unwrap();
        assert!(a.rate_min <= a.rate_max);
    }

    #[test]
    fn size_and_time_boundaries_are_exact() {
        let now = Instant::now();
        let events: Vec<Event> = (0..1000).map(|i| ev(i * 7)).collect();
        let mut b = Batcher::new(BatchMode::Size(64));
        for c in events.chunks(33) {
            b.push(c, now, now, 0);
        }
        let mut sizes = vec![];
        while let Some(batch) = b.next_batch() {
            sizes.push(batch.items.len());
        }
        if let Some(last) = b.finish(now) {
            sizes.push(last.items.len());
        }
        assert!(sizes[..sizes.len() - 1].iter().all(|&s| s == 64));
        assert_eq!(sizes.iter().sum::<usize>(), 1000);

        let mut b = Batcher::new(BatchMode::Time(TimeDelta(100)));
        for c in events.chunks(50) {
            b.push(c, now, now, 0);
        }
        let mut batches = vec![];
        while let Some(batch) = b.next_batch() {
            batches.push(batch.items);
        }
        batches.extend(b.finish(now).map(|b| b.items));
        for w in &batches {
            assert!(w.last().unwrap().t - w[0].t < TimeDelta(100));
        }
        for pair in batches.windows(2) {
            assert!(pair[1][0].t - pair[0][0].t >= TimeDelta(100));
        }
        assert_eq!(batches.concat(), events);
    }

    #[test]
    fn the_controller_keeps_everything_below_capacity_and_sheds_above() {
        for (cost_us, expect_thinning) in [(0.5, false), (8.0, true)] {
            let mut b = Batcher::new(BatchMode::Controller(ControllerParams::default()));
            let start = Instant::now();
            let (mut kept, mut input) = (0usize, 0usize);
            // 200 k events/s arrive in 1 ms packets for one simulated second; a host that is
            // busy `cost · kept events` per packet takes each packet when it is free, and sees
            // as backlog the packets that arrived meanwhile.
            let arrival = |k: u64| start + Duration::from_millis(k);
            let mut host = start;
            for k in 0..1000u64 {
                host = host.max(arrival(k));
                let waiting = (k + 1..1000).take_while(|&j| arrival(j) <= host).count();
                let packet: Vec<Event> = (0..200).map(|i| ev((k * 1000) as i64 + i * 5)).collect();
                b.push(&packet, arrival(k), host, 200 * waiting);
                while let Some(batch) = b.next_batch() {
                    input += batch.input;
                    kept += batch.items.len();
                    let busy = Duration::from_secs_f64(cost_us * 1e-6 * batch.items.len() as f64);
                    host += busy;
                    b.feedback(busy, batch.items.len());
                }
            }
            let fraction = kept as f64 / input as f64;
            if expect_thinning {
                // Capacity 125 k ev/s at 8 µs: target ρ·capacity/rate = 0.8·125/200 = 0.5.
                assert!((fraction - 0.5).abs() < 0.05, "kept {fraction}");
            } else {
                assert_eq!(kept, input, "nothing is thinned below capacity");
            }
        }
    }

    #[test]
    fn the_integer_keep_decision_is_the_float_one() {
        let mut rng = SeededRng::new(3);
        let ps = [
            0.0,
            -0.5,
            f64::NAN,
            1.0,
            1.5,
            f64::MIN_POSITIVE,
            1e-300,
            0.25,
            0.3,
            0.5,
            0.999_999_999,
            1.0 - f64::EPSILON,
        ];
        for _ in 0..20_000 {
            let x = rng.next_u64();
            let unit = (x >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
            let random_p = rng.unit();
            // A draw's own value as p: the boundary case `unit == p` must not keep.
            for p in ps.iter().copied().chain([random_p, unit]) {
                assert_eq!((x >> 11) < keep_threshold(p), unit < p, "x {x:#x}, p {p}");
            }
        }
    }

    /// Feeds a batcher 150 k events in 1 ms pushes of 300 (300 k ev/s) through a simulated host
    /// whose stage costs `stage_us` per kept event and whose own work costs `overhead_us` per
    /// input event; returns the kept events, the thinned count and the batches' input sizes.
    fn simulated_host(
        params: ControllerParams,
        stage_us: f64,
        overhead_us: f64,
    ) -> (Vec<Event>, u64, Vec<usize>) {
        let mut b = Batcher::new(BatchMode::Controller(params));
        let start = Instant::now();
        let mut host = start;
        let (mut kept, mut thinned, mut inputs) = (Vec::new(), 0, Vec::new());
        for k in 0..500u64 {
            let arrival = start + Duration::from_millis(k);
            host = host.max(arrival);
            let behind = host.saturating_duration_since(arrival).as_millis() as usize;
            let packet: Vec<Event> = (0..300).map(|i| ev((k * 1000) as i64 + i * 3)).collect();
            b.push(&packet, arrival, host, 300 * behind);
            while let Some(batch) = b.next_batch() {
                let busy = Duration::from_secs_f64(stage_us * 1e-6 * batch.items.len() as f64);
                let rest = Duration::from_secs_f64(overhead_us * 1e-6 * batch.input as f64);
                host += busy + rest;
                b.feedback_with_service(busy, busy + rest, batch.items.len());
                thinned += batch.thinned.map_or(0, |g| g.lost);
                inputs.push(batch.input);
                kept.extend(batch.items);
            }
        }
        (kept, thinned, inputs)
    }

    #[test]
    fn parts_change_when_events_are_handed_on_not_which() {
        // 2× overloaded (stage 6.67 µs per event at 300 k ev/s): thinning, shedding at the
        // onset, and packets of ≈ 600 input events.
        let whole = simulated_host(
            ControllerParams {
                parts: 1,
                ..ControllerParams::default()
            },
            6.67,
            0.0,
        );
        let parts = simulated_host(ControllerParams::default(), 6.67, 0.0);
        assert!(whole.1 > 0, "overloaded: thins");
        // The feedback of a packet's parts sums to the whole packet's, so every decision is
        // the same: the same events kept, the same thinned.
        assert_eq!(parts.0, whole.0);
        assert_eq!(parts.1, whole.1);
        assert!(parts.2.len() > 3 * whole.2.len(), "four parts per packet");
        assert!(
            parts.2.iter().all(|&n| n >= MIN_PART_INPUT),
            "{:?}",
            parts.2
        );
    }

    #[test]
    fn the_stage_is_kept_at_rho_while_the_hosts_own_work_fits_beside_it() {
        // Stage 6.67 µs per kept event at 300 k ev/s (2× its capacity): at ρ = 0.8 it keeps
        // 0.8 / 2 = 0.4, whatever the host's own work per input event as long as the total stays
        // under 0.95 (0.3 µs per input event: 0.09 of the host; a controller keeping the host's
        // whole time at ρ would keep 0.355); with 1 µs (0.3 of the host) the
        // stage gets 0.95 − 0.3 = 0.65, a kept fraction of 0.325.
        for (overhead_us, target) in [(0.3, 0.4), (1.0, 0.325)] {
            let (kept, thinned, _) = simulated_host(ControllerParams::default(), 6.67, overhead_us);
            // After the onset: the last 400 ms of input (the first 100 ms settle).
            let kept_late = kept.iter().filter(|e| e.t.0 >= 100_000).count() as f64;
            let fraction = kept_late / 120_000.0;
            assert!(
                (fraction - target).abs() < 0.05 * target,
                "overhead {overhead_us} µs: kept {fraction:.3}, target {target} ({thinned} thinned)"
            );
        }
    }

    #[test]
    fn finish_returns_everything_held_in_one_packet() {
        let now = Instant::now();
        // ASAP without thinning: a slow packet sets the size to s_max = 8000, 5000 events are
        // held, then a fast one shrinks it to s_min = 1000.
        let mut b = Batcher::new(BatchMode::Asap(AsapParams {
            g_min: 1.0,
            g_max: 1.0,
            ..AsapParams::default()
        }));
        b.feedback(Duration::from_millis(20), 1);
        let events: Vec<Event> = (0..5000).map(|i| ev(i * 3)).collect();
        b.push(&events, now, now, 0);
        assert!(b.next_batch().is_none());
        b.feedback(Duration::from_micros(500), 1);
        let last = b.finish(now).expect("the held events");
        assert_eq!(last.items, events);
        assert!(b.next_batch().is_none(), "nothing left behind");
    }

    #[test]
    fn any_shed_multiple_is_accepted_without_panicking() {
        for k in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1.0, 0.0, 1e300] {
            let mut b = Batcher::new(BatchMode::Controller(ControllerParams {
                shed_after_packets: Some(k),
                ..ControllerParams::default()
            }));
            let start = Instant::now();
            let (mut input, mut kept, mut thinned) = (0, 0, 0);
            // 10× overloaded (10 µs per event at 1 M ev/s), a backlog reported every packet.
            let mut host = start;
            for j in 0..300u64 {
                let arrival = start + Duration::from_millis(j);
                host = host.max(arrival);
                let packet: Vec<Event> = (0..1000).map(|i| ev((j * 1000 + i) as i64)).collect();
                let behind = host.saturating_duration_since(arrival).as_millis() as usize;
                b.push(&packet, arrival, host, 1000 * behind);
                while let Some(batch) = b.next_batch() {
                    input += batch.input;
                    kept += batch.items.len();
                    thinned += batch.thinned.map_or(0, |g| g.lost as usize);
                    let busy = Duration::from_micros(10 * batch.items.len() as u64);
                    host += busy;
                    b.feedback(busy, batch.items.len());
                }
            }
            assert_eq!(input, kept + thinned, "k = {k}");
            assert!(thinned > 0, "k = {k}: 10× overloaded");
        }
    }
}
