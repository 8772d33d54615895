//! Where in a text file a parser stopped, as a one-line message: config and card errors name
//! the line and column instead of quoting a multi-line snippet.

use std::ops::Range;

/// 1-based line and column (in characters) of byte `offset` of `text`; an offset past the end
/// is the end, one inside a multi-byte character is that character.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut end = offset.min(text.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let before = &text[..end];
    let line = before.matches('\n').count() + 1;
    let start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, before[start..].chars().count() + 1)
}

/// A parser's `message` about `span` of `text`, on one line: `line L, column C: message`
/// (the message's own line breaks become `; `); without a span, the message alone.
pub fn describe_at(text: &str, span: Option<Range<usize>>, message: &str) -> String {
    let message = message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ");
    match span {
        Some(span) => {
            let (line, column) = line_column(text, span.start);
            format!("line {line}, column {column}: {message}")
        }
        None => message,
    }
}

/// `text` with its control characters escaped (`\n`, `\u{7}`): a parser's message that quotes
/// a damaged key or value (serde's "unknown field `…`") stays on one line.
pub fn printable(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_default().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_become_lines_and_columns() {
        let text = "a = 1\nbé = 2\n";
        assert_eq!(line_column(text, 0), (1, 1));
        assert_eq!(line_column(text, 4), (1, 5));
        assert_eq!(line_column(text, 6), (2, 1));
        // `=` on line 2 follows the two characters `bé` (three bytes).
        assert_eq!(line_column(text, 10), (2, 4));
        // Inside `é`, and past the end.
        assert_eq!(line_column(text, 8), (2, 2));
        assert_eq!(line_column(text, 100), (3, 1));
    }

    #[test]
    fn messages_are_one_line() {
        let text = "x = 1\nseeed = 2\n";
        assert_eq!(
            describe_at(
                text,
                Some(6..11),
                "unknown field `seeed`\nexpected `seed`\n"
            ),
            "line 2, column 1: unknown field `seeed`; expected `seed`"
        );
        assert_eq!(describe_at(text, None, "bad"), "bad");
    }
}
