//! Writers chosen by the output file's extension.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use evstream::event::{Event, ImuSample, SensorSize};
use evstream::io::aedat4::{Aedat4Options, Aedat4Writer, Compression};
use evstream::io::csv::CsvWriter;
use evstream::io::ecd::EcdWriter;
use evstream::io::prophesee::Evt2Writer;

use crate::CliError;

/// The extensions `--output` and `convert` accept.
const OUTPUT_FORMATS: &str =
    ".txt (ECD text), .csv (t,x,y,p in µs), .raw (Prophesee EVT 2.0), .aedat4 (AEDAT 4.0, LZ4)";

/// An open output.
pub(crate) enum Output {
    Ecd(EcdWriter<BufWriter<File>>),
    Csv(CsvWriter<BufWriter<File>>),
    Evt2(Evt2Writer<BufWriter<File>>),
    Aedat4(Box<Aedat4Writer<BufWriter<File>>>),
}

impl Output {
    /// Creates `path` for a camera of `sensor`; `imu`: the AEDAT4 output gets an IMU stream;
    /// `compression`: of AEDAT4 packets.
    pub(crate) fn create(
        path: &Path,
        sensor: SensorSize,
        imu: bool,
        compression: Compression,
    ) -> Result<Output, CliError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let unsupported = || {
            CliError::usage(format!(
                "{}: unsupported output format (writes {OUTPUT_FORMATS})",
                path.display()
            ))
        };
        let ext = ext.ok_or_else(unsupported)?;
        if !matches!(ext.as_str(), "txt" | "csv" | "raw" | "aedat4") {
            return Err(unsupported());
        }
        let file = BufWriter::new(File::create(path).map_err(|e| CliError::output(path, e))?);
        let io = |e| CliError::output(path, e);
        Ok(match ext.as_str() {
            "txt" => Output::Ecd(EcdWriter::new(file)),
            "csv" => Output::Csv(CsvWriter::new(file).map_err(io)?),
            "raw" => Output::Evt2(Evt2Writer::new(file, sensor).map_err(io)?),
            _ => {
                let options = Aedat4Options {
                    imu,
                    compression,
                    ..Aedat4Options::default()
                };
                Output::Aedat4(Box::new(
                    Aedat4Writer::new(file, sensor, options).map_err(io)?,
                ))
            }
        })
    }

    pub(crate) fn write(&mut self, events: &[Event]) -> std::io::Result<()> {
        match self {
            Output::Ecd(w) => w.write_events(events),
            Output::Csv(w) => w.write_events(events),
            Output::Evt2(w) => w.write_events(events),
            Output::Aedat4(w) => w.write_events(events),
        }
    }

    /// Writes IMU samples where the format holds them (AEDAT4 with an IMU stream); elsewhere
    /// they are dropped and `false` is returned.
    pub(crate) fn write_imu(&mut self, samples: &[ImuSample]) -> std::io::Result<bool> {
        match self {
            Output::Aedat4(w) if !samples.is_empty() => w.write_imu(samples).map(|_| true),
            _ => Ok(false),
        }
    }

    pub(crate) fn finish(self) -> std::io::Result<()> {
        match self {
            Output::Ecd(w) => w.finish().and_then(|mut b| b.flush()),
            Output::Csv(w) => w.finish().and_then(|mut b| b.flush()),
            Output::Evt2(w) => w.finish().and_then(|mut b| b.flush()),
            Output::Aedat4(w) => w.finish().and_then(|mut b| b.flush()),
        }
    }
}
