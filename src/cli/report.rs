//! Headless reports: JSON or text, status lines, and a session's summary.

use anyhow::Result;

/// Prints one JSON object, or the text form.
pub(crate) fn emit<T: serde::Serialize>(
    json: bool,
    value: &T,
    text: impl FnOnce(&T) -> String,
) -> Result<()> {
    if json {
        say!("{}", serde_json::to_string(value)?);
    } else {
        say_raw!("{}", text(value));
    }
    Ok(())
}

/// What the heading aids did, for a session's summary (None when both are off).
pub(crate) fn aid_summary(a: &pdr::nav::HeadingAidStatus) -> Option<String> {
    let mut parts = Vec::new();
    if a.hde_on {
        parts.push(format!("HDE {} updates", a.hde_updates));
    }
    if a.mag_on {
        let mut m = format!(
            "magnetometer {} updates, {} rejected ({} field strength, {} dip)",
            a.mag_updates, a.mag_rejected, a.mag_rejected_magnitude, a.mag_rejected_dip
        );
        if a.mag_no_reference > 0 {
            m.push_str(&format!(
                ", {} with no reference field (none was read at the start)",
                a.mag_no_reference
            ));
        }
        parts.push(m);
    }
    (!parts.is_empty()).then(|| format!("heading aids: {}", parts.join("; ")))
}

/// The known points for check-ins (`[checkin] points`, else `points.toml` beside the
/// user's config file; none without either).
pub(crate) fn known_points(
    cfg: &pdr::config::AppConfig,
) -> Result<Vec<pdr::walk::points::KnownPoint>> {
    let user = pdr::config::user_config_path();
    match cfg.checkin.path(user.as_deref()) {
        Some(p) => Ok(pdr::walk::points::load_points(&p)?),
        None => Ok(Vec::new()),
    }
}

/// The walker's known points by name, for the post's check-in orders (as `checkin
/// NAME` on standard input finds them).
pub(crate) fn point_resolver(
    points: &[pdr::walk::points::KnownPoint],
    cfg: &pdr::config::AppConfig,
) -> pdr::live::PointResolver {
    let (points, origin) = (points.to_vec(), cfg.export.origin());
    Box::new(move |name| check_in_ask(&points, name, origin.as_ref()))
}

/// A check-in at the point `name` (as the walker typed it), or why not.
pub(crate) fn check_in_ask(
    points: &[pdr::walk::points::KnownPoint],
    name: &str,
    origin: Option<&pdr::walk::geo::Origin>,
) -> std::result::Result<pdr::live::CheckInAsk, String> {
    let shown = pdr::files::printable(name);
    let Some(p) = pdr::walk::points::by_name(points, name) else {
        let names: Vec<&str> = points.iter().map(|p| p.name.as_str()).collect();
        return Err(if names.is_empty() {
            format!("checkin {shown}: no known points ([checkin] points in the config)")
        } else {
            format!(
                "checkin {shown}: no such point (known: {})",
                names.join(", ")
            )
        });
    };
    let Some(at) = p.local(origin) else {
        return Err(format!(
            "checkin {shown}: {} is given by latitude and longitude, and the walk has no origin (--origin)",
            p.name
        ));
    };
    Ok(pdr::live::CheckInAsk {
        name: p.name.clone(),
        x_m: at.x,
        y_m: at.y,
        sigma_m: p.sigma_m,
        floor: p.floor,
    })
}

/// A check-in made, as a status line says it.
pub(crate) fn checked_in_line(c: &pdr::live::CheckedInAt) -> String {
    format!(
        "{:6.1} s  CHECK-IN at {}: the position moved {:.2} m{}",
        c.t_s,
        pdr::files::printable(&c.name),
        c.shift_m,
        c.heading_deg
            .map_or(String::new(), |h| format!(", the heading {h:+.1} deg"))
    )
}

/// How well a typed origin is known (position m, heading rad), when one is in use.
pub(crate) fn typed_origin_error(cfg: &pdr::config::AppConfig) -> Option<(f64, f64)> {
    cfg.export
        .origin()
        .map(|_| cfg.nav.uncertainty.typed_origin_error())
}

/// What a status line says of the honest uncertainty: the 95 % radius (on the earth
/// with an origin, as the team and the TAK map get it) and its level.
pub(crate) fn confidence_note(sn: &pdr::nav::NavSnapshot, typed: Option<(f64, f64)>) -> String {
    let u = pdr::nav::uncertainty::on_earth(&sn.drift.uncertainty, typed, sn.gnss.georef.as_ref());
    let r = u.ce95_m();
    format!(
        "  95% {r:.1} m {}",
        pdr::nav::uncertainty::Confidence::of(r).name()
    )
}

/// What a status line says of the motion and of the track's integrity.
pub(crate) fn integrity_note(sn: &pdr::nav::NavSnapshot) -> String {
    if !sn.aligned {
        return String::new();
    }
    let mut s = format!("  {}", sn.motion);
    if sn.moving_start {
        s.push_str("  [moving start: stand still a few seconds]");
    }
    if let Some(u) = sn.drift.unreliable {
        s.push_str(&format!("  TRACK UNRELIABLE: {u}"));
    }
    s
}

/// Runs samples through the pipeline (in real time x `speed`, or as fast as possible
/// for 0), printing events, a status line every `every_s` seconds, and a summary.
/// How a walk is played: its rate, the speed (0: as fast as possible), how often a
/// status line is printed (walk seconds), and the navigation config.
pub(crate) struct Playback<'a> {
    pub rate_hz: f64,
    pub speed: f64,
    pub every_s: f64,
    pub nav: &'a pdr::nav::NavConfig,
    /// GNSS fixes recorded beside the walk (time order, on its clock).
    pub fixes: &'a [pdr::nav::GnssFix],
    /// The no-motion alarm, on the walk's clock.
    pub alarm: &'a pdr::alarm::AlarmConfig,
    /// The walker's keys recorded beside the walk (pressed again at their moments).
    pub keys: &'a [(f64, pdr::live::AlarmKey)],
    /// The check-ins recorded beside the walk (made again at their moments).
    pub check_ins: &'a [pdr::nav::CheckIn],
    /// How well a typed origin is known, when one is in use.
    pub origin_error: Option<(f64, f64)>,
}

pub(crate) fn play<I: Iterator<Item = pdr::nav::ImuSample>>(
    out: &mut impl std::io::Write,
    mut samples: I,
    how: Playback<'_>,
    mut uplink: Option<pdr::live::UplinkFeed>,
    end_of_input: impl FnOnce(I) -> Result<Option<String>>,
) -> Result<()> {
    let Playback {
        rate_hz,
        speed,
        every_s,
        nav,
        fixes,
        alarm,
        keys,
        check_ins,
        origin_error,
    } = how;
    let mut check_ins = check_ins.iter().peekable();
    let mut fixes = fixes.iter().peekable();
    let mut keys = keys.iter().peekable();
    let mut alarm = pdr::alarm::NoMotionAlarm::new(alarm.clone());
    let mut orders = OrdersSaid::default();
    let mut footfalls: Vec<pdr::nav::Footfall> = Vec::new();
    let started_epoch_s = pdr::uplink::now_epoch_s();
    super::signals::read_alarm_keys_from_stdin();
    use pdr::nav::NavEvent;
    let mut navigator = pdr::nav::Navigator::new(nav.clone(), rate_hz);
    let mut next_status = 0.0;
    let start = std::time::Instant::now();
    let mut t0 = None;
    let mut start_p = None;
    if let Some(u) = uplink.as_mut() {
        u.composer.set_link(
            pdr::live::LinkState::Connected.label(),
            pdr::nav::drift::SourceHeard::Flowing,
        );
    }
    for (i, s) in samples.by_ref().enumerate() {
        let t0 = *t0.get_or_insert(s.t_s);
        while let Some(f) = fixes.next_if(|f| f.t_s <= s.t_s) {
            navigator.push_fix(*f);
        }
        navigator.push(&s);
        while let Some(c) = check_ins.next_if(|c| pdr::live::key_due(c.t_s, s.t_s)) {
            if let Some(done) = navigator.check_in(c) {
                writeln!(
                    out,
                    "{:6.1} s  checked in ({:.1}, {:.1}): moved {:.2} m",
                    s.t_s, c.x_m, c.y_m, done.shift_m
                )?;
            }
        }
        if i % 32 == 0 {
            for k in super::signals::take_alarm_keys() {
                let open = orders.open(uplink.as_ref());
                let composer = uplink.as_mut().map(|u| &mut u.composer);
                for o in pdr::live::take_key(k, &mut alarm, &open, composer) {
                    writeln!(out, "{:6.1} s  answered the post's {}", s.t_s, o.order)?;
                    orders.done.push(o.id);
                }
            }
            // A way the post sends is taken (and answered) before the orders are said.
            for o in orders.open(uplink.as_ref()) {
                if o.order != "way" {
                    continue;
                }
                footfalls.append(&mut navigator.take_footfalls());
                let sn = navigator.pipeline().snapshot();
                let own = uplink.as_ref().and_then(|u| u.composer.origin_now(&sn));
                match pdr::live::way_to_of(&o, own.as_ref(), started_epoch_s) {
                    Ok(w) => writeln!(
                        out,
                        "{}",
                        super::rescue::way_to_lines(&w, &footfalls, &sn, own.as_ref())
                    )?,
                    Err(m) => writeln!(out, "{:6.1} s  the post's way is not taken: {m}", s.t_s)?,
                }
                if let Some(u) = uplink.as_mut() {
                    u.composer.answer(&o.id);
                }
                orders.done.push(o.id);
            }
            orders.say_new(uplink.as_ref(), s.t_s, out)?;
        }
        alarm.push(&s);
        // The live session's keys, at the samples it took them after.
        while let Some((_, k)) = keys.next_if(|(t, _)| pdr::live::key_due(*t, s.t_s)) {
            let open = orders.open(uplink.as_ref());
            let composer = uplink.as_mut().map(|u| &mut u.composer);
            for o in pdr::live::take_key(*k, &mut alarm, &open, composer) {
                orders.done.push(o.id);
            }
        }
        if let Some(u) = uplink.as_mut() {
            u.composer.set_alarm(alarm.level());
        }
        for e in alarm.take_events() {
            writeln!(out, "{}", pdr::alarm::event_line(&e))?;
        }
        if let Some(u) = uplink.as_mut() {
            u.on_sample(navigator.last_events(), navigator.pipeline());
        }
        for e in navigator.last_events() {
            match *e {
                NavEvent::Aligned { t_s, moving, .. } => writeln!(
                    out,
                    "{t_s:6.1} s  aligned, navigating{}",
                    if moving {
                        " (set off without standing still: stand still for a few seconds for a better gyro bias)"
                    } else {
                        ""
                    }
                )?,
                NavEvent::StandstillStart { t_s } => writeln!(
                    out,
                    "{t_s:6.1} s  standing still: re-estimating the gyro bias"
                )?,
                NavEvent::Gap { t_s, dt_s } => {
                    writeln!(out, "{t_s:6.1} s  gap of {dt_s:.2} s in the data")?
                }
                NavEvent::Georeferenced { t_s, georef: g } => writeln!(
                    out,
                    "{t_s:6.1} s  GNSS placed the walk: origin {:.7}, {:.7}, heading {:.1} deg (+-{:.1} m, +-{:.1} deg)",
                    g.origin.lat_deg,
                    g.origin.lon_deg,
                    g.origin.heading_deg,
                    g.position_sigma_m,
                    g.heading_sigma_deg
                )?,
                NavEvent::GnssCorrection { t_s, shift_m } => writeln!(
                    out,
                    "{t_s:6.1} s  GNSS regained: the position corrected by {shift_m:.1} m"
                )?,
                NavEvent::Lift { t_s, dz_m, floor } => {
                    writeln!(out, "{t_s:6.1} s  lift ride {dz_m:+.1} m, to floor {floor}")?
                }
                _ => {}
            }
        }
        let p = navigator.pipeline();
        if p.aligned() && start_p.is_none() {
            start_p = Some(p.position_n());
        }
        if speed > 0.0 {
            super::signals::wait_until(start, (s.t_s - t0) / speed)?;
        } else if i % 4096 == 0 {
            super::signals::check()?;
        }
        if p.aligned() && p.time_s() >= next_status {
            next_status = p.time_s() + every_s;
            let sn = p.snapshot();
            writeln!(
                out,
                "{:6.1} s  steps {:3}  distance {:6.1} m  position ({:6.1}, {:6.1}) m  heading {:6.1} deg  +-{:.1} m{}  floor {}{}",
                sn.t_s,
                sn.steps,
                sn.distance_m,
                sn.position_n.x,
                sn.position_n.y,
                sn.heading_rad.to_degrees(),
                sn.drift.position_sigma_m,
                confidence_note(&sn, origin_error),
                sn.floor,
                integrity_note(&sn)
            )?;
            let a = alarm.state();
            if a.level != pdr::alarm::AlarmLevel::Quiet {
                writeln!(out, "          {}", pdr::alarm::status_word(&a))?;
            }
            if let Some(u) = uplink.as_mut() {
                let (up, cot) = u.views();
                if let Some(v) = up {
                    u.composer.set_queued(v.queued);
                    writeln!(out, "          {}", v.line())?;
                }
                if let Some(v) = cot {
                    writeln!(out, "          {}", v.line())?;
                }
            }
        }
    }
    navigator.finish();
    if let Some(u) = uplink.as_mut() {
        u.on_sample(navigator.last_events(), navigator.pipeline());
    }
    // The reader's verdict (a bad row ends the replay with its error) and counts.
    if let Some(note) = end_of_input(samples)? {
        writeln!(out, "{note}")?;
    }
    let sn = navigator.pipeline().snapshot();
    let back = start_p.map_or(f64::NAN, |p0| (sn.position_n - p0).xy().norm());
    writeln!(out, "{}", floors_line(&sn))?;
    writeln!(
        out,
        "done: {} steps, {:.1} m walked, ended at ({:.2}, {:.2}, {:.2}) m, {}",
        sn.steps,
        sn.distance_m,
        sn.position_n.x,
        sn.position_n.y,
        sn.position_n.z,
        if !back.is_finite() {
            "the start was never known".to_string()
        } else if sn.distance_m > 0.0 {
            format!(
                "{back:.2} m from the start ({:.2} % of the distance)",
                100.0 * back / sn.distance_m
            )
        } else {
            format!("{back:.2} m from the start (no distance walked)")
        }
    )?;
    if let Some(a) = aid_summary(&sn.drift.heading_aids) {
        writeln!(out, "{a}")?;
    }
    if let Some(u) = sn.drift.unreliable {
        writeln!(out, "TRACK UNRELIABLE at the end: {u}")?;
    }
    Ok(())
}

/// Where the walk ended in the building: its floor, the storey height and the lifts.
pub fn floors_line(sn: &pdr::nav::NavSnapshot) -> String {
    format!(
        "floor {} at the end; storey {:.2} m ({}); {} lift ride{}",
        sn.floor,
        sn.storey_m,
        if sn.storey_learned {
            "measured on the stairs"
        } else {
            "as configured"
        },
        sn.lifts,
        if sn.lifts == 1 { "" } else { "s" }
    )
}

/// The post's orders in a replay's status lines: each said once as it comes (with the
/// bell), answered or acknowledged by the walker's lines on standard input.
#[derive(Default)]
struct OrdersSaid {
    said: Vec<String>,
    done: Vec<String>,
}

impl OrdersSaid {
    fn open(&self, u: Option<&pdr::live::UplinkFeed>) -> Vec<pdr::uplink::message::OrderMessage> {
        u.and_then(|u| u.views().0)
            .map(|v| {
                v.orders
                    .orders
                    .into_iter()
                    .filter(|o| !self.done.contains(&o.id))
                    .collect()
            })
            .unwrap_or_default()
    }

    fn say_new(
        &mut self,
        u: Option<&pdr::live::UplinkFeed>,
        t_s: f64,
        out: &mut impl std::io::Write,
    ) -> Result<()> {
        for o in self.open(u) {
            if !self.said.contains(&o.id) {
                writeln!(out, "{}", pdr::live::order_line(t_s, &o))?;
                self.said.push(o.id);
            }
        }
        Ok(())
    }
}
