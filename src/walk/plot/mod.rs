//! Debrief plots: the track with start and end, footfalls, marks, the 1-sigma
//! uncertainty ellipse at the end, a metre grid, a scale bar, a legend, the date and
//! duration, and north (with an origin) or the frame's axes (without). One scene of
//! primitives, written as SVG; the PNG is that SVG rendered by resvg with the bundled
//! DejaVu Sans (`assets/fonts/`), so both formats show the same picture and text.

use std::io::Write;
use std::path::Path;

use nalgebra::{Matrix2, Vector2};

use super::geometry::grid_step;
use super::{Walk, WalkError, write_output};

mod loglog;
pub use loglog::plot_loglog;

/// Track points a second a plot draws (the walk is loaded with its track kept at this).
pub const TRACK_RATE_HZ: f64 = 5.0;

const W: f64 = 1000.0;
const H: f64 = 800.0;
const MARGIN: f64 = 60.0;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Rgb(u8, u8, u8);

const GRID: Rgb = Rgb(220, 220, 220);
const INK: Rgb = Rgb(20, 20, 20);
const TRACK: Rgb = Rgb(20, 90, 200);
const START: Rgb = Rgb(0, 150, 60);
const END: Rgb = Rgb(200, 30, 30);
const MARK: Rgb = Rgb(230, 120, 0);
const SIGMA: Rgb = Rgb(200, 30, 30);
/// Footfalls by floor, when the walk went to more than one (a floor's colour is its
/// number's, modulo these).
const FLOORS: [Rgb; 6] = [
    Rgb(20, 20, 20),
    Rgb(0, 140, 140),
    Rgb(150, 60, 180),
    Rgb(190, 140, 0),
    Rgb(0, 110, 0),
    Rgb(170, 40, 110),
];

fn floor_colour(floor: i32) -> Rgb {
    FLOORS[floor.rem_euclid(FLOORS.len() as i32) as usize]
}

enum Prim {
    Line(Vec<(f64, f64)>, Rgb, f64),
    Dot((f64, f64), f64, Rgb),
    Ring((f64, f64), f64, Rgb, f64),
    /// Ellipse: centre, semi-axes, rotation (rad, counter-clockwise on the page).
    Ellipse((f64, f64), f64, f64, f64, Rgb),
    Text((f64, f64), String, f64, Rgb),
    /// A filled polygon (an arrow head).
    Poly(Vec<(f64, f64)>, Rgb),
    /// A white box with a border (the legend's).
    Boxed((f64, f64), (f64, f64)),
}

/// The font the plots are drawn in (bundled: the PNG needs no system fonts).
const FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
const FONT_FAMILY: &str = "DejaVu Sans";

/// Labels placed so that they do not overlap: each tries four spots around its point
/// and takes the first clear one.
struct Labels {
    placed: Vec<(f64, f64, f64, f64)>,
}

impl Labels {
    fn new() -> Self {
        Self { placed: Vec::new() }
    }

    /// Reserves a box (a point's marker, the title) so labels avoid it.
    fn reserve(&mut self, x: f64, y: f64, w: f64, h: f64) {
        self.placed.push((x, y, x + w, y + h));
    }

    /// Where to put `text` (baseline left) near `(x, y)`.
    fn place(&mut self, (x, y): (f64, f64), text: &str, size: f64) -> (f64, f64) {
        let w = 0.62 * size * text.chars().count() as f64;
        let h = size;
        // Around the point on rings further and further out, eight spots each.
        let mut spots = Vec::with_capacity(40);
        for ring in 1..=5 {
            let r = 10.0 + 14.0 * (ring - 1) as f64;
            for k in 0..8 {
                let a = std::f64::consts::FRAC_PI_4 * k as f64 - std::f64::consts::FRAC_PI_4;
                let (dx, dy) = (a.cos(), -a.sin());
                // The label's box sits on the side the spot is on.
                let bx = if dx >= 0.0 {
                    x + dx * r
                } else {
                    x + dx * r - w
                };
                let by = if dy <= 0.0 {
                    y + dy * r
                } else {
                    y + dy * r + h
                };
                spots.push((bx, by));
            }
        }
        let clear = |(bx, by): (f64, f64), placed: &[(f64, f64, f64, f64)]| {
            let r = (bx, by - h, bx + w, by);
            placed
                .iter()
                .all(|p| r.2 < p.0 || r.0 > p.2 || r.3 < p.1 || r.1 > p.3)
        };
        let at = spots
            .iter()
            .copied()
            .find(|s| clear(*s, &self.placed))
            .unwrap_or(spots[0]);
        self.placed.push((at.0, at.1 - h, at.0 + w, at.1));
        at
    }
}

/// The 1-sigma ellipse of a 2x2 covariance: semi-axes and the major axis' angle.
pub fn sigma_ellipse(cov: [f64; 3]) -> (f64, f64, f64) {
    let m = Matrix2::new(cov[0], cov[1], cov[1], cov[2]);
    let e = m.symmetric_eigen();
    let (i, j) = if e.eigenvalues[0] >= e.eigenvalues[1] {
        (0, 1)
    } else {
        (1, 0)
    };
    let v = e.eigenvectors.column(i);
    (
        e.eigenvalues[i].max(0.0).sqrt(),
        e.eigenvalues[j].max(0.0).sqrt(),
        v[1].atan2(v[0]),
    )
}

fn scene(w: &Walk, origin: Option<&super::geo::Origin>) -> Vec<Prim> {
    let o = w.start().xy();
    let track: Vec<Vector2<f64>> = w
        .thinned(TRACK_RATE_HZ)
        .iter()
        .map(|(_, p)| p.xy() - o)
        .collect();
    let falls: Vec<Vector2<f64>> = w.footfalls.iter().map(|f| f.position_n.xy() - o).collect();
    let end = w.final_state.position_n.xy() - o;
    let (a, b, ang) = sigma_ellipse(w.final_state.drift.position_cov_xy);
    let mut lo = Vector2::new(-1.0, -1.0);
    let mut hi = Vector2::new(1.0, 1.0);
    for p in track.iter().chain(&falls) {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    lo = lo.inf(&(end - Vector2::new(a, a)));
    hi = hi.sup(&(end + Vector2::new(a, a)));
    let span = hi - lo;
    let scale =
        ((W - 2.0 * MARGIN) / span.x.max(1.0)).min((H - 2.0 * MARGIN - 30.0) / span.y.max(1.0));
    let c = (lo + hi) / 2.0;
    let px = move |p: &Vector2<f64>| {
        (
            W / 2.0 + (p.x - c.x) * scale,
            (H + 30.0) / 2.0 - (p.y - c.y) * scale,
        )
    };
    let mut v = Vec::new();
    // Grid.
    let step = grid_step((W - 2.0 * MARGIN) / scale);
    let (x0, x1) = (c.x - (W / 2.0) / scale, c.x + (W / 2.0) / scale);
    let (y0, y1) = (c.y - (H / 2.0) / scale, c.y + (H / 2.0) / scale);
    let mut x = (x0 / step).ceil() * step;
    while x <= x1 {
        v.push(Prim::Line(
            vec![px(&Vector2::new(x, y0)), px(&Vector2::new(x, y1))],
            GRID,
            1.0,
        ));
        x += step;
    }
    let mut y = (y0 / step).ceil() * step;
    while y <= y1 {
        v.push(Prim::Line(
            vec![px(&Vector2::new(x0, y)), px(&Vector2::new(x1, y))],
            GRID,
            1.0,
        ));
        y += step;
    }
    v.push(Prim::Line(track.iter().map(&px).collect(), TRACK, 2.0));
    let floors: std::collections::BTreeSet<i32> = w.footfalls.iter().map(|f| f.floor).collect();
    let by_floor = floors.len() > 1;
    for (f, ff) in falls.iter().zip(&w.footfalls) {
        let c = if by_floor {
            floor_colour(ff.floor)
        } else {
            INK
        };
        v.push(Prim::Dot(px(f), 2.5, c));
    }
    if by_floor {
        // Which colour is which floor, bottom left.
        let mut x = MARGIN;
        v.push(Prim::Text(
            (x, H - 12.0),
            "footfalls by floor:".into(),
            12.0,
            INK,
        ));
        x += 125.0;
        for f in floors.iter().take(24) {
            v.push(Prim::Text(
                (x, H - 12.0),
                f.to_string(),
                12.0,
                floor_colour(*f),
            ));
            x += 12.0 + 8.0 * f.to_string().len() as f64;
        }
    }
    if a > 0.0 {
        v.push(Prim::Ellipse(px(&end), a * scale, b * scale, ang, SIGMA));
    }
    let mut labels = Labels::new();
    // The header band and the legend are no place for labels.
    labels.reserve(0.0, 0.0, W, 64.0);
    labels.reserve(W - 230.0, 70.0, 230.0, 150.0);
    let (sx, sy) = px(&Vector2::zeros());
    let (ex, ey) = px(&end);
    labels.reserve(sx - 8.0, sy - 8.0, 16.0, 16.0);
    labels.reserve(ex - 6.0, ey - 6.0, 12.0, 12.0);
    v.push(Prim::Ring((sx, sy), 8.0, START, 3.0));
    v.push(Prim::Dot((ex, ey), 6.0, END));
    let marks: Vec<(f64, f64)> = w
        .marks
        .iter()
        .map(|m| px(&(w.position_at(m.t_s).xy() - o)))
        .collect();
    for p in &marks {
        v.push(Prim::Dot(*p, 5.0, MARK));
        labels.reserve(p.0 - 5.0, p.1 - 5.0, 10.0, 10.0);
    }
    // Labels last, on top, each where it overlaps no other label or marker.
    let at = labels.place((sx, sy), "start", 14.0);
    v.push(Prim::Text(at, "start".into(), 14.0, START));
    let at = labels.place((ex, ey), "end", 14.0);
    v.push(Prim::Text(at, "end".into(), 14.0, END));
    for (k, p) in marks.iter().enumerate() {
        let label = format!("M{}", k + 1);
        let at = labels.place(*p, &label, 13.0);
        v.push(Prim::Text(at, label, 13.0, MARK));
    }
    // Scale bar, bottom left.
    let bar = step * scale;
    v.push(Prim::Line(
        vec![(MARGIN, H - 25.0), (MARGIN + bar, H - 25.0)],
        INK,
        3.0,
    ));
    v.push(Prim::Text(
        (MARGIN, H - 35.0),
        format!("{step} m"),
        14.0,
        INK,
    ));
    // North (with an origin) or the frame's axes, bottom right.
    let (cx, cy) = (W - 70.0, H - 70.0);
    match origin {
        Some(org) => {
            // The local x axis points at bearing `heading`: north is `heading` degrees
            // counter-clockwise from it.
            let a = org.heading_deg.to_radians();
            let (dx, dy) = (a.cos(), -a.sin());
            arrow(&mut v, (cx, cy), (dx, dy), 36.0, INK);
            v.push(Prim::Text(
                (cx + dx * 50.0 - 5.0, cy + dy * 50.0 + 5.0),
                "N".into(),
                16.0,
                INK,
            ));
        }
        None => {
            arrow(&mut v, (cx - 20.0, cy + 20.0), (1.0, 0.0), 40.0, INK);
            arrow(&mut v, (cx - 20.0, cy + 20.0), (0.0, -1.0), 40.0, INK);
            v.push(Prim::Text((cx + 26.0, cy + 25.0), "x".into(), 14.0, INK));
            v.push(Prim::Text((cx - 25.0, cy - 26.0), "y".into(), 14.0, INK));
            v.push(Prim::Text(
                (W - 330.0, H - 12.0),
                "local frame: x = the heading at the start (no origin given)".into(),
                11.0,
                INK,
            ));
        }
    }
    // Legend, top right.
    let (lx, ly) = (W - 220.0, 80.0);
    v.push(Prim::Boxed((lx - 10.0, ly - 8.0), (210.0, 134.0)));
    let entries: [(&str, Rgb); 5] = [
        ("track", TRACK),
        ("footfalls", INK),
        ("start / end", START),
        ("1-sigma at the end", SIGMA),
        ("marks", MARK),
    ];
    for (k, (name, c)) in entries.iter().enumerate() {
        let y = ly + 10.0 + 24.0 * k as f64;
        match k {
            0 => v.push(Prim::Line(vec![(lx, y), (lx + 28.0, y)], *c, 3.0)),
            1 => v.push(Prim::Dot((lx + 14.0, y), 3.0, *c)),
            2 => {
                v.push(Prim::Ring((lx + 7.0, y), 6.0, START, 2.5));
                v.push(Prim::Dot((lx + 22.0, y), 5.0, END));
            }
            3 => v.push(Prim::Ellipse((lx + 14.0, y), 13.0, 6.0, 0.0, *c)),
            _ => v.push(Prim::Dot((lx + 14.0, y), 5.0, *c)),
        }
        v.push(Prim::Text((lx + 40.0, y + 5.0), (*name).into(), 13.0, INK));
    }
    // Header: the recording, its date and duration, the figures.
    let back = end.norm();
    let d = w.final_state.distance_m;
    let name = w
        .recording
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let dur = w.track.last().map_or(0.0, |l| l.0) - w.track.first().map_or(0.0, |f| f.0);
    let when = match w.started_utc() {
        Some(t) => t.replace('T', " ").replace('Z', " UTC"),
        None => "no start time recorded".into(),
    };
    v.push(Prim::Text(
        (MARGIN, 26.0),
        format!("{name}  ·  {when}  ·  {}", duration_text(dur)),
        17.0,
        INK,
    ));
    v.push(Prim::Text(
        (MARGIN, 50.0),
        format!(
            "{} steps, {:.1} m walked; ends {:.2} m from the start ({:.2} % of the distance); 1-sigma {:.2} m; grid {} m",
            w.final_state.steps,
            d,
            back,
            if d > 0.0 { 100.0 * back / d } else { 0.0 },
            w.final_state.drift.position_sigma_m,
            step
        ),
        14.0,
        INK,
    ));
    v
}

/// "1 h 02 min", "3 min 05 s", "42 s".
fn duration_text(s: f64) -> String {
    let t = s.max(0.0).round() as u64;
    if t >= 3600 {
        format!("{} h {:02} min", t / 3600, (t / 60) % 60)
    } else if t >= 60 {
        format!("{} min {:02} s", t / 60, t % 60)
    } else {
        format!("{t} s")
    }
}

/// An arrow from `from` along the unit page direction `d`, `len` long.
fn arrow(v: &mut Vec<Prim>, from: (f64, f64), d: (f64, f64), len: f64, c: Rgb) {
    let tip = (from.0 + d.0 * len, from.1 + d.1 * len);
    v.push(Prim::Line(vec![from, tip], c, 2.5));
    let (nx, ny) = (-d.1, d.0);
    v.push(Prim::Poly(
        vec![
            tip,
            (tip.0 - d.0 * 12.0 + nx * 6.0, tip.1 - d.1 * 12.0 + ny * 6.0),
            (tip.0 - d.0 * 12.0 - nx * 6.0, tip.1 - d.1 * 12.0 - ny * 6.0),
        ],
        c,
    ));
}

fn hex(c: Rgb) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn write_svg(prims: Vec<Prim>, out: &mut dyn Write) -> std::io::Result<()> {
    let mut s = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" viewBox=\"0 0 {W} {H}\">\n<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n"
    );
    for p in prims {
        match p {
            Prim::Line(pts, c, wd) => {
                let d: Vec<String> = pts.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
                s.push_str(&format!(
                    "<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"{wd}\" stroke-linejoin=\"round\" points=\"{}\"/>\n",
                    hex(c),
                    d.join(" ")
                ));
            }
            Prim::Dot((x, y), r, c) => s.push_str(&format!(
                "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"{r}\" fill=\"{}\"/>\n",
                hex(c)
            )),
            Prim::Ring((x, y), r, c, wd) => s.push_str(&format!(
                "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"{r}\" fill=\"none\" stroke=\"{}\" stroke-width=\"{wd}\"/>\n",
                hex(c)
            )),
            Prim::Ellipse((x, y), a, b, ang, c) => s.push_str(&format!(
                "<ellipse cx=\"{x:.1}\" cy=\"{y:.1}\" rx=\"{a:.2}\" ry=\"{b:.2}\" transform=\"rotate({:.2} {x:.1} {y:.1})\" fill=\"none\" stroke=\"{}\" stroke-width=\"2\" stroke-dasharray=\"6 4\"/>\n",
                -ang.to_degrees(),
                hex(c)
            )),
            Prim::Text((x, y), t, size, c) => s.push_str(&format!(
                "<text x=\"{x:.1}\" y=\"{y:.1}\" font-family=\"{FONT_FAMILY}, sans-serif\" font-size=\"{size}\" fill=\"{}\" stroke=\"#ffffff\" stroke-width=\"3\" paint-order=\"stroke\">{}</text>\n",
                hex(c),
                esc(&t)
            )),
            Prim::Poly(pts, c) => {
                let d: Vec<String> = pts.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
                s.push_str(&format!(
                    "<polygon fill=\"{}\" points=\"{}\"/>\n",
                    hex(c),
                    d.join(" ")
                ));
            }
            Prim::Boxed((x, y), (bw, bh)) => s.push_str(&format!(
                "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{bw:.1}\" height=\"{bh:.1}\" fill=\"#ffffff\" fill-opacity=\"0.9\" stroke=\"#999999\"/>\n"
            )),
        }
    }
    s.push_str("</svg>\n");
    out.write_all(s.as_bytes())
}

/// The SVG rendered to PNG (resvg, the bundled font).
fn write_png(prims: Vec<Prim>, out: &mut dyn Write) -> std::io::Result<()> {
    let mut svg = Vec::new();
    write_svg(prims, &mut svg)?;
    let mut opt = resvg::usvg::Options::default();
    opt.fontdb_mut().load_font_data(FONT.to_vec());
    opt.font_family = FONT_FAMILY.into();
    let tree = resvg::usvg::Tree::from_data(&svg, &opt).map_err(std::io::Error::other)?;
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or_else(|| std::io::Error::other("the plot has no size"))?;
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    // Opaque (the SVG paints a white background), so the premultiplied pixels are the
    // plain ones; RGB is enough.
    let rgb: Vec<u8> = pixmap
        .data()
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    let mut enc = png::Encoder::new(out, size.width(), size.height());
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc.write_header().map_err(std::io::Error::other)?;
    wr.write_image_data(&rgb).map_err(std::io::Error::other)?;
    wr.finish().map_err(std::io::Error::other)
}

/// Writes primitives as .svg or .png by the file's extension.
fn write_by_extension(prims: Vec<Prim>, path: &Path) -> Result<(), WalkError> {
    // `-`: SVG on standard output.
    let ext = if crate::files::is_stdout(path) {
        "svg".to_string()
    } else {
        path.extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default()
    };
    match ext.as_str() {
        "svg" => write_output(path, |o| write_svg(prims, o)),
        "png" => write_output(path, |o| write_png(prims, o)),
        _ => Err(WalkError::File {
            path: path.to_path_buf(),
            message: "the plot's file name must end in .svg or .png".into(),
        }),
    }
}

/// Writes the walk's plot; the format follows the extension (.svg or .png). With an
/// origin, north is drawn; without, the local frame's axes.
pub fn plot(w: &Walk, origin: Option<&super::geo::Origin>, path: &Path) -> Result<(), WalkError> {
    write_by_extension(scene(w, origin), path)
}

/// One curve of a log-log plot: a label, its points, and a colour index.
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub color: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ellipse_of_a_tilted_covariance() {
        // 2 m along 30 degrees, 0.5 m across.
        let th = 30f64.to_radians();
        let r = Matrix2::new(th.cos(), -th.sin(), th.sin(), th.cos());
        let c = r * Matrix2::new(4.0, 0.0, 0.0, 0.25) * r.transpose();
        let (a, b, ang) = sigma_ellipse([c[(0, 0)], c[(0, 1)], c[(1, 1)]]);
        assert!((a - 2.0).abs() < 1e-9 && (b - 0.5).abs() < 1e-9);
        let d = (ang - th).rem_euclid(std::f64::consts::PI);
        assert!(d.min(std::f64::consts::PI - d) < 1e-9, "{ang}");
    }
}
