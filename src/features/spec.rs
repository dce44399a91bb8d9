//! The features' entries in the spec [`Registry`]: every stage with all its parameters.

use alloc::boxed::Box;
use alloc::string::ToString;

use super::arc_star::{ArcStar, ArcStarParams};
use super::fa_harris::{FaHarris, FaHarrisParams};
use crate::params::ParamError;
use crate::spec::{ParamDoc, Registry, SpecError, StageInfo};

fn spec_err(p: &crate::spec::ParamReader<'_>, e: ParamError) -> SpecError {
    SpecError::new(p.spec().position, e.to_string())
}

/// Registers `fa_harris` and `arc_star` (and the other feature stages) in `r`.
pub fn register_stages(r: &mut Registry) {
    r.register(StageInfo {
        name: "fa_harris",
        summary: "FA-Harris corners (Li et al. 2019), exactly as the reference code: keeps the \
                  events it flags as corners",
        params: || {
            let d = FaHarrisParams::default();
            alloc::vec![
                ParamDoc::new(
                    "filter_us",
                    d.filter.as_micros(),
                    "same-polarity filter window, microseconds (>= 0)"
                ),
                ParamDoc::new("threshold", d.threshold, "Harris score threshold (R > threshold)"),
            ]
        },
        build: |p, ctx| {
            let d = FaHarrisParams::default();
            let params = FaHarrisParams {
                filter: p.micros("filter_us", d.filter)?,
                threshold: p.get("threshold", d.threshold)?,
            };
            let stage = FaHarris::new(ctx.sensor, params).map_err(|e| spec_err(p, e))?;
            Ok(Box::new(stage))
        },
    });
    r.register(StageInfo {
        name: "arc_star",
        summary: "Arc* corners (Alzugaray & Chli 2018), exactly as the reference code: keeps \
                  the events it flags as corners",
        params: || {
            let d = ArcStarParams::default();
            alloc::vec![ParamDoc::new(
                "filter_us",
                d.filter.as_micros(),
                "same-polarity filter window, microseconds (>= 0)"
            )]
        },
        build: |p, ctx| {
            let d = ArcStarParams::default();
            let params = ArcStarParams {
                filter: p.micros("filter_us", d.filter)?,
            };
            let stage = ArcStar::new(ctx.sensor, params).map_err(|e| spec_err(p, e))?;
            Ok(Box::new(stage))
        },
    });
}
