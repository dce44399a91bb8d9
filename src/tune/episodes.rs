//! Labelled episodes from disk (`std`) and the IM cost over them, in parallel.
//!
//! A directory of episodes holds one sub-folder per episode with `events.txt` (ECD text) and
//! `labels.txt` (the `--detections` line format) — the layout `evstream sim scene --out`
//! writes. Sub-folders are taken in name order; files and folders without an `events.txt` are
//! ignored; a folder with `events.txt` but no readable `labels.txt` is an error. The sensor of
//! an episode is the one given, or else — as `evstream run` decides it for ECD text — the
//! smallest size holding every event.

use std::fmt;
use std::path::{Path, PathBuf};

use super::anneal::BatchCost;
use super::im_params::{ImTunable, LabelledEpisode, cost_of};
use super::parallel::par_map;
use crate::event::{Event, SensorSize};
use crate::features::intrusion::CornerFlags;
use crate::io::ReadError;
use crate::io::ecd::EcdReader;
use crate::metrics::detection::{Confusion, ParseDetectionError, parse_detections};

/// Why episodes could not be loaded.
#[derive(Debug)]
pub enum LoadError {
    /// A file or directory could not be read.
    Io(PathBuf, std::io::Error),
    /// An `events.txt` is malformed.
    Events(PathBuf, ReadError),
    /// A `labels.txt` is malformed.
    Labels(PathBuf, ParseDetectionError),
    /// The directory holds no episode.
    NoEpisodes(PathBuf),
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LoadError::Io(p, e) => write!(f, "{}: {e}", p.display()),
            LoadError::Events(p, e) => write!(f, "{}: {e}", p.display()),
            LoadError::Labels(p, e) => write!(f, "{}: {e}", p.display()),
            LoadError::NoEpisodes(p) => write!(
                f,
                "{}: no episode (expected sub-folders holding events.txt and labels.txt)",
                p.display()
            ),
        }
    }
}

impl std::error::Error for LoadError {}

/// Loads one episode folder (`events.txt` + `labels.txt`).
pub fn load_episode(dir: &Path, sensor: Option<SensorSize>) -> Result<LabelledEpisode, LoadError> {
    let events_path = dir.join("events.txt");
    let labels_path = dir.join("labels.txt");
    let reader =
        EcdReader::open(&events_path).map_err(|e| LoadError::Io(events_path.clone(), e))?;
    let mut events: Vec<Event> = Vec::new();
    for packet in reader {
        events.extend(packet.map_err(|e| LoadError::Events(events_path.clone(), e))?);
    }
    let text =
        std::fs::read_to_string(&labels_path).map_err(|e| LoadError::Io(labels_path.clone(), e))?;
    let labels = parse_detections(&text).map_err(|e| LoadError::Labels(labels_path, e))?;
    let sensor = sensor.unwrap_or_else(|| {
        let (mx, my) = events
            .iter()
            .fold((0u16, 0u16), |(a, b), e| (a.max(e.x), b.max(e.y)));
        SensorSize::bounding(mx, my)
    });
    Ok(LabelledEpisode {
        name: dir.file_name().map_or_else(
            || dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        ),
        sensor,
        events,
        labels,
    })
}

/// Loads every episode under `dir` (see the [module docs](self)).
pub fn load_episodes(
    dir: &Path,
    sensor: Option<SensorSize>,
) -> Result<Vec<LabelledEpisode>, LoadError> {
    let entries = std::fs::read_dir(dir).map_err(|e| LoadError::Io(dir.to_path_buf(), e))?;
    let mut folders = Vec::new();
    for entry in entries {
        let path = entry
            .map_err(|e| LoadError::Io(dir.to_path_buf(), e))?
            .path();
        if path.is_dir() && path.join("events.txt").is_file() {
            folders.push(path);
        }
    }
    folders.sort();
    if folders.is_empty() {
        return Err(LoadError::NoEpisodes(dir.to_path_buf()));
    }
    folders.iter().map(|f| load_episode(f, sensor)).collect()
}

/// The Table 2 cost `J = 1 − A` over labelled episodes as a [`BatchCost`]: every
/// (candidate, episode) pair is one work item of [`par_map`], and each candidate's confusion
/// counts are summed in episode order — integer sums, so the costs do not depend on `threads`.
///
/// [`ImCost::new`] runs FA-Harris once per episode (with the base's corner parameters, which no
/// candidate changes) and replays its decisions for every candidate
/// ([`LabelledEpisode::reports_with`]): the same costs as running the whole pipeline per
/// candidate ([`ImCost::without_cache`]), at the cost of the rest of it.
#[derive(Debug)]
pub struct ImCost<'a> {
    /// The episodes.
    pub episodes: &'a [LabelledEpisode],
    /// Vector ↔ parameters.
    pub tunable: ImTunable,
    /// Centroid distance of a true positive, pixels.
    pub distance: f64,
    /// Threads (0 = available parallelism).
    pub threads: usize,
    /// Corner flags per episode, for `tunable.base.corners` (empty: none kept). Flags that do
    /// not fit a candidate's parameters are not used.
    corners: Vec<Option<CornerFlags>>,
}

impl<'a> ImCost<'a> {
    /// The cost over `episodes`, with each episode's FA-Harris decisions computed now (on
    /// `threads` threads) and reused by every evaluation.
    pub fn new(
        episodes: &'a [LabelledEpisode],
        tunable: ImTunable,
        distance: f64,
        threads: usize,
    ) -> Self {
        let corners = par_map(threads, episodes.len(), |i| {
            episodes[i].corner_flags(tunable.base.corners)
        });
        ImCost {
            episodes,
            tunable,
            distance,
            threads,
            corners,
        }
    }

    /// The same cost without the corner cache: every evaluation runs the whole pipeline (for
    /// comparisons of speed and of exactness).
    pub fn without_cache(
        episodes: &'a [LabelledEpisode],
        tunable: ImTunable,
        distance: f64,
        threads: usize,
    ) -> Self {
        ImCost {
            episodes,
            tunable,
            distance,
            threads,
            corners: Vec::new(),
        }
    }

    /// `true` if corner flags are kept (built by [`new`](Self::new)).
    pub fn is_cached(&self) -> bool {
        !self.corners.is_empty()
    }

    /// Summed confusion of each candidate (`None` for a candidate whose parameters are invalid).
    pub fn confusions(&self, candidates: &[Vec<f64>]) -> Vec<Option<Confusion>> {
        let n = self.episodes.len();
        if n == 0 {
            return vec![Some(Confusion::default()); candidates.len()];
        }
        let params: Vec<_> = candidates.iter().map(|v| self.tunable.params(v)).collect();
        let per = par_map(self.threads, candidates.len() * n, |i| {
            let flags = self.corners.get(i % n).and_then(Option::as_ref);
            self.episodes[i % n].confusion_with(params[i / n], flags, self.distance)
        });
        per.chunks(n)
            .map(|c| {
                c.iter().try_fold(Confusion::default(), |mut acc, x| {
                    acc += (*x)?;
                    Some(acc)
                })
            })
            .collect()
    }
}

impl BatchCost for ImCost<'_> {
    fn costs(&mut self, candidates: &[Vec<f64>], out: &mut [f64]) {
        for (o, c) in out.iter_mut().zip(self.confusions(candidates)) {
            *o = c.map_or(f64::INFINITY, |c| cost_of(&c));
        }
    }
}
