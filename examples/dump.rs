use pdr::imu::{load_recording, Manifest};
use pdr::nav::{NavConfig, Pipeline, NavEvent};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let m = Manifest::load(std::path::Path::new(&args[1])).unwrap();
    let spec = m.recordings.iter().find(|r| r.name == args[2]).unwrap();
    let rec = load_recording(spec, &m.dir).unwrap();
    let cfg = if args.len() > 3 { pdr::config::AppConfig::load(std::path::Path::new(&args[3])).unwrap().nav } else { NavConfig::default() };
    let mut p = Pipeline::new(cfg, spec.rate_hz);
    let mut k = 0;
    for s in &rec.samples {
        for e in p.push(s) {
            if let NavEvent::Footfall(f) = e { eprintln!("F {:.3} {:.3} {:.3} {:.3}", f.t_s, f.position_n.x, f.position_n.y, f.stride_length_m); }
            else { eprintln!("{:?}", e); }
        }
        k += 1;
        if k % 10 == 0 {
            let sn = p.snapshot();
            println!("{:.4} {:.4} {:.4} {:.4} {:.4} {:.5} {:.5} {:.5} {} {}", sn.t_s, sn.position_n.x, sn.position_n.y, sn.position_n.z, sn.heading_rad.to_degrees(), sn.drift.gyro_bias_rps[0].to_degrees(), sn.drift.gyro_bias_rps[1].to_degrees(), sn.drift.gyro_bias_rps[2].to_degrees(), sn.stance as u8, sn.drift.heading_sigma_rad.to_degrees());
        }
    }
}
