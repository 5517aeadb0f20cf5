//! Text for XML: escaped, and without the control characters XML 1.0 cannot carry.

/// Text escaped for XML.
pub fn xml_escape(s: &str) -> String {
    esc(s)
}

/// Escaped for XML text and attributes; control characters (which XML 1.0 cannot
/// carry even escaped) are dropped.
pub(crate) fn esc(s: &str) -> String {
    let s: std::borrow::Cow<str> = if s
        .chars()
        .any(|c| c.is_control() && !matches!(c, '\t' | '\n'))
    {
        s.chars()
            .filter(|c| !c.is_control() || matches!(c, '\t' | '\n'))
            .collect::<String>()
            .into()
    } else {
        s.into()
    };
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
