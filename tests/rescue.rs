//! The way to a walker who is down (issue 43's bar): two walkers on a real Mosquitto on
//! loopback, each with an origin of its own (so the way must be joined on the earth);
//! the first climbs a stair and calls a mayday; the post (`pdr team --no-tui`) is told
//! `way w2`; the rescuer w2 gets the way within 2 s, its directions take the stairs, and
//! it ends within the downed walker's stated 95 % radius of that walker's last position.
//! `pdr team export` writes the way as a GPX route.

mod common;

use std::io::Write;
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::broker::{Broker, mosquitto, pdr, tmp};
use common::live::{lines_of, wait_for};

/// A short walk: along a corridor, round a corner, up one storey by a switchback stair,
/// on along the floor above, where the walker goes down.
const DOWNED_WALK: &str = r#"
name = "downed"
description = "a corridor, a corner, one storey up a switchback stair, a corridor"
seed = 5
rate_hz = 200
speed_mps = 1.1
start_still_s = 8
loop_still_s = 0

[path]
shape = "legs"
turn_radius_m = 0.5
legs = [
  { straight_m = 14 },
  { turn_deg = 90, radius_m = 0.5 },
  { straight_m = 6 },
  { straight_m = 2.52, rise_m = 1.5, stairs = true },
  { turn_deg = 180, radius_m = 0.6 },
  { straight_m = 2.52, rise_m = 1.5, stairs = true },
  { turn_deg = 180, radius_m = 0.6 },
  { straight_m = 9 },
  { turn_deg = -90, radius_m = 0.5 },
  { straight_m = 5 },
]
"#;

/// The numbers after `key` in `text`, comma separated: "ends at 52.1,13.2, ...".
fn numbers_after(text: &str, key: &str) -> Vec<f64> {
    let at = text
        .find(key)
        .unwrap_or_else(|| panic!("{key:?} in {text}"))
        + key.len();
    text[at..]
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|v| !v.is_empty())
        .take(2)
        .map(|v| v.parse().unwrap_or_else(|_| panic!("{v:?} in {text}")))
        .collect()
}

#[test]
fn a_rescuer_gets_the_way_to_a_walker_in_mayday_from_the_post() {
    let Some(bin) = mosquitto("a_rescuer_gets_the_way_to_a_walker_in_mayday_from_the_post") else {
        return;
    };
    let d = tmp("rescue");
    let b = Broker::start(bin, &d, "");
    let url = b.url(false);
    let scenario = d.join("downed.toml");
    std::fs::write(&scenario, DOWNED_WALK).unwrap();
    let walk = d.join("downed");
    let o = pdr(&d)
        .arg("simulate")
        .arg(&scenario)
        .arg("-o")
        .arg(&walk)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", common::broker::out(&o));
    let mut post = pdr(&d)
        .args([
            "team", "--broker", &url, "--team", "t", "--no-tui", "--record",
        ])
        .arg(d.join("rec"))
        .args(["--duration", "60"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut post_in = post.stdin.take().unwrap();
    let post_rx = lines_of(post.stdout.take().unwrap());
    std::thread::sleep(Duration::from_millis(800));
    // Two origins metres apart, the local frames turned 45 degrees to each other.
    let walker = |name: &str, walk: &str, speed: &str, origin: &str| {
        pdr(&d)
            .args(["replay", walk, "--no-tui", "--speed", speed])
            .args(["--publish", &url, "--team", "t", "--walker", name])
            .args(["--origin", origin])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let mut downed = walker(
        "w1",
        walk.join("walk.csv").to_str().unwrap(),
        "6",
        "52.0,13.0,40,90",
    );
    let mut rescuer = walker("w2", common::broker::DEMO, "1", "52.00003,13.00004,40,45");
    let rescuer_rx = lines_of(rescuer.stdout.take().unwrap());
    writeln!(downed.stdin.take().unwrap(), "mayday").unwrap();
    let downed_out = common::broker::wait_out(downed);
    assert!(downed_out.contains("MAYDAY called"), "{downed_out}");
    let mut post_text = String::new();
    assert!(
        wait_for(&post_rx, "MAYDAY", 10.0, &mut post_text).is_some(),
        "{post_text}"
    );
    std::thread::sleep(Duration::from_secs(2));
    // The post's choice: w2 goes to the walker in distress.
    let chosen = Instant::now();
    writeln!(post_in, "way w2").unwrap();
    let sent = wait_for(&post_rx, "sent w2 the way to w1", 5.0, &mut post_text);
    assert!(sent.is_some(), "{post_text}");
    let mut rescuer_text = String::new();
    let got = wait_for(
        &rescuer_rx,
        "WAY TO w1 from the post",
        5.0,
        &mut rescuer_text,
    );
    let took = chosen.elapsed().as_secs_f64();
    assert!(got.is_some(), "{rescuer_text}");
    assert!(
        took <= 2.0,
        "the way came {took:.2} s after the post's choice"
    );
    eprintln!("the way came {took:.3} s after the post's choice");
    assert!(
        got.as_deref().unwrap().contains("joined on the earth"),
        "{rescuer_text}"
    );
    // Its directions and where it ends.
    std::thread::sleep(Duration::from_millis(300));
    while let Ok(l) = rescuer_rx.try_recv() {
        rescuer_text.push_str(&l);
        rescuer_text.push('\n');
    }
    let way_text = &rescuer_text[rescuer_text.find("WAY TO w1").unwrap()..];
    assert!(way_text.contains("stairs up 1 floor"), "{way_text}");
    eprintln!("{way_text}");
    let end = numbers_after(way_text, "ends at ");
    // The downed walker's last position and its stated radius, as the post recorded it.
    let rec = std::fs::read_to_string(d.join("rec/team-t.jsonl")).unwrap();
    let last = rec
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["topic"].as_str().is_some_and(|t| t.ends_with("w1/state")))
        .max_by_key(|v| v["message"]["seq"].as_u64())
        .expect("w1's states recorded");
    let m = &last["message"];
    let (lat, lon, ce95) = (
        m["lat"].as_f64().unwrap(),
        m["lon"].as_f64().unwrap(),
        m["ce95_m"].as_f64().unwrap(),
    );
    let (e, n) = pdr::walk::geo::east_north_m((lat, lon), (end[0], end[1]));
    let off = e.hypot(n);
    assert!(
        off <= ce95,
        "the way ends {off:.2} m from w1's last position, its 95 % radius {ce95:.2} m\n{way_text}"
    );
    // The frames differ: the way's end in the rescuer's frame is not w1's local one.
    let local = numbers_after(way_text, "local (");
    let w1_local = (m["x_m"].as_f64().unwrap(), m["y_m"].as_f64().unwrap());
    assert!(
        (local[0] - w1_local.0).hypot(local[1] - w1_local.1) > 3.0,
        "{local:?} {w1_local:?}"
    );
    let _ = rescuer.kill();
    let _ = rescuer.wait();
    writeln!(post_in, "roll-call").unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let _ = post.kill();
    let _ = post.wait();
    // The debrief: the way as a GPX route, its last point the way's end.
    let gpx = d.join("team.gpx");
    let o = pdr(&d)
        .args(["team", "export"])
        .arg(d.join("rec"))
        .args(["-f", "gpx", "-o"])
        .arg(&gpx)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", common::broker::out(&o));
    let text = std::fs::read_to_string(&gpx).unwrap();
    let rte = &text[text.find("<rte>").expect("a route")..text.find("</rte>").unwrap()];
    assert!(rte.contains("way to w1 for w2"), "{rte}");
    let last_pt = &rte[rte.rfind("<rtept").unwrap()..];
    let attr = |name: &str| -> f64 {
        let at = last_pt.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
        last_pt[at..at + last_pt[at..].find('"').unwrap()]
            .parse()
            .unwrap()
    };
    let (e, n) = pdr::walk::geo::east_north_m((lat, lon), (attr("lat"), attr("lon")));
    assert!(e.hypot(n) <= ce95, "{last_pt}");
    drop(b);
    let _ = std::fs::remove_dir_all(&d);
}
