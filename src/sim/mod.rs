//! Synthetic walks with exactly known motion: paths, the foot's motion along them, and
//! sensor error models, driven by scenario files.

pub mod gnss;
pub mod jet;
pub mod lift;
pub mod noise;
pub mod output;
pub mod paper;
pub mod path;
pub mod scenario;
pub mod sensor;
pub mod walk;

pub use noise::Xorshift64;
pub use path::{Leg, Path};
pub use scenario::{Scenario, ScenarioError, SimWalk};
pub use sensor::{SensorModel, SensorProfile};
pub use walk::{FootMotion, Gait, TruthState, WalkPlan};
