//! This crate's utilisation controller: its parameters, its estimates (cost per delivered event,
//! arrival rate, backlog) and the hysteresis that decides when to thin. The scheme is stated in
//! the [parent module's docs](super#the-controller).

use std::time::{Duration, Instant};

/// Parameters of this crate's utilisation controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerParams {
    /// Utilisation ρ to stay below while thinning (0.8).
    pub target_utilisation: f64,
    /// Longest wall-clock span of one packet, T (2 ms): a packet closes when its events' birth
    /// times span T, or when its oldest event has waited T and nothing more is queued.
    pub packet_time: Duration,
    /// Smallest packet, input events (256).
    pub s_min: usize,
    /// Largest packet, input events (8000).
    pub s_max: usize,
    /// Horizon τ over which a backlog is to be drained (50 ms).
    pub drain_horizon: Duration,
    /// Weight of a new measurement in the rate's moving average (0.2).
    pub smoothing: f64,
    /// Smallest keep probability (0.01), so that some data always flows.
    pub gamma_floor: f64,
    /// Demand utilisation above which thinning may start (1.0: the stage cannot keep up).
    pub engage_utilisation: f64,
    /// Consecutive packets over which the arrival rate alone must overload the stage
    /// (`c·r > engage_utilisation`) before thinning starts (3) — with a backlog beyond one
    /// packet's input that has grown by half of it since the first of them, the evidence that
    /// tells an overload from a cost estimate inflated by a preemption. (A host that never
    /// reports a backlog thins through its held events only, and sheds nothing.)
    pub engage_packets: u32,
    /// How long a backlog must keep the demand `c·(r + B'/τ)` above `engage_utilisation` before
    /// thinning starts (30 ms): a backlog left by a short preemption drains on its own.
    pub engage_backlog_after: Duration,
    /// Consecutive packets with demand at or below ρ after which thinning stops (8).
    pub release_packets: u32,
    /// When thinning engages, the backlog it finds is shed: until the first packet with nothing
    /// stale, and while the backlog (held and reported by the host) exceeds one packet's input,
    /// events born longer ago than this many packet times T when their packet is formed are
    /// shed (kept only with probability `gamma_floor`, counted in the packet's gap like every
    /// thinned event) — 1.2 = 2 − ρ for the default ρ = 0.8: served at utilisation ρ an event
    /// is out about ρ·T after its packet forms, so one already older than (2 − ρ)·T cannot
    /// make two packet spans, and delivering it would delay every later event by as much. At
    /// a steady rate the oldest event of a packet is about T (plus one source slice) old when
    /// it closes, so only the backlog of an overload's onset is shed. (Only then: on a busy
    /// machine the source is woken late and releases bursts of events that are old already;
    /// shedding those while thinning — tried — dropped events a host with time to spare
    /// could have served: kept fell to 0.29 of the target at 8×.) `None`: never shed (the
    /// backlog is then drained over τ only).
    pub shed_after_packets: Option<f64>,
    /// Parts a packet is handed to the stage in (4), each of at least
    /// [`MIN_PART_INPUT`](super::MIN_PART_INPUT) input events: the host runs them one after
    /// the other and hands each part's output on as soon as it is ready, so that the events of
    /// a packet's first part do not wait for the rest of the packet to be processed. The packet
    /// stays the unit of every decision (γ, shedding, size) and of the cost feedback (the
    /// batcher sums its parts'); a stage's output does not depend on how its input is cut
    /// (the stage contract), so only when it is handed on changes. Latency: an event waits up
    /// to T for its packet to close and then for its own part, so the first part's events are
    /// out after about `T + ρ·T/parts` instead of `(1 + ρ)·T`. `1`: whole packets.
    pub parts: usize,
    /// Seed of the thinning generator.
    pub seed: u64,
}

impl Default for ControllerParams {
    fn default() -> Self {
        ControllerParams {
            target_utilisation: 0.8,
            packet_time: Duration::from_millis(2),
            s_min: 256,
            s_max: 8000,
            drain_horizon: Duration::from_millis(50),
            smoothing: 0.2,
            gamma_floor: 0.01,
            engage_utilisation: 1.0,
            engage_packets: 3,
            engage_backlog_after: Duration::from_millis(30),
            release_packets: 8,
            shed_after_packets: Some(1.2),
            parts: 4,
            seed: 0,
        }
    }
}

impl ControllerParams {
    /// The defaults with utilisation target `rho`.
    pub fn with_target(rho: f64) -> Self {
        ControllerParams {
            target_utilisation: rho,
            ..ControllerParams::default()
        }
    }
}

/// Packets whose cost only warms the controller up (it keeps everything meanwhile).
pub(super) const WARM_UP_PACKETS: u32 = 3;

/// Service time, seconds, the controller's cost estimate spans.
const COST_WINDOW_SECS: f64 = 0.1;

/// Service time, seconds, the fast cost estimate spans (a few packets at ρ and T = 2 ms).
const FAST_COST_WINDOW_SECS: f64 = 0.01;

/// Birth time, seconds, the first arrival-rate window spans.
const FIRST_RATE_WINDOW_SECS: f64 = 0.0005;

/// Highest utilisation of the host's whole time (stage, batcher, hand-over) the controller
/// allows: the stage is kept at ρ while the host's own work on the input fits beside it, and
/// below ρ when it does not (at a rate where thinning alone would take most of the host).
const HOST_CEILING: f64 = 0.95;

/// The host's cost, in two parts, because thinning changes them differently: the stage's time
/// per event it is given, and the rest of the service (the batcher's copying and drawing, the
/// hand-over downstream, time runnable but descheduled) per *input* event, thinned or not.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Cost {
    /// Seconds of stage time per delivered (kept) event.
    stage: f64,
    /// Seconds of the rest of the service per input event.
    overhead: f64,
}

impl Cost {
    /// Seconds of service per input event if every event were kept.
    fn whole(self) -> f64 {
        self.stage + self.overhead
    }

    /// The dearer of the two, whole (not part by part: the larger of each part would be
    /// dearer than either estimate, and establish an overload on noise).
    fn dearer(self, other: Cost) -> Cost {
        if other.whole() > self.whole() {
            other
        } else {
            self
        }
    }

    /// The cheaper of the two, whole.
    fn cheaper(self, other: Cost) -> Cost {
        if other.whole() < self.whole() {
            other
        } else {
            self
        }
    }
}

/// Sums of stage time, delivered events, the rest of the service and input events over a
/// window of service time (older packets decayed).
#[derive(Clone, Copy, Debug, Default)]
struct CostWindow {
    busy: f64,
    delivered: f64,
    overhead: f64,
    input: f64,
}

impl CostWindow {
    /// Adds a packet, first decaying what is held by `1 − w`.
    fn add(&mut self, w: f64, busy: f64, delivered: f64, overhead: f64, input: f64) {
        let keep = 1.0 - w;
        self.busy = self.busy * keep + busy;
        self.delivered = self.delivered * keep + delivered;
        self.overhead = self.overhead * keep + overhead;
        self.input = self.input * keep + input;
    }

    /// The ratios of sums.
    fn cost(&self) -> Cost {
        Cost {
            stage: self.busy / self.delivered,
            overhead: if self.input > 0.0 {
                self.overhead / self.input
            } else {
                0.0
            },
        }
    }
}

/// Mutable state of the controller.
#[derive(Clone, Debug)]
pub(super) struct ControllerState {
    /// The cheapest sample of the warm-up: the estimate until the warm-up is over.
    warm_up: Option<Cost>,
    /// Cost samples taken; the first packets (cold caches, first page touches) are a warm-up.
    samples: u32,
    /// The sums over ≈ 100 ms of service, older packets decayed.
    slow: CostWindow,
    /// The same over ≈ 10 ms of service.
    fast: CostWindow,
    /// Service time (s) measured since the warm-up, up to `COST_WINDOW_SECS`.
    served: f64,
    /// Wall-clock arrival rate, events per second.
    rate: Option<f64>,
    window_start: Option<Instant>,
    window_events: u64,
    backlog: usize,
    gamma: f64,
    /// Thinning engaged (hysteresis state).
    thinning: bool,
    /// Shedding the backlog of the engagement (from it until a packet has nothing stale).
    shedding: bool,
    /// Consecutive packet decisions with the arrival rate alone overloading the stage.
    rate_over: u32,
    /// The backlog at the first decision of that run.
    rate_over_backlog: usize,
    /// Since when a backlog has kept the demand above the engage level, and the backlog then.
    backlog_over_since: Option<(Instant, usize)>,
    /// Consecutive packet decisions, while thinning, with the demand at or below ρ.
    under: u32,
}

/// What one decision of the hysteresis reads.
#[derive(Clone, Copy, Debug)]
struct Evidence {
    /// Utilisation of the arrival rate alone, `c·r`.
    offered: f64,
    /// `c·(r + B'/τ)`, B' the backlog beyond `steady_swing`.
    demand: f64,
    /// The same with the slow window's cost alone (what γ and the release read).
    held: f64,
    /// Events waiting, in the batcher and upstream.
    backlog: usize,
    /// One packet's input, `r·T`: how much a steady host's backlog swings.
    steady_swing: usize,
}

impl ControllerState {
    /// Nothing measured yet.
    pub(super) fn new() -> Self {
        ControllerState {
            warm_up: None,
            samples: 0,
            slow: CostWindow::default(),
            fast: CostWindow::default(),
            served: 0.0,
            rate: None,
            window_start: None,
            window_events: 0,
            backlog: 0,
            gamma: 1.0,
            thinning: false,
            shedding: false,
            rate_over: 0,
            rate_over_backlog: 0,
            backlog_over_since: None,
            under: 0,
        }
    }

    /// Whether the cost estimate is still young: less than the slow window's span of service
    /// measured since the warm-up (a stage may still be getting dearer as it fills its state).
    fn untrusted(&self) -> bool {
        self.served < COST_WINDOW_SECS
    }

    /// The slow window's estimate alone — what γ and the release read — or, until the first
    /// packet after the warm-up, the warm-up's cheapest sample.
    fn slow_cost(&self) -> Option<Cost> {
        if self.samples <= WARM_UP_PACKETS {
            self.warm_up
        } else {
            Some(self.slow.cost())
        }
    }

    /// The estimate that establishes an overload and sizes packets: the dearer of the slow and
    /// the fast window's (the warm-up's cheapest sample until the warm-up is over).
    fn cost(&self) -> Option<Cost> {
        if self.samples <= WARM_UP_PACKETS {
            self.warm_up
        } else {
            Some(self.slow.cost().dearer(self.fast.cost()))
        }
    }

    /// The keep probability now.
    pub(super) fn gamma(&self) -> f64 {
        self.gamma
    }

    /// Events the host reported waiting upstream at the last push (0 after a poll).
    pub(super) fn backlog(&self) -> usize {
        self.backlog
    }

    /// Whether the events of a packet being formed that are too old to make two spans are to be
    /// shed: from the engagement of thinning until the first packet with nothing stale, while
    /// the backlog (`queued` held events plus the host's) exceeds one packet's input — the
    /// host behind, not merely late input (a source woken late on a busy machine releases
    /// events that are old already, and dropping them would not make the host catch up).
    pub(super) fn sheds(&self, p: ControllerParams, queued: usize) -> bool {
        let steady_swing = self.rate.unwrap_or(0.0) * p.packet_time.as_secs_f64();
        self.shedding && (self.backlog + queued) as f64 > steady_swing
    }

    /// A packet formed with nothing stale in it: the backlog of the engagement is gone, and
    /// shedding ends until thinning engages again.
    pub(super) fn caught_up(&mut self) {
        self.shedding = false;
    }

    /// A packet of `n` events born at `born` reached the batcher with `backlog` more events
    /// waiting upstream.
    pub(super) fn observe_push(
        &mut self,
        p: ControllerParams,
        n: usize,
        born: Instant,
        backlog: usize,
    ) {
        // The arrival rate is measured on the packets' birth times (when the source released
        // them), not on when they reach the batcher: behind a backlog the batcher receives
        // at the stage's pace, which would hide the overload.
        self.backlog = backlog;
        // A packet born at `born` holds what arrived since the previous one: the window
        // counts the packets born after its start, over the time since its start (the
        // packet that opens the window arrived before it and is not counted).
        let start = match self.window_start {
            Some(start) => {
                self.window_events += n as u64;
                start
            }
            None => {
                self.window_start = Some(born);
                born
            }
        };
        let elapsed = born.saturating_duration_since(start).as_secs_f64();
        // The first estimate comes after 0.5 ms of birth time (a flood must be seen early:
        // behind a backlog the batcher receives birth time at the stage's pace, so at 8× a
        // 2 ms window took 13 ms of wall time, all of it in s_min packets); later windows
        // span at least 10 ms.
        let window = if self.rate.is_none() {
            FIRST_RATE_WINDOW_SECS
        } else {
            0.01
        };
        if elapsed >= window {
            let r = self.window_events as f64 / elapsed;
            let a = p.smoothing;
            self.rate = Some(self.rate.map_or(r, |old| old + a * (r - old)));
            self.window_start = Some(born);
            self.window_events = 0;
        }
    }

    /// The host was busy `busy` in the stage and `service` in all on a packet of `input` events
    /// of which `delivered` were kept: update the cost estimate.
    pub(super) fn observe_service(
        &mut self,
        busy: Duration,
        service: Duration,
        delivered: usize,
        input: usize,
    ) {
        if delivered == 0 {
            return;
        }
        let busy = busy.as_secs_f64();
        let service = service.as_secs_f64().max(busy);
        let (delivered, input) = (delivered as f64, input.max(1) as f64);
        let overhead = service - busy;
        let sample = Cost {
            stage: busy / delivered,
            overhead: overhead / input,
        };
        if self.samples < WARM_UP_PACKETS {
            // During the warm-up the smallest sample is the estimate (a preempted
            // first packet must not look like a slow stage); the windows hold what the
            // warm-up packets really took, so that once it is over the estimate follows
            // a cost that changes as the stages fill their state (a denoiser's map, for
            // one, passes more events once it has neighbours).
            self.warm_up = Some(self.warm_up.map_or(sample, |old| old.cheaper(sample)));
            self.slow.add(0.0, busy, delivered, overhead, input);
            self.fast.add(0.0, busy, delivered, overhead, input);
        } else {
            // Ratios of sums over a window of the last ≈ 100 ms of service (older packets
            // weigh less as service accumulates), because utilisation is one — every
            // preempted packet counts, but a 20 ms preemption raises the estimate by at most
            // 20%.
            self.slow.add(
                (service / COST_WINDOW_SECS).min(1.0),
                busy,
                delivered,
                overhead,
                input,
            );
            // The same over ≈ 10 ms of service: a stage whose cost rises as it fills its
            // state (a denoiser's map) leaves its cheap first packets in the slow window for
            // ≈ 100 ms of service, and near capacity an estimate biased low hides the
            // overload for as long (engagement took 40–90 ms at 1.05–1.2× on the injected
            // clock). The estimate that establishes an overload is the larger of the two
            // (a cost that rises is seen within a few packets); γ reads the slow one.
            self.fast.add(
                (service / FAST_COST_WINDOW_SECS).min(1.0),
                busy,
                delivered,
                overhead,
                input,
            );
            self.served = (self.served + service).min(COST_WINDOW_SECS);
        }
        self.samples += 1;
    }

    /// The host found its input empty until the batcher's deadline: nothing is waiting upstream.
    pub(super) fn observe_poll(&mut self) {
        self.backlog = 0;
    }

    /// The keep probability for the packet being formed, with `queued` events held in the
    /// batcher; the second value is whether thinning engaged at this decision.
    pub(super) fn decide_gamma(
        &mut self,
        p: ControllerParams,
        queued: usize,
        now: Instant,
    ) -> (f64, bool) {
        let mut engaged = false;
        let gamma = match (self.cost(), self.slow_cost()) {
            (Some(cost), Some(slow)) if cost.whole() > 0.0 && self.samples >= WARM_UP_PACKETS => {
                let rate = self.rate.unwrap_or(0.0);
                // Events waiting: in the batcher, and upstream (as the host reports).
                let backlog = self.backlog + queued;
                // A host's backlog swings by up to about one packet's input at a steady rate
                // (input queues while a packet is served, the batcher fills the next), so
                // only a backlog beyond that can show the stage falling behind, and only
                // that is to be drained.
                let steady_swing = (rate * p.packet_time.as_secs_f64()) as usize;
                let excess = backlog.saturating_sub(steady_swing) as f64;
                // Demand: the host's utilisation if everything were kept, with the excess
                // backlog to be drained over τ.
                let wanted = rate + excess / p.drain_horizon.as_secs_f64();
                let demand = cost.whole() * wanted;
                // γ and the release read the slow window alone: the larger, fast estimate
                // is what establishes an overload soon, but as the larger of two noisy
                // ratios it is biased high, and each preemption would thin more.
                let held = slow.whole() * wanted;
                engaged = self.decide(
                    p,
                    Evidence {
                        offered: cost.whole() * rate,
                        demand,
                        held,
                        backlog,
                        steady_swing,
                    },
                    now,
                );
                let stage_demand = slow.stage * wanted;
                if self.thinning && stage_demand > 0.0 {
                    // The stage at ρ, as long as the host's work on every input event fits
                    // beside it under HOST_CEILING.
                    let share = p
                        .target_utilisation
                        .min(HOST_CEILING - slow.overhead * wanted);
                    (share / stage_demand).clamp(p.gamma_floor, 1.0)
                } else {
                    1.0
                }
            }
            _ => 1.0,
        };
        self.gamma = gamma;
        (gamma, engaged)
    }

    /// Input events per packet, `r·T` — but during the warm-up `s_min`; while the cost
    /// estimate is young and thinning has not engaged, `s_min` too (an overload may not be
    /// established yet, and the events that wait for the decision are late by a shorter
    /// span); and while not thinning at most what the host processes in T (`T/c`), so that
    /// the packets that establish an overload are short and the backlog they leave small.
    pub(super) fn target(&self, p: ControllerParams) -> usize {
        let t = p.packet_time.as_secs_f64();
        let mut n = self.rate.unwrap_or(0.0) * t;
        match self.cost() {
            _ if self.samples < WARM_UP_PACKETS => n = 0.0,
            _ if !self.thinning && self.untrusted() => n = 0.0,
            Some(cost) if !self.thinning && cost.whole() > 0.0 => n = n.min(t / cost.whole()),
            _ => {}
        }
        (n as usize).clamp(p.s_min.max(1), p.s_max.max(1))
    }

    /// The hysteresis: thinning starts when the arrival rate alone overloads the stage
    /// (`c·r > engage`) over `engage_packets` consecutive decisions with a backlog beyond
    /// `steady_swing` that has grown by half of it since the first of them, or when a backlog
    /// keeps the demand `c·(r + B'/τ)` above `engage` for `engage_backlog_after` *and has not
    /// shrunk* over that window *and exceeds `steady_swing`* (the backlog a host shows at a
    /// steady rate, one packet's input: below it, "not shrunk" is sampling noise) — a backlog left by a
    /// preemption drains on its own, however long the preemption was, while one that grows means
    /// the stage cannot keep up; it stops after `release_packets` consecutive decisions with the
    /// demand at or below ρ.
    fn decide(&mut self, p: ControllerParams, e: Evidence, now: Instant) -> bool {
        let Evidence {
            offered,
            demand,
            held,
            backlog,
            steady_swing,
        } = e;
        if self.thinning {
            self.under = if held <= p.target_utilisation {
                self.under + 1
            } else {
                0
            };
            if self.under >= p.release_packets.max(1) {
                self.thinning = false;
                self.shedding = false;
                self.under = 0;
            }
            return false;
        }
        self.rate_over = if offered > p.engage_utilisation {
            if self.rate_over == 0 {
                self.rate_over_backlog = backlog;
            }
            self.rate_over + 1
        } else {
            0
        };
        // A rate overload shows as a backlog that grows — by more than the half packet of input
        // a host's sampling swings by: one left by a preemption shrinks once the host runs
        // again, even while the cost estimate still carries the preempted packet.
        let rate_overload = self.rate_over >= p.engage_packets.max(1)
            && backlog > steady_swing
            && backlog >= self.rate_over_backlog + steady_swing / 2;
        let mut backlog_sustained = false;
        if demand > p.engage_utilisation {
            let (since, then) = *self.backlog_over_since.get_or_insert((now, backlog));
            if now.saturating_duration_since(since) >= p.engage_backlog_after {
                if backlog >= then && backlog > steady_swing {
                    backlog_sustained = true;
                } else {
                    // Draining: watch the next window.
                    self.backlog_over_since = Some((now, backlog));
                }
            }
        } else {
            self.backlog_over_since = None;
        }
        if rate_overload || backlog_sustained {
            self.thinning = true;
            self.shedding = true;
            self.rate_over = 0;
            self.backlog_over_since = None;
            self.under = 0;
            return true;
        }
        false
    }
}
