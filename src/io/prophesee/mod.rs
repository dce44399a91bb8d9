//! Prophesee formats: RAW files in [EVT 2.0](evt2) and [EVT 3.0](evt3), and [DAT](dat), all
//! after an ASCII [header](header).

pub mod dat;
pub mod evt2;
pub mod evt3;
pub mod header;
mod words;

pub use dat::DatDecoder;
pub use evt2::{Evt2Decoder, Evt2Writer, WordCounts};
pub use evt3::{Evt3Decoder, Evt3Writer};
pub use header::{EvtVersion, PropheseeHeader};
