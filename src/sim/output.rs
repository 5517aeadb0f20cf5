//! Writes a simulated walk as a folder `pdr eval` and `pdr replay` read: the recording,
//! its manifest with the truth, the footprints and a down-sampled true trajectory.

use std::path::{Path, PathBuf};

use super::scenario::SimWalk;
use crate::imu::recording::{RecordingHeader, write_atomic, write_recording};

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOutput {
    pub recording: PathBuf,
    pub manifest: PathBuf,
    pub footprints: PathBuf,
    pub truth: PathBuf,
    /// The simulated receiver's fixes beside the recording (`walk-gnss.csv`), when the
    /// scenario has a `[gnss]` section.
    pub gnss: Option<PathBuf>,
}

pub const RECORDING_FILE: &str = "walk.csv";

/// The recording header of a simulated walk.
pub fn header_for(walk: &SimWalk) -> RecordingHeader {
    let sc = &walk.scenario;
    let first = walk.samples.first();
    let mut h = RecordingHeader::new(
        sc.rate_hz,
        &format!("{} (simulated)", sc.sensor.name),
        &format!("pdr simulate {} (seed {})", sc.source.display(), walk.seed),
    );
    h.has_mag = first.is_some_and(|s| s.mag_ut.is_some());
    h.has_temp = first.is_some_and(|s| s.temp_c.is_some());
    h.extra.push(("scenario".into(), sc.name.clone()));
    if !sc.description.is_empty() {
        h.extra.push(("description".into(), sc.description.clone()));
    }
    h
}

fn write_text(path: &Path, text: &str) -> std::io::Result<()> {
    crate::files::refuse_known_inputs(path)?;
    write_atomic(path, |w| w.write_all(text.as_bytes()))
}

/// Writes `dir/walk.csv`, `dir/manifest.toml`, `dir/footprints.csv` (time_s,x_m,y_m,z_m
/// once per stance: the waypoint truth) and `dir/truth.csv` (the sensor's true
/// position and heading at 20 Hz).
pub fn write_sim_dir(walk: &SimWalk, dir: &Path) -> std::io::Result<SimOutput> {
    std::fs::create_dir_all(dir)?;
    let header = header_for(walk);
    let recording = dir.join(RECORDING_FILE);
    write_recording(&recording, &header, &walk.samples)?;
    let gnss = if walk.scenario.gnss.is_some() {
        let p = crate::imu::gnss_log::gnss_path_for(&recording);
        write_text(&p, &crate::imu::gnss_log::fixes_text(&walk.fixes))?;
        Some(p)
    } else {
        None
    };

    let footprints = dir.join("footprints.csv");
    let mut fp = String::from("time_s,x_m,y_m,z_m\n");
    for (t, p) in walk.footprints() {
        fp.push_str(&format!("{t:.4},{:.4},{:.4},{:.4}\n", p.x, p.y, p.z));
    }
    write_text(&footprints, &fp)?;

    let truth = dir.join("truth.csv");
    let mut tr = String::from("time_s,x_m,y_m,z_m,heading_deg,stance\n");
    let dur = walk.motion.duration_s();
    let n = (dur * 20.0).floor() as usize;
    for k in 0..=n {
        let s = walk.motion.state_at(k as f64 / 20.0);
        let (_, _, yaw) = s.attitude_ns.euler_angles();
        tr.push_str(&format!(
            "{:.2},{:.4},{:.4},{:.4},{:.2},{}\n",
            s.t_s,
            s.position_n.x,
            s.position_n.y,
            s.position_n.z,
            yaw.to_degrees(),
            u8::from(s.stance)
        ));
    }
    write_text(&truth, &tr)?;

    let sc = &walk.scenario;
    let name = format!("{}-seed{}", sc.name, walk.seed);
    let mut m = format!(
        "# Written by `pdr simulate {}`; evaluate with `pdr eval {}`.\n",
        sc.source.display(),
        dir.join("manifest.toml").display()
    );
    m.push_str(&header.manifest_entry(&name, RECORDING_FILE));
    if walk.closed {
        m.push_str(&format!(
            "truth = {{ kind = \"closed-loop\", tolerance_m = 0.001, path_m = {:.2}, note = \"simulated: the foot ends on its first footprint\" }}\n",
            walk.motion.path_length_m()
        ));
    } else {
        m.push_str(
            "truth = { kind = \"waypoints\", file = \"footprints.csv\", note = \"simulated: every footprint\" }\n",
        );
    }
    let manifest = dir.join("manifest.toml");
    write_text(&manifest, &m)?;
    Ok(SimOutput {
        recording,
        manifest,
        footprints,
        truth,
        gnss,
    })
}
