//! Text for XML: escaped, and without the control characters XML 1.0 cannot carry.

/// Text escaped for XML.
pub fn xml_escape(s: &str) -> String {
    esc(s)
}

/// Escaped for XML text and attributes; control characters and noncharacters (which
/// XML 1.0 cannot carry even escaped) and bidirectional controls are dropped
/// ([`crate::files::is_unsafe_char`]).
pub(crate) fn esc(s: &str) -> String {
    let keep = |c: &char| !crate::files::is_unsafe_char(*c) || matches!(c, '\t' | '\n');
    let s: std::borrow::Cow<str> = if !s.chars().all(|c| keep(&c)) {
        s.chars().filter(keep).collect::<String>().into()
    } else {
        s.into()
    };
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
