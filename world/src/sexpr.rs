//! S-expressions with source positions: the lexical layer under the PDDL and plan parsers.

use crate::error::{Error, Result};

/// A position in a source text (one-based line and column, columns counted in characters).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub(crate) struct Span {
    pub line: usize,
    pub column: usize,
}

/// A symbol or a parenthesised list.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Sexp {
    /// A symbol, lower-cased (PDDL is case-insensitive).
    Symbol { text: String, span: Span },
    /// `( ... )`; `span` is the opening parenthesis.
    List { items: Vec<Sexp>, span: Span },
}

impl Sexp {
    /// Where the node starts.
    pub fn span(&self) -> Span {
        match self {
            Sexp::Symbol { span, .. } | Sexp::List { span, .. } => *span,
        }
    }

    /// The symbol's text, if the node is a symbol.
    pub fn symbol(&self) -> Option<&str> {
        match self {
            Sexp::Symbol { text, .. } => Some(text),
            Sexp::List { .. } => None,
        }
    }

    /// The items, if the node is a list.
    pub fn list(&self) -> Option<&[Sexp]> {
        match self {
            Sexp::List { items, .. } => Some(items),
            Sexp::Symbol { .. } => None,
        }
    }

    /// A short rendering for error messages.
    pub fn describe(&self) -> String {
        match self {
            Sexp::Symbol { text, .. } => format!("{text:?}"),
            Sexp::List { items, .. } => match items.first().and_then(Sexp::symbol) {
                Some(head) => format!("a list starting with {head:?}"),
                None if items.is_empty() => "an empty list".to_string(),
                None => "a list".to_string(),
            },
        }
    }
}

/// Builds a parse error at `span` of `file`.
pub(crate) fn error(file: &str, span: Span, message: impl Into<String>) -> Error {
    Error::Parse {
        file: file.to_string(),
        line: span.line,
        column: span.column,
        message: message.into(),
    }
}

/// Splits `text` into top-level s-expressions; `;` starts a comment up to the end of the line.
pub(crate) fn parse(text: &str, file: &str) -> Result<Vec<Sexp>> {
    let mut stack: Vec<(Span, Vec<Sexp>)> = Vec::new();
    let mut top = Vec::new();
    let mut line = 1;
    let mut column = 0;
    let mut chars = text.chars().peekable();
    let mut symbol: Option<(Span, String)> = None;

    fn flush(
        symbol: &mut Option<(Span, String)>,
        stack: &mut [(Span, Vec<Sexp>)],
        top: &mut Vec<Sexp>,
    ) {
        if let Some((span, text)) = symbol.take() {
            let node = Sexp::Symbol {
                text: text.to_lowercase(),
                span,
            };
            match stack.last_mut() {
                Some((_, items)) => items.push(node),
                None => top.push(node),
            }
        }
    }

    while let Some(c) = chars.next() {
        if c == '\n' {
            flush(&mut symbol, &mut stack, &mut top);
            line += 1;
            column = 0;
            continue;
        }
        column += 1;
        let here = Span { line, column };
        match c {
            ';' => {
                flush(&mut symbol, &mut stack, &mut top);
                while chars.peek().is_some_and(|&n| n != '\n') {
                    chars.next();
                }
            }
            '(' => {
                flush(&mut symbol, &mut stack, &mut top);
                stack.push((here, Vec::new()));
            }
            ')' => {
                flush(&mut symbol, &mut stack, &mut top);
                let Some((span, items)) = stack.pop() else {
                    return Err(error(file, here, "unbalanced ')': no list is open here"));
                };
                let node = Sexp::List { items, span };
                match stack.last_mut() {
                    Some((_, parent)) => parent.push(node),
                    None => top.push(node),
                }
            }
            c if c.is_whitespace() => flush(&mut symbol, &mut stack, &mut top),
            c if c.is_control() => {
                return Err(error(
                    file,
                    here,
                    format!("unexpected control character U+{:04X}", c as u32),
                ));
            }
            c => match &mut symbol {
                Some((_, text)) => text.push(c),
                None => symbol = Some((here, c.to_string())),
            },
        }
    }
    flush(&mut symbol, &mut stack, &mut top);
    if let Some((span, _)) = stack.last() {
        return Err(error(
            file,
            *span,
            format!(
                "'(' is never closed (the text ends at line {line}, column {})",
                column + 1
            ),
        ));
    }
    Ok(top)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_and_case() {
        let parsed = parse("; c\n(Define (X ?y))\n", "t").unwrap();
        let Sexp::List { items, span } = &parsed[0] else {
            panic!("not a list")
        };
        assert_eq!(*span, Span { line: 2, column: 1 });
        assert_eq!(items[0].symbol(), Some("define"));
        let inner = items[1].list().unwrap();
        assert_eq!(
            inner[1].span(),
            Span {
                line: 2,
                column: 12
            }
        );
    }

    #[test]
    fn unbalanced_reports_position() {
        let err = parse("(a\n  (b c)", "f.pddl").unwrap_err().to_string();
        assert!(err.starts_with("f.pddl:1:1:"), "{err}");
        let err = parse("(a))", "f.pddl").unwrap_err().to_string();
        assert!(err.starts_with("f.pddl:1:4:"), "{err}");
    }
}
