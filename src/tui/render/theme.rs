//! One theme: colours by level, and what NO_COLOR uses instead (bold, reverse); the
//! big digits.

use ratatui::style::{Color, Modifier, Style};

use super::*;

pub(super) const DIGITS: [[&str; 3]; 10] = [
    ["█▀█", "█ █", "▀▀▀"],
    ["▀█ ", " █ ", "▀▀▀"],
    ["▀▀█", "█▀▀", "▀▀▀"],
    ["▀▀█", " ▀█", "▀▀▀"],
    ["█ █", "▀▀█", "  ▀"],
    ["█▀▀", "▀▀█", "▀▀▀"],
    ["█▀▀", "█▀█", "▀▀▀"],
    ["▀▀█", "  █", "  ▀"],
    ["█▀█", "█▀█", "▀▀▀"],
    ["█▀█", "▀▀█", "▀▀▀"],
];

/// A number in 3-row block digits (digits, '.', '-').
pub fn big(text: &str) -> [String; 3] {
    digits(text, 1, |ch| match ch {
        '0'..='9' => DIGITS[(ch as u8 - b'0') as usize],
        '.' => [" ", " ", "▀"],
        '-' => ["   ", "▀▀▀", "   "],
        _ => [" ", " ", " "],
    })
}

/// The 5-row digits, each pixel two cells wide (for a tall panel).
const TALL: [[&str; 5]; 10] = [
    ["███", "█ █", "█ █", "█ █", "███"],
    [" █ ", "██ ", " █ ", " █ ", "███"],
    ["███", "  █", "███", "█  ", "███"],
    ["███", "  █", "███", "  █", "███"],
    ["█ █", "█ █", "███", "  █", "  █"],
    ["███", "█  ", "███", "  █", "███"],
    ["███", "█  ", "███", "█ █", "███"],
    ["███", "  █", "  █", "  █", "  █"],
    ["███", "█ █", "███", "█ █", "███"],
    ["███", "█ █", "███", "  █", "███"],
];

/// A number in 5-row block digits, twice as wide as tall pixels (digits, '.', '-').
pub fn tall_digits(text: &str) -> [String; 5] {
    digits(text, 2, |ch| match ch {
        '0'..='9' => TALL[(ch as u8 - b'0') as usize],
        '.' => [" ", " ", " ", " ", "█"],
        '-' => ["   ", "   ", "███", "   ", "   "],
        _ => [" ", " ", " ", " ", " "],
    })
}

/// Rows of a text in a block font: each glyph's cells repeated `widen` times, glyphs
/// one space apart.
fn digits<const N: usize>(
    text: &str,
    widen: usize,
    glyph: impl Fn(char) -> [&'static str; N],
) -> [String; N] {
    let mut rows: [String; N] = std::array::from_fn(|_| String::new());
    for ch in text.chars() {
        for (r, g) in rows.iter_mut().zip(glyph(ch)) {
            for c in g.chars() {
                for _ in 0..widen {
                    r.push(c);
                }
            }
            r.push(' ');
        }
    }
    rows
}

pub(super) fn tall_width(text: &str) -> usize {
    tall_digits(text)[0].chars().count()
}

pub(super) fn big_width(text: &str) -> usize {
    big(text)[0].chars().count()
}

pub(super) fn level_style(app: &App, l: Level) -> Style {
    if app.color {
        match l {
            Level::Ok => Style::default().fg(Color::Green),
            Level::Warn => Style::default()
                .fg(Color::Yellow)
                .add_modifier(Modifier::BOLD),
            Level::Alarm => Style::default().fg(Color::Red).add_modifier(Modifier::BOLD),
        }
    } else {
        match l {
            Level::Ok => Style::default(),
            Level::Warn => Style::default().add_modifier(Modifier::BOLD),
            Level::Alarm => Style::default().add_modifier(Modifier::BOLD | Modifier::REVERSED),
        }
    }
}

pub(super) fn fg(app: &App, c: Color) -> Style {
    if app.color {
        Style::default().fg(c)
    } else {
        Style::default()
    }
}

pub(super) fn bold() -> Style {
    Style::default().add_modifier(Modifier::BOLD)
}
