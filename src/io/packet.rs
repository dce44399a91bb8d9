//! What binary decoders produce: [`Packet`]s of events, IMU samples, triggers and frame records.

use crate::event::{Event, ImuSample, Timestamp};

/// Where an external trigger came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum TriggerSource {
    /// A Prophesee `EXT_TRIGGER` word (EVT 2.0 / 3.0) or DAT trigger record: the trigger channel
    /// and the edge (`true` rising, `false` falling).
    Edge {
        /// Trigger channel (`0` EXTTRIG, `1` TDRSTN/PXRSTN on IMX636 and GenX320).
        channel: u8,
        /// `true` for a rising edge.
        rising: bool,
    },
    /// An AEDAT4 trigger, by its `dv::TriggerType` code: 0 timestamp reset, 1/2 external signal
    /// rising/falling edge, 3 external signal pulse, 4/5 external generator rising/falling edge,
    /// 6/7 APS frame begin/end, 8/9 APS exposure begin/end.
    Aedat4(i8),
}

/// One external trigger.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Trigger {
    /// When it happened.
    pub t: Timestamp,
    /// What it was.
    pub source: TriggerSource,
}

/// An AEDAT4 frame (APS image), as metadata: its pixels are skipped, their size kept.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FrameInfo {
    /// The frame's timestamp (`timestamp` field).
    pub t: Timestamp,
    /// Start of the exposure.
    pub exposure_begin: Timestamp,
    /// End of the exposure.
    pub exposure_end: Timestamp,
    /// Width in pixels.
    pub width: i16,
    /// Height in pixels.
    pub height: i16,
    /// The `dv::FrameFormat` code (OpenCV matrix type: 0 8-bit grey, 16 BGR, 24 BGRA, …).
    pub format: i8,
    /// Size of the pixel array in bytes.
    pub pixel_bytes: u32,
}

/// Everything decoded from a stretch of bytes. Each list is in stream order; the lists are
/// separate streams (merge by time with [`crate::stage::MergeByTime`] where needed).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Packet {
    /// Change-detection events.
    pub events: Vec<Event>,
    /// IMU samples, in SI units.
    pub imu: Vec<ImuSample>,
    /// External triggers.
    pub triggers: Vec<Trigger>,
    /// Frame records (AEDAT4).
    pub frames: Vec<FrameInfo>,
}

impl Packet {
    /// An empty packet.
    pub const fn new() -> Self {
        Packet {
            events: Vec::new(),
            imu: Vec::new(),
            triggers: Vec::new(),
            frames: Vec::new(),
        }
    }

    /// Empties every list, keeping the allocations.
    pub fn clear(&mut self) {
        self.events.clear();
        self.imu.clear();
        self.triggers.clear();
        self.frames.clear();
    }

    /// `true` if every list is empty.
    pub fn is_empty(&self) -> bool {
        self.events.is_empty()
            && self.imu.is_empty()
            && self.triggers.is_empty()
            && self.frames.is_empty()
    }

    /// Moves everything from `other` to the end of `self`.
    pub fn append(&mut self, other: &mut Packet) {
        self.events.append(&mut other.events);
        self.imu.append(&mut other.imu);
        self.triggers.append(&mut other.triggers);
        self.frames.append(&mut other.frames);
    }
}
