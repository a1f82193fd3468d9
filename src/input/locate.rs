//! Finds where a JSON path lives in the source text.
//!
//! A tolerant hand-written scanner: it works on malformed or truncated text,
//! never recurses (so nesting depth is unbounded) and never panics.

use std::collections::HashMap;

use super::path::PathSeg;

/// Byte range `start..end` in the source text (always on char boundaries).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Span {
    pub start: usize,
    pub end: usize,
}

impl Span {
    pub fn new(start: usize, end: usize) -> Self {
        Span { start, end }
    }

    pub fn len(&self) -> usize {
        self.end.saturating_sub(self.start)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What [`locate`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Found {
    /// The value at the full path.
    Value,
    /// The key of the last segment exists but its value is missing.
    KeyOnly,
    /// Only the first `matched` segments exist; the span is that ancestor's value.
    Ancestor { matched: usize },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Located {
    /// Span to point at (see [`Found`]).
    pub span: Span,
    /// Span of the key (with quotes) of the deepest matched object member, if
    /// the deepest matched segment was a key.
    pub key: Option<Span>,
    pub found: Found,
}

/// Locates `path` in `text`. Keys compare after unescaping; with duplicate
/// keys the first one wins. An empty or blank text gives an empty span.
pub fn locate(text: &str, path: &[PathSeg]) -> Located {
    Locator::new(text).locate(path)
}

/// Deepest path prefix a [`Locator`] remembers.
const MEMO_DEPTH: usize = 32;

/// Locates many paths in one text; remembers what it found so that paths in
/// document order (e.g. every element of a long array) cost linear time overall.
pub struct Locator<'a> {
    s: Scanner<'a>,
    /// Path prefix -> (value start, key span).
    values: HashMap<Vec<PathSeg>, (usize, Option<Span>)>,
    /// Array start -> (index, start) of the furthest element reached.
    arrays: HashMap<usize, (usize, usize)>,
}

impl<'a> Locator<'a> {
    pub fn new(text: &'a str) -> Self {
        Locator {
            s: Scanner::new(text),
            values: HashMap::new(),
            arrays: HashMap::new(),
        }
    }

    /// Same result as [`locate`].
    pub fn locate(&mut self, path: &[PathSeg]) -> Located {
        let s = &self.s;
        let (mut depth, mut pos, mut key) = (0, s.skip_ws(0), None);
        for d in (1..=path.len().min(MEMO_DEPTH)).rev() {
            if let Some(&(p, k)) = self.values.get(&path[..d]) {
                (depth, pos, key) = (d, p, k);
                break;
            }
        }
        while let Some(seg) = path.get(depth) {
            let step = match seg {
                PathSeg::Key(k) => s.member(pos, k),
                PathSeg::Index(i) => {
                    let memo = self.arrays.get(&pos).copied();
                    let (step, reached) = s.element(pos, *i, memo);
                    if let Some(r) = reached {
                        self.arrays.insert(pos, r);
                    }
                    step
                }
            };
            match step {
                Step::Found { key: k, value } => {
                    key = k;
                    pos = value;
                    depth += 1;
                    if depth <= MEMO_DEPTH {
                        self.values.insert(path[..depth].to_vec(), (pos, key));
                    }
                }
                Step::KeyOnly(k) => {
                    return Located {
                        span: k,
                        key: Some(k),
                        found: Found::KeyOnly,
                    };
                }
                Step::Missing => {
                    return Located {
                        span: s.value_span(pos),
                        key,
                        found: Found::Ancestor { matched: depth },
                    };
                }
            }
        }
        Located {
            span: s.value_span(pos),
            key,
            found: Found::Value,
        }
    }
}

/// 1-based line and column (in chars) of byte `offset`; offsets past the end
/// or inside a char are clamped. Use [`Lines`] for many look-ups.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    Lines::new(text).line_col(offset)
}

/// A text with its line starts, for repeated offset -> line:column look-ups.
pub struct Lines<'a> {
    text: &'a str,
    starts: Vec<usize>,
}

impl<'a> Lines<'a> {
    pub fn new(text: &'a str) -> Self {
        let starts = std::iter::once(0)
            .chain(text.match_indices('\n').map(|(i, _)| i + 1))
            .collect();
        Lines { text, starts }
    }

    pub fn text(&self) -> &'a str {
        self.text
    }

    /// See [`line_col`].
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = floor_boundary(self.text, offset);
        let line = self.starts.partition_point(|&s| s <= offset);
        let start = self.starts[line - 1];
        (line, 1 + self.text[start..offset].chars().count())
    }

    /// Byte range of 1-based `line` without its line break (clamped).
    pub fn line_span(&self, line: usize) -> Span {
        let i = line.clamp(1, self.starts.len()) - 1;
        let start = self.starts[i];
        let end = self.starts.get(i + 1).map_or(self.text.len(), |&n| n - 1);
        Span::new(start, end)
    }
}

/// Largest char boundary <= `offset`, clamped to the text length.
pub fn floor_boundary(text: &str, offset: usize) -> usize {
    let mut i = offset.min(text.len());
    while !text.is_char_boundary(i) {
        i -= 1;
    }
    i
}

enum Step {
    Found { key: Option<Span>, value: usize },
    KeyOnly(Span),
    Missing,
}

struct Scanner<'a> {
    text: &'a str,
    b: &'a [u8],
}

fn is_ws(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | b'\r')
}

fn is_delim(b: u8) -> bool {
    is_ws(b) || matches!(b, b',' | b':' | b'[' | b']' | b'{' | b'}' | b'"')
}

impl<'a> Scanner<'a> {
    fn new(text: &'a str) -> Self {
        Scanner {
            text,
            b: text.as_bytes(),
        }
    }

    fn at(&self, i: usize) -> Option<u8> {
        self.b.get(i).copied()
    }

    fn skip_ws(&self, mut i: usize) -> usize {
        while self.at(i).is_some_and(is_ws) {
            i += 1;
        }
        i.min(self.b.len())
    }

    /// End of the string starting at the `"` at `i` (after the closing quote,
    /// or the text end if unterminated), and whether it was terminated.
    fn string_end(&self, i: usize) -> (usize, bool) {
        let mut j = i + 1;
        while let Some(c) = self.at(j) {
            match c {
                b'"' => return (j + 1, true),
                b'\\' => j += 2,
                _ => j += 1,
            }
        }
        (self.b.len(), false)
    }

    /// End of the value starting at `i` (which must not be whitespace). An
    /// empty result (`== i`) means there is no value here.
    fn value_end(&self, i: usize) -> usize {
        match self.at(i) {
            None => i.min(self.b.len()),
            Some(b'"') => self.string_end(i).0,
            Some(b'{' | b'[') => {
                let mut depth = 0usize;
                let mut j = i;
                while let Some(c) = self.at(j) {
                    match c {
                        b'"' => {
                            j = self.string_end(j).0;
                            continue;
                        }
                        b'{' | b'[' => depth += 1,
                        b'}' | b']' => {
                            depth -= 1;
                            if depth == 0 {
                                return j + 1;
                            }
                        }
                        _ => {}
                    }
                    j += 1;
                }
                self.b.len()
            }
            Some(_) => {
                let mut j = i;
                while self.at(j).is_some_and(|c| !is_delim(c)) {
                    j += 1;
                }
                j
            }
        }
    }

    fn value_span(&self, i: usize) -> Span {
        let start = floor_boundary(self.text, i);
        let end = floor_boundary(self.text, self.value_end(start).max(start));
        Span::new(start, end)
    }

    /// Skips the value at `i` and the following `,` if any. Returns the next
    /// position and whether a `,` was seen; `None` if scanning cannot go on.
    fn next_item(&self, i: usize) -> Option<(usize, bool)> {
        let end = self.value_end(i);
        if end == i {
            return None;
        }
        let j = self.skip_ws(end);
        match self.at(j) {
            Some(b',') => Some((self.skip_ws(j + 1), true)),
            _ => Some((j, false)),
        }
    }

    fn member(&self, obj: usize, want: &str) -> Step {
        if self.at(obj) != Some(b'{') {
            return Step::Missing;
        }
        let mut i = self.skip_ws(obj + 1);
        while self.at(i) == Some(b'"') {
            let (kend, closed) = self.string_end(i);
            let key = Span::new(i, kend);
            let matches = closed
                && self
                    .text
                    .get(i + 1..kend - 1)
                    .is_some_and(|raw| unescape(raw) == want);
            let mut j = self.skip_ws(kend);
            if self.at(j) == Some(b':') {
                j = self.skip_ws(j + 1);
            }
            let has_value = self
                .at(j)
                .is_some_and(|c| !matches!(c, b',' | b'}' | b']' | b':'));
            if matches {
                return if has_value {
                    Step::Found {
                        key: Some(key),
                        value: j,
                    }
                } else {
                    Step::KeyOnly(key)
                };
            }
            let next = if has_value {
                self.next_item(j)
            } else {
                match self.at(j) {
                    Some(b',') => Some((self.skip_ws(j + 1), true)),
                    _ => None,
                }
            };
            match next {
                Some((n, true)) => i = n,
                _ => break,
            }
        }
        Step::Missing
    }

    /// Finds element `want` of the array at `arr`, starting from `memo` (an
    /// element index and start reached before) when it is not past `want`.
    /// Also returns the furthest (index, start) reached.
    fn element(
        &self,
        arr: usize,
        want: usize,
        memo: Option<(usize, usize)>,
    ) -> (Step, Option<(usize, usize)>) {
        if self.at(arr) != Some(b'[') {
            return (Step::Missing, None);
        }
        let (mut n, mut i) = match memo {
            Some((n, i)) if n <= want => (n, i),
            _ => (0, self.skip_ws(arr + 1)),
        };
        loop {
            match self.at(i) {
                None | Some(b']' | b',' | b'}' | b':') => return (Step::Missing, None),
                Some(_) if n == want => {
                    return (
                        Step::Found {
                            key: None,
                            value: i,
                        },
                        Some((n, i)),
                    );
                }
                Some(_) => {}
            }
            match self.next_item(i) {
                Some((next, true)) => {
                    i = next;
                    n += 1;
                }
                _ => return (Step::Missing, Some((n, i))),
            }
        }
    }
}

/// Decodes a JSON string body (without quotes). Bad escapes become U+FFFD.
pub fn unescape(raw: &str) -> String {
    if !raw.contains('\\') {
        return raw.to_owned();
    }
    let mut out = String::with_capacity(raw.len());
    let mut chars = raw.chars();
    while let Some(c) = chars.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        match chars.next() {
            Some('"') => out.push('"'),
            Some('\\') => out.push('\\'),
            Some('/') => out.push('/'),
            Some('b') => out.push('\u{8}'),
            Some('f') => out.push('\u{c}'),
            Some('n') => out.push('\n'),
            Some('r') => out.push('\r'),
            Some('t') => out.push('\t'),
            Some('u') => {
                let hi = hex4(&mut chars);
                let c = match hi {
                    Some(h @ 0xD800..=0xDBFF) => {
                        let mut look = chars.clone();
                        let lo = (look.next() == Some('\\') && look.next() == Some('u'))
                            .then(|| hex4(&mut look))
                            .flatten();
                        match lo {
                            Some(l @ 0xDC00..=0xDFFF) => {
                                chars = look;
                                char::from_u32(0x10000 + ((h - 0xD800) << 10) + (l - 0xDC00))
                            }
                            _ => None,
                        }
                    }
                    Some(h) => char::from_u32(h),
                    None => None,
                };
                out.push(c.unwrap_or('\u{FFFD}'));
            }
            _ => out.push('\u{FFFD}'),
        }
    }
    out
}

fn hex4(chars: &mut std::str::Chars<'_>) -> Option<u32> {
    let mut v = 0;
    for _ in 0..4 {
        v = v * 16 + chars.next()?.to_digit(16)?;
    }
    Some(v)
}
