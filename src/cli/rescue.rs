//! The post's way to a walker who is down, in a headless session's status lines: said
//! once as it comes, with its directions from where the walker is then and where it
//! ends (on the earth when the walk is).

use anyhow::Result;

/// The way to a walker, as the status lines say it: a header, where it ends, then the
/// directions from here, one a line.
pub(crate) fn way_to_lines(
    w: &pdr::way::WayTo,
    footfalls: &[pdr::nav::Footfall],
    sn: &pdr::nav::NavSnapshot,
    own: Option<&pdr::walk::geo::Origin>,
) -> String {
    let here = pdr::way::here_now(footfalls, sn);
    let way = pdr::way::way_to_walker(w, here);
    let name = pdr::files::printable(&w.walker);
    let end = way.entry.p;
    let earth = own.map_or(String::new(), |o| {
        let (lat, lon, _) = o.geodetic(&end);
        format!("{lat:.7},{lon:.7}, ")
    });
    let mut s = format!(
        "{:6.1} s  WAY TO {name} from the post ({}): {:.0} m, to {name}'s last position +-{:.1} m (95 %), {}\u{7}\n          ends at {earth}local ({:.1}, {:.1}, {:.1}) m, floor {}\n",
        sn.t_s,
        pdr::files::printable(&w.order_id),
        way.length_m,
        w.end_ce95_m,
        if w.shared_start {
            "from the shared start (your start and theirs taken as one)"
        } else {
            "joined on the earth"
        },
        end.x,
        end.y,
        end.z,
        way.entry.floor,
    );
    for (k, d) in way.directions().iter().enumerate() {
        s.push_str(&format!("          {}. {d}\n", k + 1));
    }
    s.pop();
    s
}

/// The post's orders in a live session's status lines: each said once as it comes;
/// a way (which the session took) with its directions.
pub(crate) fn say_orders(
    out: &mut impl std::io::Write,
    st: &pdr::live::LiveState,
    said: &mut Vec<String>,
    own: Option<&pdr::walk::geo::Origin>,
) -> Result<()> {
    for o in st.open_orders() {
        if !said.contains(&o.id) {
            writeln!(out, "{}", pdr::live::order_line(st.snapshot.t_s, o))?;
            said.push(o.id.clone());
        }
    }
    if let Some(w) = &st.way_to
        && !said.contains(&w.order_id)
    {
        writeln!(out, "{}", way_to_lines(w, &st.footfalls, &st.snapshot, own))?;
        said.push(w.order_id.clone());
    }
    Ok(())
}
