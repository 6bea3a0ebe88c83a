//! A YAML document as a tree of values that remember where they were written (line and column), read with
//! `serde-saphyr`, so that errors in map sidecars and parameter files can name the line of the key at fault.

use serde::Deserialize;
use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};
/// A value with the locations where it was written, and a location (line and column, 1-based; 0 unknown).
pub use serde_saphyr::{Location, Spanned};
use std::fmt;

/// One YAML value, scalars typed by the YAML 1.2 core schema; mappings keep their keys in file order.
#[derive(Debug)]
pub enum Node {
    /// A string.
    Str(String),
    /// An integer.
    Int(i128),
    /// A floating-point number.
    Float(f64),
    /// A boolean.
    Bool(bool),
    /// `null` or an empty value.
    Null,
    /// A sequence.
    Seq(Vec<Spanned<Node>>),
    /// `(key, value)` pairs in file order; keys are written as text (a number key becomes its decimal form).
    Map(Vec<(Spanned<String>, Spanned<Node>)>),
}

impl Node {
    /// A short description of the value's kind, for messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Node::Str(_) => "a string",
            Node::Int(_) => "an integer",
            Node::Float(_) => "a number",
            Node::Bool(_) => "a boolean",
            Node::Null => "nothing (null)",
            Node::Seq(_) => "a sequence",
            Node::Map(_) => "a mapping",
        }
    }

    /// The value as a number (an int, a float, or a string holding one, as ROS's yaml-cpp reads them).
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Node::Int(i) => Some(*i as f64),
            Node::Float(x) => Some(*x),
            Node::Str(s) => s.trim().parse::<f64>().ok(),
            _ => None,
        }
    }

    /// The value as a non-negative integer (a float with no fractional part is accepted: `1000.0`).
    pub fn as_count(&self) -> Option<usize> {
        match self {
            Node::Int(i) => usize::try_from(*i).ok(),
            Node::Float(x) if x.fract() == 0.0 && *x >= 0.0 && *x < 1e15 => Some(*x as usize),
            Node::Str(s) => s.trim().parse::<usize>().ok(),
            _ => None,
        }
    }

    /// The value as a boolean (YAML booleans, and `0`/`1`).
    pub fn as_bool(&self) -> Option<bool> {
        match self {
            Node::Bool(b) => Some(*b),
            Node::Int(0) => Some(false),
            Node::Int(1) => Some(true),
            Node::Str(s) => match s.trim() {
                "true" | "True" | "TRUE" => Some(true),
                "false" | "False" | "FALSE" => Some(false),
                _ => None,
            },
            _ => None,
        }
    }

    /// The value as text (strings, and the text of scalars).
    pub fn as_text(&self) -> Option<String> {
        match self {
            Node::Str(s) => Some(s.clone()),
            Node::Int(i) => Some(i.to_string()),
            Node::Float(x) => Some(x.to_string()),
            Node::Bool(b) => Some(b.to_string()),
            _ => None,
        }
    }

    /// The value shown in a message: scalars as written, containers by kind.
    pub fn shown(&self) -> String {
        match self {
            Node::Str(s) => shown_text(s),
            Node::Int(i) => i.to_string(),
            Node::Float(x) => shown_number(*x),
            Node::Bool(b) => b.to_string(),
            other => other.kind().to_string(),
        }
    }

    /// The entry `key` of a mapping.
    pub fn get(&self, key: &str) -> Option<&Spanned<Node>> {
        match self {
            Node::Map(entries) => entries.iter().find(|(k, _)| k.value == key).map(|(_, v)| v),
            _ => None,
        }
    }
}

impl<'de> Deserialize<'de> for Node {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct NodeVisitor;
        impl<'de> Visitor<'de> for NodeVisitor {
            type Value = Node;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("any YAML value")
            }
            fn visit_str<E>(self, v: &str) -> Result<Node, E> {
                Ok(Node::Str(v.to_owned()))
            }
            fn visit_string<E>(self, v: String) -> Result<Node, E> {
                Ok(Node::Str(v))
            }
            fn visit_bool<E>(self, v: bool) -> Result<Node, E> {
                Ok(Node::Bool(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Node, E> {
                Ok(Node::Int(i128::from(v)))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Node, E> {
                Ok(Node::Int(i128::from(v)))
            }
            fn visit_i128<E>(self, v: i128) -> Result<Node, E> {
                Ok(Node::Int(v))
            }
            fn visit_u128<E: de::Error>(self, v: u128) -> Result<Node, E> {
                i128::try_from(v).map(Node::Int).map_err(|_| E::custom("integer too large"))
            }
            fn visit_f64<E>(self, v: f64) -> Result<Node, E> {
                Ok(Node::Float(v))
            }
            fn visit_unit<E>(self) -> Result<Node, E> {
                Ok(Node::Null)
            }
            fn visit_none<E>(self) -> Result<Node, E> {
                Ok(Node::Null)
            }
            fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Node, D::Error> {
                Node::deserialize(d)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Node, A::Error> {
                let mut items = Vec::new();
                while let Some(item) = seq.next_element::<Spanned<Node>>()? {
                    items.push(item);
                }
                Ok(Node::Seq(items))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Node, A::Error> {
                let mut entries = Vec::new();
                // Keys are read as text, so that `y` or `on` stay names (YAML 1.1 would make them booleans).
                while let Some(key) = map.next_key::<Spanned<String>>()? {
                    let value = map.next_value::<Spanned<Node>>()?;
                    entries.push((key, value));
                }
                Ok(Node::Map(entries))
            }
        }
        deserializer.deserialize_any(NodeVisitor)
    }
}

pub use mcl_geometry::shown::{SHOWN_TEXT_CHARS, shown_number, shown_text};

/// The key of a `key: value` line of a YAML text (1-based `line`, leading spaces and a `- ` ignored), for naming
/// the parameter of a syntax error the YAML parser reports only by position.
pub fn key_on_line(text: &str, line: u64) -> Option<&str> {
    let l = text.lines().nth(usize::try_from(line).ok()?.checked_sub(1)?)?;
    let l = l.trim_start();
    let l = l.strip_prefix("- ").unwrap_or(l).trim_start();
    let (k, _) = l.split_once(':')?;
    (!k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')).then_some(k)
}

/// The 1-based line of a location, or `None` where the parser could not tell.
pub fn line_of(loc: &serde_saphyr::Location) -> Option<u64> {
    (loc.line() > 0).then(|| loc.line())
}

/// serde-saphyr's words for a refused `.nan`, `.inf` or overflowing number and for a duplicate key, said as what the
/// file must hold (rather than how to configure the parser).
pub fn plain_policy(message: String) -> String {
    if let Some(m) = message.strip_suffix(" rejected by the configured policy") {
        format!("{m}: every number must be finite")
    } else if let Some(m) = message.strip_suffix(", set DuplicateKeyPolicy in Options if acceptable") {
        format!("{m} (each key may be given once)")
    } else {
        message
    }
}

/// Parses a YAML document into a [`Node`] tree; the error is `(line, message)`.
pub fn parse(text: &str) -> Result<Spanned<Node>, (Option<u64>, String)> {
    if text.trim().is_empty() {
        return Ok(Spanned::new(
            Node::Map(Vec::new()),
            serde_saphyr::Location::UNKNOWN,
            serde_saphyr::Location::UNKNOWN,
        ));
    }
    serde_saphyr::from_str::<Spanned<Node>>(text).map_err(|e| {
        let line = e.location().as_ref().and_then(line_of);
        let mut message = e.without_snippet().to_string();
        // serde-saphyr appends " at line L, column C"; the line is reported separately.
        if let Some(i) = message.rfind(" at line ") {
            message.truncate(i);
        }
        (line, plain_policy(message))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_key_of_a_line_names_a_refused_value() {
        let text = "alpha1: 0.2\namcl:\n  ros__parameters:\n    z_hit: 1e400\n  - max_beams: 3\n# c: 1\n";
        assert_eq!(key_on_line(text, 1), Some("alpha1"));
        assert_eq!(key_on_line(text, 4), Some("z_hit"));
        assert_eq!(key_on_line(text, 5), Some("max_beams"));
        assert_eq!(key_on_line(text, 6), None, "a comment is not a key");
        assert_eq!(key_on_line(text, 0), None);
        assert_eq!(key_on_line(text, 99), None);
        let e = parse("sigma_hit: .nan\n").unwrap_err();
        assert_eq!(e, (Some(1), "non-finite float `.nan`: every number must be finite".to_string()));
    }

    #[test]
    fn nested_mappings_keep_key_lines_and_types() {
        let text = "amcl:\n  ros__parameters:\n    alpha1: 0.2\n    max_beams: 60\n    do_beamskip: false\n    \
                    laser_model_type: \"likelihood_field\"\n    origin: [1, 2.5]\n";
        let root = parse(text).unwrap();
        let inner = root.value.get("amcl").unwrap().value.get("ros__parameters").unwrap();
        let Node::Map(entries) = &inner.value else { panic!("not a map") };
        let keys: Vec<(&str, Option<u64>)> =
            entries.iter().map(|(k, _)| (k.value.as_str(), line_of(&k.referenced))).collect();
        assert_eq!(
            keys,
            [
                ("alpha1", Some(3)),
                ("max_beams", Some(4)),
                ("do_beamskip", Some(5)),
                ("laser_model_type", Some(6)),
                ("origin", Some(7))
            ]
        );
        assert_eq!(inner.value.get("alpha1").unwrap().value.as_f64(), Some(0.2));
        assert_eq!(inner.value.get("max_beams").unwrap().value.as_count(), Some(60));
        assert_eq!(inner.value.get("do_beamskip").unwrap().value.as_bool(), Some(false));
        assert!(matches!(inner.value.get("origin").unwrap().value, Node::Seq(ref v) if v.len() == 2));
    }

    #[test]
    fn syntax_errors_have_a_line() {
        let (line, message) = parse("a: 1\nb: [1, 2\nc: 3\n").unwrap_err();
        assert!(line.is_some(), "{message}");
        assert!(parse("").is_ok());
    }
}
