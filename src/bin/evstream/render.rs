//! `evstream render`: draw what a stage does on a recording, to PNG. One mode per subcommand,
//! each in its own file.

use clap::Subcommand;

use crate::CliError;
use crate::render_attention::{self, ApmArgs, SaliencyArgs};

/// What to draw.
#[derive(Debug, Subcommand)]
pub(crate) enum RenderCommand {
    /// The Attention Priority Map Ω (paper 002 Fig. 4) beside the recent events and the
    /// recent events APM lets through.
    Apm(ApmArgs),
    /// The recent events beside those a sampling pipeline (default `saliency`) keeps.
    Saliency(SaliencyArgs),
}

pub(crate) fn render(command: RenderCommand) -> Result<(), CliError> {
    match command {
        RenderCommand::Apm(args) => render_attention::apm(args),
        RenderCommand::Saliency(args) => render_attention::saliency(args),
    }
}
