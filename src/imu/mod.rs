//! Sample sources: recordings described by a manifest entry, and the project's own
//! recording format.

pub mod axes;
pub mod companion;
pub mod convert;
pub mod events_log;
pub mod gnss_log;
pub mod import;
pub mod lines;
pub mod manifest;
pub mod prefetch;
pub mod profile;
pub mod protocol;
pub mod recorder;
pub mod recording;
mod row;
pub mod source;
pub mod stream;

pub use import::{ImportError, ImportStats, Recording};
pub use manifest::{Manifest, ManifestError, RecordingSpec, Truth};
pub use prefetch::Prefetch;
pub use profile::SensorProfile;
pub use protocol::{Protocol, csvline, memsense, mip, xsens};
pub use recording::{
    RecordingHeader, RecordingWriter, open_pdr_recording, read_recording, write_recording,
};
pub use source::open_any;
pub use stream::{SampleReader, load_recording, open_recording};
