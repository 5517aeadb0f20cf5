//! Sample sources: recordings described by a manifest entry.

pub mod import;
pub mod manifest;

pub use import::{ImportError, ImportStats, Recording, load_recording};
pub use manifest::{Manifest, ManifestError, RecordingSpec, Truth};
