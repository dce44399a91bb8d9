//! `evstream render`: results drawn as PNG images. Each subcommand lives in its own file.

mod png;
mod trajectory;

use clap::Subcommand;

use crate::CliError;

/// What to draw.
#[derive(Debug, Subcommand)]
pub(crate) enum RenderCommand {
    /// An estimated trajectory against the ground truth (TUM or ECD groundtruth files).
    Trajectory(trajectory::TrajectoryArgs),
}

pub(crate) fn render(command: RenderCommand) -> Result<(), CliError> {
    match command {
        RenderCommand::Trajectory(a) => trajectory::render(a),
    }
}
