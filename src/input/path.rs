//! JSON paths such as `services[3].stops[2].dwell_s`.

use std::fmt;

/// One step of a [`JsonPath`]: an object key or an array index.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum PathSeg {
    Key(String),
    Index(usize),
}

impl From<&str> for PathSeg {
    fn from(key: &str) -> Self {
        PathSeg::Key(key.to_owned())
    }
}

impl From<String> for PathSeg {
    fn from(key: String) -> Self {
        PathSeg::Key(key)
    }
}

impl From<usize> for PathSeg {
    fn from(index: usize) -> Self {
        PathSeg::Index(index)
    }
}

/// A path from the document root to a value. The root is the empty path.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash)]
pub struct JsonPath(pub Vec<PathSeg>);

impl JsonPath {
    pub fn root() -> Self {
        JsonPath(Vec::new())
    }

    pub fn is_root(&self) -> bool {
        self.0.is_empty()
    }

    pub fn segments(&self) -> &[PathSeg] {
        &self.0
    }

    pub fn push(&mut self, seg: impl Into<PathSeg>) {
        self.0.push(seg.into());
    }

    pub fn pop(&mut self) -> Option<PathSeg> {
        self.0.pop()
    }

    /// A copy of `self` with `seg` appended.
    pub fn join(&self, seg: impl Into<PathSeg>) -> Self {
        let mut p = self.clone();
        p.push(seg);
        p
    }

    /// Converts a path recorded by `serde_path_to_error`. Stops at the first
    /// segment it cannot represent.
    pub fn from_serde(path: &serde_path_to_error::Path) -> Self {
        use serde_path_to_error::Segment;
        let mut out = JsonPath::root();
        for seg in path.iter() {
            match seg {
                Segment::Seq { index } => out.push(*index),
                Segment::Map { key } => out.push(key.as_str()),
                Segment::Enum { variant } => out.push(variant.as_str()),
                Segment::Unknown => break,
            }
        }
        out
    }
}

impl<S: Into<PathSeg>> FromIterator<S> for JsonPath {
    fn from_iter<I: IntoIterator<Item = S>>(iter: I) -> Self {
        JsonPath(iter.into_iter().map(Into::into).collect())
    }
}

fn is_plain_key(key: &str) -> bool {
    let mut chars = key.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Prints `a.b[2].c`; keys that are not identifiers print as `["odd key"]`;
/// the root prints as `(root)`.
impl fmt::Display for JsonPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_empty() {
            return f.write_str("(root)");
        }
        for (i, seg) in self.0.iter().enumerate() {
            match seg {
                PathSeg::Key(k) if is_plain_key(k) => {
                    if i > 0 {
                        f.write_str(".")?;
                    }
                    f.write_str(k)?;
                }
                PathSeg::Key(k) => {
                    let quoted = serde_json::to_string(k).map_err(|_| fmt::Error)?;
                    write!(f, "[{quoted}]")?;
                }
                PathSeg::Index(n) => write!(f, "[{n}]")?,
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display() {
        let p: JsonPath = [
            PathSeg::from("services"),
            3.into(),
            "stops".into(),
            2.into(),
            "dwell_s".into(),
        ]
        .into_iter()
        .collect();
        assert_eq!(p.to_string(), "services[3].stops[2].dwell_s");
        assert_eq!(JsonPath::root().to_string(), "(root)");
        let odd = JsonPath::root().join(0).join("a b").join("x");
        assert_eq!(odd.to_string(), r#"[0]["a b"].x"#);
    }
}
