//! Debrief plots: the track with start and end, footfalls, marks, the 1-sigma
//! uncertainty ellipse at the end, a metre grid and a scale bar; SVG or PNG.
//! One scene of primitives, drawn by an SVG writer or a small rasteriser.

use std::io::Write;
use std::path::Path;

use nalgebra::{Matrix2, Vector2};

use super::geometry::grid_step;
use super::{Walk, WalkError, write_atomic};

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

enum Prim {
    Line(Vec<(f64, f64)>, Rgb, f64),
    Dot((f64, f64), f64, Rgb),
    Ring((f64, f64), f64, Rgb, f64),
    /// Ellipse: centre, semi-axes, rotation (rad, counter-clockwise on the page).
    Ellipse((f64, f64), f64, f64, f64, Rgb),
    Text((f64, f64), String, f64, Rgb),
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

fn scene(w: &Walk) -> Vec<Prim> {
    let o = w.start().xy();
    let track: Vec<Vector2<f64>> = w.thinned(5.0).iter().map(|(_, p)| p.xy() - o).collect();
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
    for f in &falls {
        v.push(Prim::Dot(px(f), 2.5, INK));
    }
    if a > 0.0 {
        v.push(Prim::Ellipse(px(&end), a * scale, b * scale, ang, SIGMA));
    }
    v.push(Prim::Ring(px(&Vector2::zeros()), 8.0, START, 3.0));
    v.push(Prim::Text(
        {
            let (x, y) = px(&Vector2::zeros());
            (x + 12.0, y - 10.0)
        },
        "START".into(),
        14.0,
        START,
    ));
    v.push(Prim::Dot(px(&end), 6.0, END));
    v.push(Prim::Text(
        {
            let (x, y) = px(&end);
            (x + 12.0, y + 18.0)
        },
        "END".into(),
        14.0,
        END,
    ));
    for (k, m) in w.marks.iter().enumerate() {
        let p = w.position_at(m.t_s).xy() - o;
        v.push(Prim::Dot(px(&p), 5.0, MARK));
        let (x, y) = px(&p);
        v.push(Prim::Text(
            (x + 8.0, y - 8.0),
            format!("M{}", k + 1),
            14.0,
            MARK,
        ));
    }
    // Scale bar.
    let bar = step * scale;
    v.push(Prim::Line(
        vec![(MARGIN, H - 25.0), (MARGIN + bar, H - 25.0)],
        INK,
        3.0,
    ));
    v.push(Prim::Text(
        (MARGIN, H - 35.0),
        format!("{step} M"),
        14.0,
        INK,
    ));
    let back = end.norm();
    let d = w.final_state.distance_m;
    let name = w
        .recording
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    v.push(Prim::Text((MARGIN, 24.0), name.to_uppercase(), 14.0, INK));
    v.push(Prim::Text(
        (MARGIN, 46.0),
        format!(
            "{} STEPS, {:.1} M, END {:.2} M FROM START ({:.2} %), 1-SIGMA {:.2} M, GRID {} M",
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
                "<text x=\"{x:.1}\" y=\"{y:.1}\" font-family=\"sans-serif\" font-size=\"{size}\" fill=\"{}\">{}</text>\n",
                hex(c),
                esc(&t)
            )),
        }
    }
    s.push_str("</svg>\n");
    out.write_all(s.as_bytes())
}

/// 5x7 glyphs (rows top to bottom, 5 bits each, MSB left) for the PNG's labels.
fn glyph(c: char) -> [u8; 7] {
    match c.to_ascii_uppercase() {
        '0' => [14, 17, 19, 21, 25, 17, 14],
        '1' => [4, 12, 4, 4, 4, 4, 14],
        '2' => [14, 17, 1, 2, 4, 8, 31],
        '3' => [31, 2, 4, 2, 1, 17, 14],
        '4' => [2, 6, 10, 18, 31, 2, 2],
        '5' => [31, 16, 30, 1, 1, 17, 14],
        '6' => [6, 8, 16, 30, 17, 17, 14],
        '7' => [31, 1, 2, 4, 8, 8, 8],
        '8' => [14, 17, 17, 14, 17, 17, 14],
        '9' => [14, 17, 17, 15, 1, 2, 12],
        'A' => [14, 17, 17, 31, 17, 17, 17],
        'B' => [30, 17, 17, 30, 17, 17, 30],
        'C' => [14, 17, 16, 16, 16, 17, 14],
        'D' => [28, 18, 17, 17, 17, 18, 28],
        'E' => [31, 16, 16, 30, 16, 16, 31],
        'F' => [31, 16, 16, 30, 16, 16, 16],
        'G' => [14, 17, 16, 23, 17, 17, 15],
        'H' => [17, 17, 17, 31, 17, 17, 17],
        'I' => [14, 4, 4, 4, 4, 4, 14],
        'J' => [7, 2, 2, 2, 2, 18, 12],
        'K' => [17, 18, 20, 24, 20, 18, 17],
        'L' => [16, 16, 16, 16, 16, 16, 31],
        'M' => [17, 27, 21, 21, 17, 17, 17],
        'N' => [17, 17, 25, 21, 19, 17, 17],
        'O' => [14, 17, 17, 17, 17, 17, 14],
        'P' => [30, 17, 17, 30, 16, 16, 16],
        'Q' => [14, 17, 17, 17, 21, 18, 13],
        'R' => [30, 17, 17, 30, 20, 18, 17],
        'S' => [15, 16, 16, 14, 1, 1, 30],
        'T' => [31, 4, 4, 4, 4, 4, 4],
        'U' => [17, 17, 17, 17, 17, 17, 14],
        'V' => [17, 17, 17, 17, 17, 10, 4],
        'W' => [17, 17, 17, 21, 21, 21, 10],
        'X' => [17, 17, 10, 4, 10, 17, 17],
        'Y' => [17, 17, 17, 10, 4, 4, 4],
        'Z' => [31, 1, 2, 4, 8, 16, 31],
        '.' => [0, 0, 0, 0, 0, 12, 12],
        ',' => [0, 0, 0, 0, 12, 4, 8],
        ':' => [0, 12, 12, 0, 12, 12, 0],
        '-' => [0, 0, 0, 31, 0, 0, 0],
        '%' => [24, 25, 2, 4, 8, 19, 3],
        '(' => [2, 4, 8, 8, 8, 4, 2],
        ')' => [8, 4, 2, 2, 2, 4, 8],
        '_' => [0, 0, 0, 0, 0, 0, 31],
        _ => [0; 7],
    }
}

struct Raster {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Raster {
    fn new(w: usize, h: usize) -> Self {
        Self {
            w,
            h,
            px: vec![255; w * h * 3],
        }
    }

    fn set(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = (y as usize * self.w + x as usize) * 3;
            self.px[i] = c.0;
            self.px[i + 1] = c.1;
            self.px[i + 2] = c.2;
        }
    }

    fn disc(&mut self, (cx, cy): (f64, f64), r: f64, c: Rgb) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if ((dx * dx + dy * dy) as f64) <= r * r {
                    self.set(cx as i64 + dx, cy as i64 + dy, c);
                }
            }
        }
    }

    fn line(&mut self, a: (f64, f64), b: (f64, f64), c: Rgb, width: f64) {
        let n = ((b.0 - a.0).hypot(b.1 - a.1)).ceil().max(1.0) as usize;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let p = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            if width <= 1.0 {
                self.set(p.0 as i64, p.1 as i64, c);
            } else {
                self.disc(p, width / 2.0, c);
            }
        }
    }

    fn text(&mut self, (x, y): (f64, f64), s: &str, size: f64, c: Rgb) {
        let k = (size / 8.0).round().max(1.0) as i64;
        let (mut cx, cy) = (x as i64, y as i64 - 7 * k);
        for ch in s.chars() {
            let g = glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (16 >> col) != 0 {
                        for sy in 0..k {
                            for sx in 0..k {
                                self.set(cx + col * k + sx, cy + row as i64 * k + sy, c);
                            }
                        }
                    }
                }
            }
            cx += 6 * k;
        }
    }
}

fn write_png(prims: Vec<Prim>, out: &mut dyn Write) -> std::io::Result<()> {
    let mut r = Raster::new(W as usize, H as usize);
    for p in prims {
        match p {
            Prim::Line(pts, c, wd) => {
                for s in pts.windows(2) {
                    r.line(s[0], s[1], c, wd);
                }
            }
            Prim::Dot(p, rad, c) => r.disc(p, rad, c),
            Prim::Ring((x, y), rad, c, wd) => {
                let n = (rad * 8.0) as usize + 8;
                for k in 0..n {
                    let (a0, a1) = (
                        std::f64::consts::TAU * k as f64 / n as f64,
                        std::f64::consts::TAU * (k + 1) as f64 / n as f64,
                    );
                    r.line(
                        (x + rad * a0.cos(), y + rad * a0.sin()),
                        (x + rad * a1.cos(), y + rad * a1.sin()),
                        c,
                        wd,
                    );
                }
            }
            Prim::Ellipse((x, y), a, b, ang, c) => {
                let n = 180;
                let pt = |k: usize| {
                    let t = std::f64::consts::TAU * k as f64 / n as f64;
                    let (u, v) = (a * t.cos(), b * t.sin());
                    // Page y points down: rotate by -angle.
                    (
                        x + u * ang.cos() - v * ang.sin(),
                        y - (u * ang.sin() + v * ang.cos()),
                    )
                };
                for k in 0..n {
                    if k % 4 < 3 {
                        r.line(pt(k), pt(k + 1), c, 2.0);
                    }
                }
            }
            Prim::Text(p, t, size, c) => r.text(p, &t, size, c),
        }
    }
    let mut enc = png::Encoder::new(out, r.w as u32, r.h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc.write_header().map_err(std::io::Error::other)?;
    wr.write_image_data(&r.px).map_err(std::io::Error::other)?;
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
        "svg" => write_atomic(path, |o| write_svg(prims, o)),
        "png" => write_atomic(path, |o| write_png(prims, o)),
        _ => Err(WalkError::File {
            path: path.to_path_buf(),
            message: "the plot's file name must end in .svg or .png".into(),
        }),
    }
}

/// Writes the walk's plot; the format follows the extension (.svg or .png).
pub fn plot(w: &Walk, path: &Path) -> Result<(), WalkError> {
    write_by_extension(scene(w), path)
}

/// One curve of a log-log plot: a label, its points, and a colour index.
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub color: usize,
}

const PALETTE: [Rgb; 6] = [
    Rgb(200, 30, 30),
    Rgb(0, 140, 60),
    Rgb(20, 90, 200),
    Rgb(230, 120, 0),
    Rgb(120, 40, 160),
    Rgb(0, 150, 160),
];

/// A log-log plot with decade grid lines (Allan deviation curves).
pub fn plot_loglog(
    series: &[Series],
    title: &str,
    x_label: &str,
    y_label: &str,
    path: &Path,
) -> Result<(), WalkError> {
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .collect();
    let lx = |v: f64| v.log10();
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in &all {
        x0 = x0.min(lx(*x));
        x1 = x1.max(lx(*x));
        y0 = y0.min(lx(*y));
        y1 = y1.max(lx(*y));
    }
    if all.is_empty() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let (x0, x1, y0, y1) = (
        x0.floor(),
        x1.ceil().max(x0.floor() + 1.0),
        y0.floor(),
        y1.ceil().max(y0.floor() + 1.0),
    );
    let (l, r, t, b) = (90.0, W - 180.0, 70.0, H - 70.0);
    let px = move |x: f64, y: f64| {
        (
            l + (lx(x) - x0) / (x1 - x0) * (r - l),
            b - (lx(y) - y0) / (y1 - y0) * (b - t),
        )
    };
    let mut v = Vec::new();
    let mut d = x0;
    while d <= x1 + 1e-9 {
        let x = 10f64.powf(d);
        v.push(Prim::Line(
            vec![px(x, 10f64.powf(y0)), px(x, 10f64.powf(y1))],
            GRID,
            1.0,
        ));
        let (gx, _) = px(x, 1.0);
        v.push(Prim::Text(
            (gx - 14.0, b + 22.0),
            format!("1E{d:.0}"),
            12.0,
            INK,
        ));
        d += 1.0;
    }
    let mut d = y0;
    while d <= y1 + 1e-9 {
        let y = 10f64.powf(d);
        v.push(Prim::Line(
            vec![px(10f64.powf(x0), y), px(10f64.powf(x1), y)],
            GRID,
            1.0,
        ));
        let (_, gy) = px(1.0, y);
        v.push(Prim::Text((20.0, gy + 5.0), format!("1E{d:.0}"), 12.0, INK));
        d += 1.0;
    }
    for (k, s) in series.iter().enumerate() {
        let c = PALETTE[s.color % PALETTE.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|(x, y)| *x > 0.0 && *y > 0.0)
            .map(|(x, y)| px(*x, *y))
            .collect();
        for p in &pts {
            v.push(Prim::Dot(*p, 2.5, c));
        }
        v.push(Prim::Line(pts, c, 2.0));
        let ly = t + 20.0 * k as f64;
        v.push(Prim::Line(vec![(r + 15.0, ly), (r + 40.0, ly)], c, 3.0));
        v.push(Prim::Text(
            (r + 48.0, ly + 5.0),
            s.label.to_uppercase(),
            12.0,
            c,
        ));
    }
    v.push(Prim::Text((l, 35.0), title.to_uppercase(), 14.0, INK));
    v.push(Prim::Text(
        ((l + r) / 2.0 - 60.0, H - 20.0),
        x_label.to_uppercase(),
        14.0,
        INK,
    ));
    v.push(Prim::Text(
        (10.0, t - 20.0),
        y_label.to_uppercase(),
        14.0,
        INK,
    ));
    write_by_extension(v, path)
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
