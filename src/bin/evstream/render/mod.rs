//! `evstream render`: draw what a stage does, or what an estimator found, to PNG. One mode per
//! subcommand, each in its own file; all write through the dependency-free `crate::png`.

mod trajectory;

use clap::Subcommand;

use crate::CliError;
use crate::render_attention::{self, ApmArgs, SaliencyArgs};
use crate::render_detections::{self, DetectionsArgs};

/// What to draw.
#[derive(Debug, Subcommand)]
pub(crate) enum RenderCommand {
    /// The Attention Priority Map Ω (paper 002 Fig. 4) beside the recent events and the
    /// recent events APM lets through.
    Apm(ApmArgs),
    /// The recent events beside those a sampling pipeline (default `saliency`) keeps.
    Saliency(SaliencyArgs),
    /// An estimated trajectory against the ground truth (TUM or ECD groundtruth files).
    Trajectory(trajectory::TrajectoryArgs),
    /// The IM pipeline's feature tracks (green), clusters (yellow), reported intruders
    /// (magenta, with the centroid) and ground truth (`--labels`, cyan) over the events of one
    /// 100 ms window (ON red, OFF blue).
    Detections(DetectionsArgs),
}

pub(crate) fn render(command: RenderCommand) -> Result<(), CliError> {
    match command {
        RenderCommand::Apm(args) => render_attention::apm(args),
        RenderCommand::Saliency(args) => render_attention::saliency(args),
        RenderCommand::Trajectory(args) => trajectory::render(args),
        RenderCommand::Detections(args) => render_detections::detections(args),
    }
}
