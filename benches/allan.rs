//! Allan characterisation speed: a 2-hour static recording at 400 Hz (the bar: seconds,
//! not minutes), in memory and from its file. Run with `cargo bench --bench allan`.

use std::time::Instant;

#[path = "../tests/common/peak.rs"]
mod peak;

use nalgebra::{UnitQuaternion, Vector3};
use pdr::nav::STANDARD_GRAVITY;
use pdr::sim::walk::TruthState;
use pdr::sim::{SensorModel, SensorProfile};

fn main() {
    let rate = 400.0;
    let n = (2.0 * 3600.0 * rate) as usize;
    let mut m = SensorModel::new(&SensorProfile::nimu(), rate, 1);
    let t = Instant::now();
    let samples: Vec<_> = (0..n)
        .map(|k| {
            m.measure(&TruthState {
                t_s: k as f64 / rate,
                position_n: Vector3::zeros(),
                velocity_n: Vector3::zeros(),
                attitude_ns: UnitQuaternion::identity(),
                gyro_rps: Vector3::zeros(),
                accel_mps2: Vector3::new(0.0, 0.0, STANDARD_GRAVITY),
                stance: true,
            })
        })
        .collect();
    println!(
        "simulated {n} samples in {:.2} s",
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    let r = pdr::calib::characterise(&samples, rate).expect("characterise");
    println!(
        "allan, 2 h at 400 Hz, 6 axes, in memory: {:.2} s (gyro x ARW {:.2} deg/sqrt(h), BI {:.1} deg/h)",
        t.elapsed().as_secs_f64(),
        r.gyro[0].arw_deg_per_sqrt_h,
        r.gyro[0].bias_instability_deg_per_h
    );
    let dir = std::env::temp_dir().join(format!("pdr-bench-allan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let f = dir.join("static.csv");
    let mut h = pdr::imu::RecordingHeader::new(rate, "nimu", "bench");
    h.has_mag = true;
    h.has_temp = true;
    pdr::imu::write_recording(&f, &h, &samples).expect("write");
    let t = Instant::now();
    pdr::calib::characterise_file(&f).expect("characterise");
    println!(
        "allan from the file ({:.0} MB), streamed twice: {:.2} s",
        std::fs::metadata(&f).map_or(0, |m| m.len()) as f64 / 1e6,
        t.elapsed().as_secs_f64(),
    );
    // The command's peak memory, as the kernel counted it.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_pdr"))
        .arg("allan")
        .arg(&f)
        .env(peak::PEAK_ENV, "1")
        .output()
        .expect("pdr allan");
    let err = String::from_utf8_lossy(&o.stderr);
    match peak::peak_kb(&err) {
        Some(kb) => println!("pdr allan on it: peak resident memory {kb:.0} kB"),
        None => println!("pdr allan on it: peak resident memory unknown"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}
