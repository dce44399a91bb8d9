//! The [`Registry`] of named stages a spec can use, and the typed reading of their parameters.

use alloc::boxed::Box;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::fmt;
use core::str::FromStr;

use super::{PipelineSpec, SpecError, StageSpec};
use crate::event::{Event, SensorSize, TimeDelta};
use crate::filter::apm::{Apm, ApmParams};
use crate::filter::baf::{BackgroundActivity, BafParams};
use crate::filter::femf8n::{Femf8n, Femf8nParams};
use crate::filter::hot_pixel::{HotPixel, HotPixelParams};
use crate::filter::knoise::{KNoise, KNoiseParams};
use crate::filter::refractory::{Refractory, RefractoryParams};
use crate::filter::saliency::{Saliency, SaliencyParams};
use crate::filter::stcf::{Stcf, StcfParams};
use crate::params::ParamError;
use crate::stage::{BoxedStage, Chain};

/// What a stage builder knows about the run it is built for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BuildContext {
    /// The sensor the events come from.
    pub sensor: SensorSize,
}

/// One parameter of a registered stage, for help texts.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParamDoc {
    /// Its key in specs.
    pub name: &'static str,
    /// Its default, as spec text.
    pub default: String,
    /// What it means, with its unit.
    pub doc: &'static str,
}

impl ParamDoc {
    /// A parameter `name` with `default` and a one-line `doc`.
    pub fn new(name: &'static str, default: impl fmt::Display, doc: &'static str) -> Self {
        ParamDoc {
            name,
            default: alloc::format!("{default}"),
            doc,
        }
    }
}

/// Builds one stage from its parameters.
pub type BuildFn = fn(&mut ParamReader<'_>, &BuildContext) -> Result<BoxedStage<Event>, SpecError>;

/// A stage that specs can name.
#[derive(Clone, Debug)]
pub struct StageInfo {
    /// Its name in specs and stats.
    pub name: &'static str,
    /// One line on what it does.
    pub summary: &'static str,
    /// Its parameters with their defaults (a function, so the defaults come from the stage's
    /// own `Default` and cannot drift).
    pub params: fn() -> Vec<ParamDoc>,
    /// Its builder.
    pub build: BuildFn,
}

/// Typed access to a stage's `key=value` parameters. Every key must be read by the builder;
/// [`Registry::build`] rejects keys nobody read, so a misspelt parameter is an error, not a
/// silently ignored default.
#[derive(Debug)]
pub struct ParamReader<'a> {
    spec: &'a StageSpec,
    used: Vec<bool>,
}

impl<'a> ParamReader<'a> {
    fn new(spec: &'a StageSpec) -> Self {
        ParamReader {
            spec,
            used: alloc::vec![false; spec.params.len()],
        }
    }

    /// The raw text of `key`, if given.
    pub fn raw(&mut self, key: &str) -> Option<&'a str> {
        let i = self.spec.params.iter().position(|(k, _)| k == key)?;
        self.used[i] = true;
        Some(self.spec.params[i].1.as_str())
    }

    /// `key` parsed as `T`, or `default` if not given.
    pub fn get<T: FromStr>(&mut self, key: &str, default: T) -> Result<T, SpecError> {
        match self.raw(key) {
            None => Ok(default),
            Some(text) => text.parse().map_err(|_| {
                SpecError::new(
                    self.spec.position,
                    alloc::format!(
                        "{}: `{key}={text}` is not a valid {}",
                        self.spec.name,
                        core::any::type_name::<T>()
                    ),
                )
            }),
        }
    }

    /// `key` as integer microseconds, or `default`.
    pub fn micros(&mut self, key: &str, default: TimeDelta) -> Result<TimeDelta, SpecError> {
        self.get(key, default.as_micros())
            .map(TimeDelta::from_micros)
    }

    /// The stage spec being read.
    pub fn spec(&self) -> &StageSpec {
        self.spec
    }

    fn check_all_used(&self, known: &[ParamDoc]) -> Result<(), SpecError> {
        match self.used.iter().position(|u| !u) {
            None => Ok(()),
            Some(i) => {
                let names: Vec<&str> = known.iter().map(|p| p.name).collect();
                Err(SpecError::new(
                    self.spec.position,
                    alloc::format!(
                        "{} has no parameter `{}` (it has: {})",
                        self.spec.name,
                        self.spec.params[i].0,
                        if names.is_empty() {
                            "none".to_string()
                        } else {
                            names.join(", ")
                        }
                    ),
                ))
            }
        }
    }
}

/// The stages specs can name. [`Registry::standard`] holds every stage of this crate; a program
/// can [`register`](Registry::register) its own.
#[derive(Clone, Debug)]
pub struct Registry {
    stages: Vec<StageInfo>,
}

/// The pipeline `evstream run` uses when none is given.
pub const DEFAULT_PIPELINE: &str = "baf";

impl Registry {
    /// A registry with no stages.
    pub fn empty() -> Self {
        Registry { stages: Vec::new() }
    }

    /// Every stage of this crate.
    pub fn standard() -> Self {
        let mut r = Registry::empty();
        r.register(StageInfo {
            name: "baf",
            summary: "background-activity filter, dv-processing semantics: keep an event if one of \
                      its 8 neighbours fired less than window_us before",
            params: || {
                let d = BafParams::default();
                alloc::vec![ParamDoc::new(
                    "window_us",
                    d.window.as_micros(),
                    "support window, microseconds (> 0)"
                )]
            },
            build: |p, ctx| {
                let d = BafParams::default();
                let params = BafParams {
                    window: p.micros("window_us", d.window)?,
                };
                let stage = BackgroundActivity::new(ctx.sensor, params)
                    .map_err(|e| SpecError::new(p.spec().position, e.to_string()))?;
                Ok(Box::new(stage))
            },
        });
        register_denoisers(&mut r);
        r.register(apm_info());
        r.register(saliency_info());
        crate::features::register_stages(&mut r);
        r
    }

    /// Adds (or replaces, by name) a stage.
    pub fn register(&mut self, info: StageInfo) {
        match self.stages.iter_mut().find(|s| s.name == info.name) {
            Some(existing) => *existing = info,
            None => self.stages.push(info),
        }
    }

    /// The registered stages, in registration order.
    pub fn stages(&self) -> &[StageInfo] {
        &self.stages
    }

    /// The stage registered as `name`.
    pub fn get(&self, name: &str) -> Option<&StageInfo> {
        self.stages.iter().find(|s| s.name == name)
    }

    /// Builds one stage.
    pub fn build_stage(
        &self,
        spec: &StageSpec,
        ctx: &BuildContext,
    ) -> Result<BoxedStage<Event>, SpecError> {
        let info = self.get(&spec.name).ok_or_else(|| {
            let names: Vec<&str> = self.stages.iter().map(|s| s.name).collect();
            SpecError::new(
                spec.position,
                alloc::format!(
                    "unknown stage `{}` (known: {})",
                    spec.name,
                    names.join(", ")
                ),
            )
        })?;
        let mut reader = ParamReader::new(spec);
        let stage = (info.build)(&mut reader, ctx)?;
        reader.check_all_used(&(info.params)())?;
        Ok(stage)
    }

    /// Reads the parameters of `spec` with `read`, as [`build_stage`](Self::build_stage) does
    /// (unknown stage and unread keys are errors): for hosts that build a registered stage's
    /// concrete type themselves (the CLI's `intrusion` with `--detections`).
    pub fn read_params<T>(
        &self,
        spec: &StageSpec,
        read: impl FnOnce(&mut ParamReader<'_>) -> Result<T, SpecError>,
    ) -> Result<T, SpecError> {
        let info = self.get(&spec.name).ok_or_else(|| {
            SpecError::new(
                spec.position,
                alloc::format!("unknown stage `{}`", spec.name),
            )
        })?;
        let mut reader = ParamReader::new(spec);
        let value = read(&mut reader)?;
        reader.check_all_used(&(info.params)())?;
        Ok(value)
    }

    /// Builds a whole pipeline as a timed [`Chain`], each stage named as in the spec.
    pub fn build(
        &self,
        spec: &PipelineSpec,
        ctx: &BuildContext,
    ) -> Result<Chain<Event>, SpecError> {
        let mut chain = Chain::new();
        for stage in &spec.stages {
            chain.push(stage.name.clone(), self.build_stage(stage, ctx)?);
        }
        Ok(chain)
    }

    /// Parses `text` and builds it.
    pub fn build_text(&self, text: &str, ctx: &BuildContext) -> Result<Chain<Event>, SpecError> {
        self.build(&super::parse(text)?, ctx)
    }
}

/// A parameter error at the position of the stage being built.
fn at(p: &ParamReader<'_>, e: ParamError) -> SpecError {
    SpecError::new(p.spec().position, e.to_string())
}

/// The denoising family beyond `baf`: `stcf`, `knoise`, `refractory`, `hot_pixel`, `femf8n`.
fn register_denoisers(r: &mut Registry) {
    r.register(StageInfo {
        name: "stcf",
        summary: "spatiotemporal correlation filter (Guo & Delbruck 2023, jAER semantics): keep an \
                  event if at least k pixels of its neighbourhood fired less than window_us before",
        params: || {
            let d = StcfParams::default();
            alloc::vec![
                ParamDoc::new(
                    "window_us",
                    d.window.as_micros(),
                    "correlation window, microseconds (> 0)"
                ),
                ParamDoc::new(
                    "k",
                    d.k,
                    "supporting pixels needed (1..=8, 1..=9 with own_pixel)"
                ),
                ParamDoc::new(
                    "polarity",
                    d.polarity,
                    "a supporter's last event must have the event's polarity (true/false)"
                ),
                ParamDoc::new(
                    "own_pixel",
                    d.own_pixel,
                    "the event's own pixel may support it (true/false)"
                ),
            ]
        },
        build: |p, ctx| {
            let d = StcfParams::default();
            let params = StcfParams {
                window: p.micros("window_us", d.window)?,
                k: p.get("k", d.k)?,
                polarity: p.get("polarity", d.polarity)?,
                own_pixel: p.get("own_pixel", d.own_pixel)?,
            };
            Ok(Box::new(
                Stcf::new(ctx.sensor, params).map_err(|e| at(p, e))?,
            ))
        },
    });
    r.register(StageInfo {
        name: "knoise",
        summary: "dv-processing's KNoiseFilter exactly (Khodamoradi & Kastner): one memory cell per \
                  column and per row; keep an event if a cell within ±1 holds a same-polarity event \
                  at most window_us old",
        params: || {
            let d = KNoiseParams::default();
            alloc::vec![ParamDoc::new(
                "window_us",
                d.window.as_micros(),
                "support window, microseconds, inclusive (> 0)"
            )]
        },
        build: |p, ctx| {
            let d = KNoiseParams::default();
            let params = KNoiseParams {
                window: p.micros("window_us", d.window)?,
            };
            Ok(Box::new(KNoise::new(ctx.sensor, params).map_err(|e| at(p, e))?))
        },
    });
    r.register(StageInfo {
        name: "refractory",
        summary: "refractory filter (libcaer semantics): drop an event if its pixel fired less than \
                  period_us before",
        params: || {
            let d = RefractoryParams::default();
            alloc::vec![ParamDoc::new(
                "period_us",
                d.period.as_micros(),
                "refractory period, microseconds (> 0)"
            )]
        },
        build: |p, ctx| {
            let d = RefractoryParams::default();
            let params = RefractoryParams {
                period: p.micros("period_us", d.period)?,
            };
            Ok(Box::new(
                Refractory::new(ctx.sensor, params).map_err(|e| at(p, e))?,
            ))
        },
    });
    r.register(StageInfo {
        name: "hot_pixel",
        summary: "hot-pixel filter (libcaer semantics): count events per pixel over the first \
                  calibration_us, then drop pixels that had at least min_count",
        params: || {
            let d = HotPixelParams::default();
            alloc::vec![
                ParamDoc::new(
                    "calibration_us",
                    d.calibration.as_micros(),
                    "calibration window from the first event, microseconds (> 0)"
                ),
                ParamDoc::new(
                    "min_count",
                    d.min_count,
                    "events during calibration that make a pixel hot (>= 1)"
                ),
                ParamDoc::new(
                    "pass_during_calibration",
                    d.pass_during_calibration,
                    "pass events while calibrating (true) or drop them (false)"
                ),
            ]
        },
        build: |p, ctx| {
            let d = HotPixelParams::default();
            let params = HotPixelParams {
                calibration: p.micros("calibration_us", d.calibration)?,
                min_count: p.get("min_count", d.min_count)?,
                pass_during_calibration: p
                    .get("pass_during_calibration", d.pass_during_calibration)?,
            };
            Ok(Box::new(
                HotPixel::new(ctx.sensor, params).map_err(|e| at(p, e))?,
            ))
        },
    });
    r.register(StageInfo {
        name: "femf8n",
        summary: "FEMF-8N (paper 004): keep an event if its 8-neighbourhood's polarity vectors \
                  match the previous window's (Hamming distance <= t_dist); events leave at most one \
                  window late",
        params: || {
            let d = Femf8nParams::default();
            alloc::vec![
                ParamDoc::new(
                    "window_us",
                    d.window.as_micros(),
                    "window length, microseconds (> 0)"
                ),
                ParamDoc::new("k", d.k, "polarity-vector length per pixel (1..=16)"),
                ParamDoc::new(
                    "t_dist",
                    d.t_dist,
                    "Hamming-distance threshold (< 8k); default 8k - 1 for the k given"
                ),
            ]
        },
        build: |p, ctx| {
            let d = Femf8nParams::default();
            let k = p.get("k", d.k)?;
            let with_k = Femf8nParams::with_k(k);
            let params = Femf8nParams {
                window: p.micros("window_us", d.window)?,
                k,
                t_dist: p.get("t_dist", with_k.t_dist)?,
            };
            Ok(Box::new(Femf8n::new(ctx.sensor, params).map_err(|e| at(p, e))?))
        },
    });
}

/// `apm`: the Attention Priority Map (paper 002 §IV-C).
fn apm_info() -> StageInfo {
    StageInfo {
        name: "apm",
        summary: "attention priority map (paper 002 §IV-C): keep an event if the map of the last \
                  n_a events' distance-weighted windows, normalised by its maximum, is >= omega \
                  at its pixel",
        params: || {
            let d = ApmParams::default();
            alloc::vec![
                ParamDoc::new("l", d.l, "window size, pixels (5..=40)"),
                ParamDoc::new("n_a", d.n_a, "events in the map's buffer (50..=500)"),
                ParamDoc::new("omega", d.omega, "threshold on the normalised map (0..=1)"),
            ]
        },
        build: |p, ctx| {
            let d = ApmParams::default();
            let params = ApmParams {
                l: p.get("l", d.l)?,
                n_a: p.get("n_a", d.n_a)?,
                omega: p.get("omega", d.omega)?,
            };
            let stage = Apm::new(ctx.sensor, params)
                .map_err(|e| SpecError::new(p.spec().position, e.to_string()))?;
            Ok(Box::new(stage))
        },
    }
}

/// `saliency`: saliency temporal sampling (paper 000 §3.5).
fn saliency_info() -> StageInfo {
    StageInfo {
        name: "saliency",
        summary: "saliency temporal sampling (paper 000 §3.5): keep an event if \
                  S = dt/sigma_t * (|dx|+|dy|)/sigma_xy to its predecessor (the latest event in \
                  its neighbourhood) is > tau; tau adapts to keep a fraction `keep` of the events, \
                  or is fixed when only `tau` is given",
        params: || {
            let d = SaliencyParams::default();
            alloc::vec![
                ParamDoc::new(
                    "sigma_t_us",
                    d.sigma_t.as_micros(),
                    "time scale, microseconds (> 0)"
                ),
                ParamDoc::new("sigma_xy", d.sigma_xy, "spatial scale, pixels (> 0)"),
                ParamDoc::new("radius", d.radius, "neighbourhood radius, pixels (1..=7)"),
                ParamDoc::new("tau", d.tau, "threshold; the initial one when adaptive"),
                ParamDoc::new(
                    "keep",
                    d.keep.unwrap_or(1.0),
                    "target fraction kept (0 < keep <= 1); omit and give tau for a fixed tau"
                ),
                ParamDoc::new("rate", d.rate, "adaptation rate per event (0 < rate <= 1)"),
            ]
        },
        build: |p, ctx| {
            let d = SaliencyParams::default();
            let keep = p.raw("keep").is_some();
            let tau = p.raw("tau").is_some();
            let rate = p.raw("rate").is_some();
            if tau && !keep && rate {
                return Err(SpecError::new(
                    p.spec().position,
                    "saliency: `rate` needs `keep` (with `tau` alone the threshold is fixed)",
                ));
            }
            let params = SaliencyParams {
                sigma_t: p.micros("sigma_t_us", d.sigma_t)?,
                sigma_xy: p.get("sigma_xy", d.sigma_xy)?,
                radius: p.get("radius", d.radius)?,
                tau: p.get("tau", d.tau)?,
                keep: if tau && !keep {
                    None
                } else {
                    Some(p.get("keep", d.keep.unwrap_or(1.0))?)
                },
                rate: p.get("rate", d.rate)?,
            };
            let stage = Saliency::new(ctx.sensor, params)
                .map_err(|e| SpecError::new(p.spec().position, e.to_string()))?;
            Ok(Box::new(stage))
        },
    }
}

impl Default for Registry {
    fn default() -> Self {
        Registry::standard()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;
    use crate::stage::{Stage, run_to_end};

    fn ctx() -> BuildContext {
        BuildContext {
            sensor: SensorSize::DAVIS240,
        }
    }

    #[test]
    fn builds_baf_with_and_without_parameters() {
        let r = Registry::standard();
        let mut bare = r.build_text("baf", &ctx()).unwrap();
        let mut tuned = r.build_text("baf(window_us=100)", &ctx()).unwrap();
        let events = [
            Event::new(Timestamp(1_000_000), 5, 5, true),
            Event::new(Timestamp(1_000_500), 6, 5, true),
        ];
        assert_eq!(run_to_end(&mut bare, &events), [events[1]]);
        assert!(run_to_end(&mut tuned, &events).is_empty());
        let mut names = Vec::new();
        tuned.visit_stats(&mut |n, s| names.push((n.to_string(), *s)));
        assert_eq!(names[0].0, "baf");
        assert_eq!(names[0].1.items_in, 2);
    }

    #[test]
    fn unknown_stages_parameters_and_bad_values_are_errors() {
        let r = Registry::standard();
        let e = r.build_text("baf -> bfa", &ctx()).unwrap_err();
        assert!(e.message.contains("unknown stage `bfa`"), "{e}");
        assert_eq!(e.position, 7);
        let e = r.build_text("baf(window=5)", &ctx()).unwrap_err();
        assert!(e.message.contains("no parameter `window`"), "{e}");
        assert!(e.message.contains("window_us"), "{e}");
        let e = r.build_text("baf(window_us=2ms)", &ctx()).unwrap_err();
        assert!(e.message.contains("not a valid"), "{e}");
        let e = r.build_text("baf(window_us=0)", &ctx()).unwrap_err();
        assert!(e.message.contains("out of range"), "{e}");
    }

    #[test]
    fn the_denoisers_are_registered_with_their_parameters() {
        let r = Registry::standard();
        for (name, params) in [
            ("stcf", &["window_us", "k", "polarity", "own_pixel"][..]),
            ("knoise", &["window_us"]),
            ("refractory", &["period_us"]),
            (
                "hot_pixel",
                &["calibration_us", "min_count", "pass_during_calibration"],
            ),
            ("femf8n", &["window_us", "k", "t_dist"]),
        ] {
            let info = r
                .get(name)
                .unwrap_or_else(|| panic!("{name} is not registered"));
            let names: Vec<&str> = (info.params)().iter().map(|p| p.name).collect();
            assert_eq!(names, params, "{name}");
        }
        let mut chain = r
            .build_text(
                "hot_pixel(min_count=50) -> refractory(period_us=10) -> knoise -> \
                 stcf(k=1, polarity=false) -> femf8n(k=10, window_us=5000)",
                &ctx(),
            )
            .unwrap();
        assert_eq!(chain.len(), 5);
        let mut names = Vec::new();
        run_to_end(&mut chain, &[Event::new(Timestamp(5), 1, 1, true)]);
        chain.visit_stats(&mut |n, _| names.push(n.to_string()));
        assert_eq!(
            names,
            ["hot_pixel", "refractory", "knoise", "stcf", "femf8n"]
        );
        for bad in [
            "stcf(k=9)",
            "stcf(polarity=yes)",
            "femf8n(k=2, t_dist=16)",
            "femf8n(k=0)",
            "hot_pixel(min_count=0)",
            "refractory(period_us=-1)",
            "knoise(window_us=0)",
        ] {
            assert!(r.build_text(bad, &ctx()).is_err(), "{bad}");
        }
        // femf8n's t_dist default follows k.
        assert!(r.build_text("femf8n(k=10, t_dist=79)", &ctx()).is_ok());
        assert!(r.build_text("femf8n(k=10, t_dist=80)", &ctx()).is_err());
    }

    #[test]
    fn every_registered_stage_builds_bare_and_with_its_documented_defaults() {
        let r = Registry::standard();
        for info in r.stages() {
            r.build_text(info.name, &ctx()).unwrap();
            let explicit: Vec<String> = (info.params)()
                .iter()
                .map(|p| alloc::format!("{}={}", p.name, p.default))
                .collect();
            let text = alloc::format!("{}({})", info.name, explicit.join(", "));
            r.build_text(&text, &ctx())
                .unwrap_or_else(|e| panic!("{text}: {e}"));
        }
    }
}
