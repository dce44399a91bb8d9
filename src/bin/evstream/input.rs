//! Where a run's events come from: a recording of any supported format, an ECD directory, or
//! the bundled sample.

use std::path::{Path, PathBuf};

use evstream::event::{InvalidPolicy, SensorSize};
use evstream::io::ecd::EcdDir;
use evstream::io::{Format, OpenError, Packet, Recording};

use crate::CliError;

/// The bundled sample: `data/ecd/shapes_rotation/events.txt`, compiled into the binary so that
/// `evstream run` works from anywhere.
const SAMPLE: &[u8] = include_bytes!("../../../data/ecd/shapes_rotation/events.txt");
/// The sample's sensor: the Event Camera Dataset's DAVIS240C.
const SAMPLE_SENSOR: SensorSize = SensorSize::DAVIS240;
const SAMPLE_NAME: &str = "bundled:ecd/shapes_rotation";

/// A resolved input.
pub(crate) enum Input {
    /// A recording on disk.
    File(PathBuf),
    /// The sample compiled into the binary.
    Sample,
}

/// How the sensor size was found.
pub(crate) enum SensorSource {
    /// `--sensor`.
    Flag,
    /// The input's known sensor.
    Known,
    /// The file's header.
    Header,
    /// The smallest size holding every event.
    Events,
}

impl SensorSource {
    pub(crate) fn describe(&self) -> &'static str {
        match self {
            SensorSource::Flag => "from --sensor",
            SensorSource::Known => "the sample's DAVIS240C",
            SensorSource::Header => "from the file's header",
            SensorSource::Events => "smallest size holding every event",
        }
    }
}

fn open_error(path: &Path, e: OpenError) -> CliError {
    match e {
        OpenError::Io(e) => CliError::input(path, e),
        OpenError::UnknownFormat => CliError::usage(format!("{}: {e}", path.display())),
        other => CliError::data(format!("{}: {other}", path.display())),
    }
}

impl Input {
    /// Resolves the command-line `INPUT`: none → the sample; a directory → its `events.txt`; a
    /// file → whatever format its content and extension say.
    pub(crate) fn resolve(path: Option<&Path>) -> Result<Input, CliError> {
        let Some(path) = path else {
            return Ok(Input::Sample);
        };
        if path.is_dir() {
            let dir = EcdDir::open(path).map_err(|e| CliError::input(path, e))?;
            return Ok(Input::File(dir.events_path()));
        }
        if !path.is_file() {
            return Err(CliError::usage(format!(
                "{}: no such file or directory",
                path.display()
            )));
        }
        Ok(Input::File(path.to_path_buf()))
    }

    /// A name for reports.
    pub(crate) fn name(&self) -> String {
        match self {
            Input::File(p) => p.display().to_string(),
            Input::Sample => SAMPLE_NAME.to_string(),
        }
    }

    /// Size of the input in bytes (for progress).
    pub(crate) fn len(&self) -> u64 {
        match self {
            Input::File(p) => std::fs::metadata(p).map_or(0, |m| m.len()),
            Input::Sample => SAMPLE.len() as u64,
        }
    }

    /// A fresh reader over the whole input.
    pub(crate) fn open(&self, policy: InvalidPolicy) -> Result<Recording, CliError> {
        match self {
            Input::File(p) => Recording::open(p, policy).map_err(|e| open_error(p, e)),
            Input::Sample => Recording::from_reader(Box::new(SAMPLE), Format::EcdText, policy)
                .map_err(|e| CliError::data(e.to_string())),
        }
    }

    /// The sensor size: `--sensor`, else the file's header, else the input's known sensor,
    /// else the smallest size holding every event (one streaming pass, stopping at the first
    /// bad record; the run itself then reports it).
    pub(crate) fn sensor(
        &self,
        flag: Option<SensorSize>,
    ) -> Result<(SensorSize, SensorSource), CliError> {
        if let Some(s) = flag {
            return Ok((s, SensorSource::Flag));
        }
        if let Input::Sample = self {
            return Ok((SAMPLE_SENSOR, SensorSource::Known));
        }
        let mut reader = self.open(InvalidPolicy::Skip)?;
        if let Some(s) = reader.sensor() {
            return Ok((s, SensorSource::Header));
        }
        let (mut max_x, mut max_y) = (0u16, 0u16);
        let mut packet = Packet::new();
        while let Ok(true) = reader.read_packet(&mut packet) {
            for e in &packet.events {
                max_x = max_x.max(e.x);
                max_y = max_y.max(e.y);
            }
        }
        Ok((SensorSize::bounding(max_x, max_y), SensorSource::Events))
    }
}
