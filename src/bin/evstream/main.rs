//! The `evstream` command line: run a pipeline on a recording, describe a recording, convert a
//! recording to another format, list the stages a pipeline spec can name.
//!
//! Exit codes: 0 success; 1 the data were bad (a malformed line, an event off the sensor — the
//! events before it were processed and the outputs written); 2 usage errors (bad flags, unknown
//! stages, unsupported formats); 3 I/O errors.

mod convert;
mod detections;
mod info;
mod input;
mod output;
mod png;
mod render;
mod render_attention;
mod render_detections;
mod run;
mod sim;
mod sim_flight;
mod sim_scene;
mod slam;
mod source;
mod stats;
mod threaded;
mod tune;
mod vio;

use std::fmt;
use std::path::Path;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Event-camera streams through composable perception stages.
#[derive(Debug, Parser)]
#[command(name = "evstream", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a pipeline over a recording (default: the bundled sample through `baf`).
    Run(run::RunArgs),
    /// Print sensor size, event count, duration, mean rate and polarity balance of a recording.
    Info(info::InfoArgs),
    /// Convert a recording to another format (chosen by the output's extension).
    Convert(convert::ConvertArgs),
    /// List the stages a pipeline spec can name, with their parameters and defaults.
    Stages,
    /// Write synthetic recordings with known content.
    #[command(subcommand)]
    Sim(sim::SimCommand),
    /// Draw what a pipeline sees to PNG.
    #[command(subcommand)]
    Render(render::RenderCommand),
    /// FastSLAM (1.0, 2.0, H∞, PSO & H∞) over a planar range–bearing log; prints one JSON line.
    Slam(slam::SlamArgs),
    /// Tune the `intrusion` pipeline's Table 2 parameters (paper 002) by simulated annealing on
    /// labelled episodes; prints the tuned spec as the last line of standard output.
    Tune(tune::TuneArgs),
}

/// An error and the exit code it maps to.
#[derive(Debug)]
pub(crate) struct CliError {
    message: String,
    code: u8,
}

impl CliError {
    pub(crate) fn usage(message: impl Into<String>) -> Self {
        CliError {
            message: message.into(),
            code: 2,
        }
    }

    pub(crate) fn data(message: impl Into<String>) -> Self {
        CliError {
            message: message.into(),
            code: 1,
        }
    }

    pub(crate) fn input(path: &Path, e: impl fmt::Display) -> Self {
        CliError {
            message: format!("{}: {e}", path.display()),
            code: 3,
        }
    }

    pub(crate) fn output(path: &Path, e: impl fmt::Display) -> Self {
        CliError {
            message: format!("writing {}: {e}", path.display()),
            code: 3,
        }
    }
}

fn stages() {
    let registry = evstream::spec::Registry::standard();
    println!("Stages (chain with `->` or `,`; a bare name uses the defaults):\n");
    for info in registry.stages() {
        println!("{}\n    {}", info.name, info.summary);
        for p in (info.params)() {
            println!("    {:<14} default {:<10} {}", p.name, p.default, p.doc);
        }
        println!();
    }
    println!("Default pipeline: {}", evstream::spec::DEFAULT_PIPELINE);
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run::run(args),
        Command::Info(args) => info::info(args),
        Command::Convert(args) => convert::convert(args),
        Command::Sim(command) => sim::sim(command),
        Command::Render(command) => render::render(command),
        Command::Slam(args) => slam::slam(args),
        Command::Tune(args) => tune::tune(args),
        Command::Stages => {
            stages();
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("evstream: {}", e.message);
            ExitCode::from(e.code)
        }
    }
}
