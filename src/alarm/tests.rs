use super::*;
use nalgebra::Vector3;

/// A boot at rest: gravity and a sensor's noise (and a gyro bias of 1 deg/s).
fn rest(t: f64, k: u64) -> ImuSample {
    let n =
        |j: u64| (k.wrapping_mul(2_654_435_761).wrapping_add(j * 97) % 1000) as f64 / 1000.0 - 0.5;
    ImuSample {
        t_s: t,
        gyro_rps: Vector3::new(0.017 + 0.005 * n(1), -0.01 + 0.005 * n(2), 0.005 * n(3)),
        accel_mps2: Vector3::new(0.03 * n(4), 0.03 * n(5), 9.81 + 0.03 * n(6)),
        mag_ut: None,
        temp_c: None,
    }
}

/// A foot moving slowly (a crawl's drag: 30 deg/s).
fn moving(t: f64, k: u64) -> ImuSample {
    let mut s = rest(t, k);
    s.gyro_rps.y += 0.5 * (t * 3.0).sin().abs() + 0.3;
    s
}

fn run(a: &mut NoMotionAlarm, from: f64, to: f64, f: fn(f64, u64) -> ImuSample) -> Vec<AlarmEvent> {
    let n = ((to - from) * 100.0).round() as u64;
    for k in 0..n {
        a.push(&f(from + k as f64 * 0.01, k));
    }
    a.take_events()
}

#[test]
fn forty_seconds_still_pre_alarms_at_twenty_and_alarms_at_thirty() {
    let mut a = NoMotionAlarm::new(AlarmConfig::default());
    assert!(run(&mut a, 0.0, 10.0, moving).is_empty());
    let ev = run(&mut a, 10.0, 50.0, rest);
    assert_eq!(ev.len(), 2, "{ev:?}");
    assert_eq!(ev[0].level, AlarmLevel::PreAlarm);
    assert!((ev[0].t_s - 30.0).abs() < 0.05, "{ev:?}");
    assert_eq!(ev[1].level, AlarmLevel::Alarm);
    assert!((ev[1].t_s - 40.0).abs() < 0.05, "{ev:?}");
    // The full alarm is latched: moving does not end it; cancelling does.
    assert!(run(&mut a, 50.0, 52.0, moving).is_empty());
    assert_eq!(a.level(), AlarmLevel::Alarm);
    a.cancel();
    assert_eq!(a.take_events()[0].cause, AlarmCause::Cancelled);
    assert_eq!(a.level(), AlarmLevel::Quiet);
}

#[test]
fn moving_or_the_key_ends_a_pre_alarm_and_slow_motion_never_alarms() {
    let mut a = NoMotionAlarm::new(AlarmConfig::default());
    let ev = run(&mut a, 0.0, 25.0, rest);
    assert_eq!(ev.len(), 1);
    let ev = run(&mut a, 25.0, 26.0, moving);
    assert_eq!(
        (ev[0].level, ev[0].cause),
        (AlarmLevel::Quiet, AlarmCause::Moved)
    );
    // The key: the timer starts again from it.
    let ev = run(&mut a, 26.0, 47.0, rest);
    assert_eq!(ev[0].level, AlarmLevel::PreAlarm);
    a.fine();
    assert_eq!(a.take_events()[0].cause, AlarmCause::Key);
    let ev = run(&mut a, 47.0, 66.0, rest);
    assert!(ev.is_empty(), "{ev:?}");
    // A crawl: slow motion with 15 s pauses, for five minutes.
    let mut a = NoMotionAlarm::new(AlarmConfig::default());
    for k in 0..20 {
        let t = k as f64 * 16.0;
        assert!(run(&mut a, t, t + 1.0, moving).is_empty());
        assert!(run(&mut a, t + 1.0, t + 16.0, rest).is_empty());
    }
}

#[test]
fn a_foot_dragged_without_turning_is_motion() {
    let mut a = NoMotionAlarm::new(AlarmConfig::default());
    let drag = |t: f64, k: u64| {
        let mut s = rest(t, k);
        s.accel_mps2.x += 1.5 * (t * 6.0).sin();
        s
    };
    assert!(run(&mut a, 0.0, 60.0, drag).is_empty());
}

#[test]
fn a_gap_tells_nothing_and_the_mayday_is_called_and_cancelled() {
    let mut a = NoMotionAlarm::new(AlarmConfig::default());
    run(&mut a, 0.0, 15.0, rest);
    // 10 s with no samples: the timer starts again after it.
    assert!(run(&mut a, 25.0, 40.0, rest).is_empty());
    assert!(a.state().still_s < 16.0);
    a.mayday();
    let ev = a.take_events();
    assert_eq!(
        (ev[0].level, ev[0].cause),
        (AlarmLevel::Mayday, AlarmCause::Called)
    );
    assert!(a.level().is_distress());
    // A mayday is not ended by stillness or motion, only by cancelling.
    assert!(run(&mut a, 40.0, 75.0, rest).is_empty());
    assert!(run(&mut a, 75.0, 76.0, moving).is_empty());
    a.cancel();
    assert_eq!(a.level(), AlarmLevel::Quiet);
    // Turned off: no no-motion alarm, the mayday still works.
    let mut a = NoMotionAlarm::new(AlarmConfig {
        enabled: false,
        ..AlarmConfig::default()
    });
    assert!(run(&mut a, 0.0, 60.0, rest).is_empty());
    a.mayday();
    assert_eq!(a.level(), AlarmLevel::Mayday);
}

#[test]
fn the_settings_are_checked() {
    assert!(AlarmConfig::default().validate().is_ok());
    for c in [
        AlarmConfig {
            pre_alarm_s: 30.0,
            alarm_s: 20.0,
            ..AlarmConfig::default()
        },
        AlarmConfig {
            pre_alarm_s: f64::NAN,
            ..AlarmConfig::default()
        },
        AlarmConfig {
            motion_gyro_dps: 0.0,
            ..AlarmConfig::default()
        },
    ] {
        assert!(c.validate().is_err(), "{c:?}");
    }
}
