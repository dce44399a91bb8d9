//! [`BatchMode`]: how packets are formed, and its command-line form
//! (`asap|auto|time:10ms|size:5000`).

use std::fmt;
use std::str::FromStr;

use super::{AsapParams, ControllerParams};
use crate::event::TimeDelta;

/// How packets are formed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BatchMode {
    /// Packets of one event-time period each (ASAP's TIME mode, rate = 1/period).
    Time(TimeDelta),
    /// Packets of exactly this many events (ASAP's SIZE mode).
    Size(usize),
    /// The published ASAP AUTO scheme, defects fixed.
    Asap(AsapParams),
    /// This crate's utilisation controller.
    Controller(ControllerParams),
}

impl BatchMode {
    /// The mode's name in reports (`time`, `size`, `asap`, `auto`).
    pub fn name(&self) -> &'static str {
        match self {
            BatchMode::Time(_) => "time",
            BatchMode::Size(_) => "size",
            BatchMode::Asap(_) => "asap",
            BatchMode::Controller(_) => "auto",
        }
    }
}

/// Why a batcher description does not parse.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParseBatchModeError(pub String);

impl fmt::Display for ParseBatchModeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "`{}`: expected asap, auto, time:DURATION (10ms, 500us, 0.01s) or size:N",
            self.0
        )
    }
}

impl std::error::Error for ParseBatchModeError {}

impl FromStr for BatchMode {
    type Err = ParseBatchModeError;

    /// `asap` (published scheme), `auto` (this crate's controller), `time:10ms`, `size:5000`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = || ParseBatchModeError(s.to_string());
        match s {
            "asap" => return Ok(BatchMode::Asap(AsapParams::default())),
            "auto" => return Ok(BatchMode::Controller(ControllerParams::default())),
            _ => {}
        }
        if let Some(n) = s.strip_prefix("size:") {
            return match n.parse::<usize>() {
                Ok(n) if n > 0 => Ok(BatchMode::Size(n)),
                _ => Err(err()),
            };
        }
        if let Some(d) = s.strip_prefix("time:") {
            let (number, scale) = if let Some(v) = d.strip_suffix("ms") {
                (v, 1_000.0)
            } else if let Some(v) = d.strip_suffix("us") {
                (v, 1.0)
            } else if let Some(v) = d.strip_suffix('s') {
                (v, 1e6)
            } else {
                return Err(err());
            };
            return match number.parse::<f64>() {
                Ok(v) if v > 0.0 && (v * scale) >= 1.0 => {
                    Ok(BatchMode::Time(TimeDelta((v * scale).round() as i64)))
                }
                _ => Err(err()),
            };
        }
        Err(err())
    }
}
