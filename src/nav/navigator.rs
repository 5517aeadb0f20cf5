//! The navigation loop, once: samples through the pipeline, and its events sorted into
//! what a walk keeps. Live and replay sessions, the headless replay and batch
//! evaluation all run this; they differ only in where samples come from and what they
//! do with the state.

use super::{Footfall, ImuSample, NavConfig, NavEvent, Pipeline};

pub struct Navigator {
    pipeline: Pipeline,
    events: Vec<NavEvent>,
    /// Footfalls not yet taken (see [`Navigator::take_footfalls`]).
    footfalls: Vec<Footfall>,
    /// Gaps, standstills and their time, since the start.
    pub gaps: u64,
    pub standstills: usize,
    pub standstill_s: f64,
}

impl Navigator {
    pub fn new(cfg: NavConfig, rate_hz: f64) -> Self {
        Self {
            pipeline: Pipeline::new(cfg, rate_hz),
            events: Vec::new(),
            footfalls: Vec::new(),
            gaps: 0,
            standstills: 0,
            standstill_s: 0.0,
        }
    }

    /// One sample; the events it caused (of samples that left the detectors' delay).
    pub fn push(&mut self, s: &ImuSample) -> &[NavEvent] {
        self.events.clear();
        self.pipeline.push_into(s, &mut self.events);
        self.sort_events();
        &self.events
    }

    /// A GNSS fix, stamped on the samples' clock (see [`Pipeline::push_fix`]).
    pub fn push_fix(&mut self, fix: super::GnssFix) {
        self.pipeline.push_fix(fix);
    }

    /// The walker is at a known point now (see [`Pipeline::check_in`]).
    pub fn check_in(&mut self, c: &super::CheckIn) -> Option<super::CheckedIn> {
        self.pipeline.check_in(c)
    }

    /// The end of the input: the events of the samples still in the delay line.
    pub fn finish(&mut self) -> &[NavEvent] {
        self.events = self.pipeline.finish();
        self.sort_events();
        &self.events
    }

    fn sort_events(&mut self) {
        for e in &self.events {
            match e {
                NavEvent::Footfall(f) => self.footfalls.push(*f),
                NavEvent::Gap { .. } => self.gaps += 1,
                NavEvent::StandstillStart { .. } => self.standstills += 1,
                NavEvent::StandstillEnd { duration_s, .. } => self.standstill_s += duration_s,
                NavEvent::Aligned { .. }
                | NavEvent::Georeferenced { .. }
                | NavEvent::GnssCorrection { .. }
                | NavEvent::Lift { .. } => {}
            }
        }
    }

    /// The events of the last [`Navigator::push`] or [`Navigator::finish`].
    pub fn last_events(&self) -> &[NavEvent] {
        &self.events
    }

    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }

    /// The footfalls since the last call.
    pub fn take_footfalls(&mut self) -> Vec<Footfall> {
        std::mem::take(&mut self.footfalls)
    }
}
