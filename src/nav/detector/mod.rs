//! Stance (zero-velocity) detectors. Both work on the pipeline's delay line: a sample's
//! stance flag may depend on a few samples after it, so the pipeline processes each
//! sample `lag()` samples late. Nothing ever looks further ahead than that, which keeps
//! the whole pipeline causal.

use std::collections::VecDeque;

use nalgebra::Vector3;

mod segment;
mod shoe;
mod still;

pub use segment::SegmentDetector;
pub use shoe::ShoeDetector;
pub use still::StillDetector;

/// A validated, compensated sample waiting in the delay line.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Prepared {
    pub seq: u64,
    pub t_s: f64,
    /// Time since the previous accepted sample, s.
    pub dt_s: f64,
    pub gyro_rps: Vector3<f64>,
    pub accel_mps2: Vector3<f64>,
    /// Magnetometer reading, uT, where the IMU has one.
    pub mag_ut: Option<Vector3<f64>>,
    /// The step before this sample was a gap.
    pub gap: bool,
    /// An axis of this sample is stuck at a large value (the sensor clipped).
    pub clipped: bool,
    /// Set by the detector: apply a zero-velocity update at this sample.
    pub zupt: bool,
    /// Set by the detector: the foot is moving slowly though the stance test holds
    /// (dragged, lifted or lowered: crawling, kneeling). No update; a crawl's stride.
    pub slow: bool,
    /// The detector has decided this sample's flag.
    pub decided: bool,
    /// Set by the [`StillDetector`]: no motion at all around this sample.
    pub still: bool,
    pub still_decided: bool,
}

#[derive(Debug, Clone)]
pub(crate) enum Detector {
    Shoe(Box<ShoeDetector>),
    Segment(SegmentDetector),
}

impl Detector {
    pub fn lag(&self) -> usize {
        match self {
            Detector::Shoe(d) => d.lag(),
            Detector::Segment(d) => d.lag(),
        }
    }
    pub fn on_push(&mut self, d: &mut VecDeque<Prepared>) {
        match self {
            Detector::Shoe(x) => x.on_push(d),
            Detector::Segment(x) => x.on_push(d),
        }
    }
    pub fn flush(&mut self, d: &mut VecDeque<Prepared>) {
        match self {
            Detector::Shoe(x) => x.flush(d),
            Detector::Segment(x) => x.flush(d),
        }
    }
    /// Each flagged sample is a whole stance (the segment method marks single instants).
    pub fn marks_instants(&self) -> bool {
        matches!(self, Detector::Segment(_))
    }
}
