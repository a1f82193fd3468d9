//! Input errors and their plain-text, miette-like rendering.

use std::fmt::{self, Write as _};

use super::locate::{Lines, Span, floor_boundary};
use super::path::JsonPath;

/// Lines longer than this (in chars) are shown as a window around the caret.
const MAX_SNIPPET_CHARS: usize = 120;
const WINDOW_BEFORE: usize = 40;

/// The source line of a problem with the part to underline.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Snippet {
    /// 1-based line number.
    pub line: usize,
    /// The line as displayed (control chars replaced, long lines cut with `...`).
    pub text: String,
    /// 1-based char column in `text` where the caret starts.
    pub caret_col: usize,
    /// Number of carets (at least 1).
    pub caret_len: usize,
}

impl Snippet {
    /// Snippet of the line holding `span.start`; the caret covers the span up
    /// to the end of that line.
    pub fn new(source: &str, span: Span) -> Self {
        Self::from_lines(&Lines::new(source), span)
    }

    /// Like [`Snippet::new`], reusing a line index.
    pub fn from_lines(lines: &Lines<'_>, span: Span) -> Self {
        let source = lines.text();
        let start = floor_boundary(source, span.start);
        let end = floor_boundary(source, span.end.max(start));
        let (line, col) = lines.line_col(start);
        let bounds = lines.line_span(line);
        let full = &source[bounds.start..bounds.end];
        let raw = full.strip_suffix('\r').unwrap_or(full);
        let clean = |c: char| {
            if c.is_control() && c != '\t' {
                '\u{FFFD}'
            } else {
                c
            }
        };
        let span_chars = source[start..end.min(bounds.end).max(start)]
            .chars()
            .count();
        let n_chars = raw.chars().count();
        let mut caret_len = span_chars.clamp(1, n_chars.saturating_sub(col - 1).max(1));
        let mut caret_col = col;
        let text = if n_chars > MAX_SNIPPET_CHARS {
            let from = (col - 1).saturating_sub(WINDOW_BEFORE);
            let to = (from + MAX_SNIPPET_CHARS).min(n_chars);
            let mut t = String::new();
            if from > 0 {
                t.push_str("...");
                caret_col = col - from + 3;
            }
            t.extend(raw.chars().skip(from).take(to - from).map(clean));
            if to < n_chars {
                t.push_str("...");
            }
            caret_len = caret_len.min((to + 1).saturating_sub(col).max(1));
            t
        } else {
            raw.chars().map(clean).collect()
        };
        Snippet {
            line,
            text,
            caret_col,
            caret_len,
        }
    }
}

/// One located problem.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Diagnostic {
    pub path: JsonPath,
    /// 1-based line.
    pub line: usize,
    /// 1-based column, in chars.
    pub column: usize,
    pub message: String,
    pub snippet: Snippet,
}

impl Diagnostic {
    /// A diagnostic pointing at `span` of `source`.
    pub fn new(source: &str, span: Span, path: JsonPath, message: impl Into<String>) -> Self {
        Self::from_lines(&Lines::new(source), span, path, message)
    }

    /// Like [`Diagnostic::new`], reusing a line index.
    pub fn from_lines(
        lines: &Lines<'_>,
        span: Span,
        path: JsonPath,
        message: impl Into<String>,
    ) -> Self {
        let (line, column) = lines.line_col(span.start);
        Diagnostic {
            path,
            line,
            column,
            message: message.into(),
            snippet: Snippet::from_lines(lines, span),
        }
    }

    /// Plain-text rendering (no trailing newline).
    pub fn render(&self, file: &str) -> String {
        render_block(
            file,
            self.line,
            self.column,
            &self.path,
            &self.message,
            &self.snippet,
        )
    }
}

fn render_block(
    file: &str,
    line: usize,
    column: usize,
    path: &JsonPath,
    message: &str,
    snippet: &Snippet,
) -> String {
    let mut out = format!("error: {file}:{line}:{column}: ");
    if !path.is_root() {
        let _ = write!(out, "{path}: ");
    }
    out.push_str(message);
    let num = snippet.line.to_string();
    let pad = " ".repeat(num.len());
    let indent: String = snippet
        .text
        .chars()
        .take(snippet.caret_col.saturating_sub(1))
        .map(|c| if c == '\t' { '\t' } else { ' ' })
        .collect();
    let lines = [
        format!("{pad} |"),
        format!("{num} | {}", snippet.text),
        format!("{pad} | {indent}{}", "^".repeat(snippet.caret_len.max(1))),
    ];
    for l in lines {
        out.push('\n');
        out.push_str(l.trim_end());
    }
    out
}

/// Why an input file could not be loaded. `Display` gives the same text as
/// [`render`].
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// The file could not be read.
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    /// Not valid JSON, or JSON that does not fit the expected types (wrong
    /// type, unknown or missing field, number out of range, bad UTF-8).
    Syntax {
        file: String,
        line: usize,
        column: usize,
        path: JsonPath,
        message: String,
        snippet: Box<Snippet>,
    },
    /// Well-formed but semantically invalid: every problem found.
    Invalid {
        file: String,
        problems: Vec<Diagnostic>,
    },
}

impl InputError {
    pub fn file(&self) -> &str {
        match self {
            InputError::Io { file, .. }
            | InputError::Syntax { file, .. }
            | InputError::Invalid { file, .. } => file,
        }
    }

    /// The located problems (one for `Syntax`, none for `Io`).
    pub fn diagnostics(&self) -> Vec<Diagnostic> {
        match self {
            InputError::Io { .. } => Vec::new(),
            InputError::Syntax {
                line,
                column,
                path,
                message,
                snippet,
                ..
            } => vec![Diagnostic {
                path: path.clone(),
                line: *line,
                column: *column,
                message: message.clone(),
                snippet: (**snippet).clone(),
            }],
            InputError::Invalid { problems, .. } => problems.clone(),
        }
    }
}

/// Renders an error as deterministic plain text (no colors, no trailing
/// newline): one block per problem, as
///
/// ```text
/// error: rolling_stock/bad.json:12:22: cars[0].tare_mass_t: must be > 0 t, found -3
///    |
/// 12 |       "tare_mass_t": -3,
///    |                      ^^
/// ```
pub fn render(err: &InputError) -> String {
    match err {
        InputError::Io { file, source } => format!("error: {file}: cannot read file: {source}"),
        InputError::Syntax {
            file,
            line,
            column,
            path,
            message,
            snippet,
        } => render_block(file, *line, *column, path, message, snippet),
        InputError::Invalid { file, problems } => {
            let mut blocks: Vec<String> = problems.iter().map(|d| d.render(file)).collect();
            if problems.len() > 1 {
                blocks.push(format!("{} problems in {file}", problems.len()));
            }
            blocks.join("\n\n")
        }
    }
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&render(self))
    }
}

/// Process exit code for an input error: 1 (invalid input) for all kinds.
pub fn exit_code(err: &InputError) -> i32 {
    match err {
        InputError::Io { .. } | InputError::Syntax { .. } | InputError::Invalid { .. } => {
            EXIT_INVALID_INPUT
        }
    }
}

/// Exit code for invalid input (see [`exit_code`]).
pub const EXIT_INVALID_INPUT: i32 = 1;
/// Exit code for command-line usage errors (used by the CLI).
pub const EXIT_USAGE: i32 = 2;
