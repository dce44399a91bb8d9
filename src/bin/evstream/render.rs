//! `evstream render`: draw what a stage does on a recording, to PNG. One mode per subcommand,
//! each in its own file.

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
    /// The IM pipeline's feature tracks (green), clusters (yellow), reported intruders
    /// (magenta, with the centroid) and ground truth (`--labels`, cyan) over the events of one
    /// 100 ms window (ON red, OFF blue).
    Detections(DetectionsArgs),
}

pub(crate) fn render(command: RenderCommand) -> Result<(), CliError> {
    match command {
        RenderCommand::Apm(args) => render_attention::apm(args),
        RenderCommand::Saliency(args) => render_attention::saliency(args),
        RenderCommand::Detections(args) => render_detections::detections(args),
    }
}
