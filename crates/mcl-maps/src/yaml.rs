//! The YAML side of the ROS-style sidecar files (map and mosaic): a top-level mapping read with `serde-saphyr` into
//! values that keep their line and column, and typed field readers whose errors quote the value as written.
//!
//! Values are checked here rather than by serde so that every message can say which field, on which line, expected
//! what, and got what (`field 'resolution': expected a positive number, got "-0.05"`).

use crate::error::MapError;
use crate::spanned::{Node, line_of, plain_policy, shown_number, shown_text};
use mcl_geometry::Pose2;
use mcl_geometry::grid::{MAX_COORDINATE, MIN_RESOLUTION};
use serde_saphyr::Spanned;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What to do with keys a format does not define.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UnknownFields {
    /// Reject the file (the default: a misspelt key would otherwise be silently ignored).
    #[default]
    Error,
    /// Accept the file and report each unknown key in the returned warnings.
    Warn,
}

/// A parsed top-level mapping with the text it came from.
pub(crate) struct Doc<'t> {
    text: &'t str,
    path: &'t Path,
    entries: BTreeMap<String, Spanned<Node>>,
}

fn column_of(loc: &serde_saphyr::Location) -> Option<u64> {
    (loc.column() > 0).then(|| loc.column())
}

impl<'t> Doc<'t> {
    /// Parses `text` as a YAML mapping; `path` names the file in errors.
    pub(crate) fn parse(text: &'t str, path: &'t Path) -> Result<Self, MapError> {
        let entries: BTreeMap<String, Spanned<Node>> = serde_saphyr::from_str(text).map_err(|e| {
            let loc = e.location();
            let mut message = e.without_snippet().to_string();
            // serde-saphyr appends " at line L, column C"; the location is already in our prefix.
            if let Some(i) = message.rfind(" at line ") {
                message.truncate(i);
            }
            let mut message = plain_policy(message);
            let line = loc.as_ref().and_then(line_of);
            // Name the field when the error's line is a `key: value` line of the top-level mapping.
            let key = line
                .and_then(|l| text.lines().nth(usize::try_from(l).ok()?.checked_sub(1)?))
                .and_then(|l| l.split_once(':'))
                .map(|(k, _)| k)
                .filter(|k| !k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
            if let Some(key) = key {
                message = format!("field '{key}': {message}");
            }
            MapError::Format {
                path: path.to_path_buf(),
                line,
                column: loc.as_ref().and_then(column_of),
                format: "YAML",
                message,
            }
        })?;
        Ok(Self { text, path, entries })
    }

    /// Checks that every key is one of `known`; returns a warning per unknown key under [`UnknownFields::Warn`].
    pub(crate) fn check_fields(
        &self,
        known: &[&str],
        known_list: &'static str,
        policy: UnknownFields,
    ) -> Result<Vec<String>, MapError> {
        let mut unknown: Vec<(&String, &Spanned<Node>)> =
            self.entries.iter().filter(|(k, _)| !known.contains(&k.as_str())).collect();
        unknown.sort_by_key(|(_, v)| v.referenced.line());
        let mut warnings = Vec::new();
        for (key, value) in unknown {
            let err = MapError::UnknownField {
                path: self.path.to_path_buf(),
                line: line_of(&value.referenced),
                field: key.clone(),
                known: known_list,
            };
            match policy {
                UnknownFields::Error => return Err(err),
                UnknownFields::Warn => warnings.push(err.to_string()),
            }
        }
        Ok(warnings)
    }

    fn get(&self, field: &str) -> Option<&Spanned<Node>> {
        self.entries.get(field)
    }

    fn require(&self, field: &'static str) -> Result<&Spanned<Node>, MapError> {
        self.get(field).ok_or_else(|| MapError::MissingField { path: self.path.to_path_buf(), field })
    }

    /// The value as written in the file, for messages: quoted scalars as their text, others as their source.
    fn shown(&self, node: &Spanned<Node>) -> String {
        match &node.value {
            Node::Str(s) => shown_text(s),
            Node::Null => "nothing (null)".to_owned(),
            Node::Seq(_) => "a sequence".to_owned(),
            Node::Map(_) => "a mapping".to_owned(),
            scalar => {
                let span = node.referenced.span();
                let source = span.byte_offset().zip(span.byte_len()).and_then(|(start, len)| {
                    let start = usize::try_from(start).ok()?;
                    let end = start.checked_add(usize::try_from(len).ok()?)?;
                    self.text.get(start..end)
                });
                match (source, scalar) {
                    (Some(s), _) if !s.is_empty() => shown_text(s),
                    (_, Node::Int(i)) => format!("\"{i}\""),
                    (_, Node::Float(x)) => format!("\"{}\"", shown_number(*x)),
                    (_, Node::Bool(b)) => format!("\"{b}\""),
                    _ => "a value".to_owned(),
                }
            }
        }
    }

    fn field_error(&self, field: impl Into<String>, node: &Spanned<Node>, expected: &str) -> MapError {
        MapError::Field {
            path: self.path.to_path_buf(),
            line: line_of(&node.referenced),
            column: column_of(&node.referenced),
            field: field.into(),
            message: format!("expected {expected}, got {}", self.shown(node)),
        }
    }

    /// A number: a YAML int or float, or a string holding one (yaml-cpp, which ROS uses, reads quoted numbers too).
    fn number_of(&self, field: impl Into<String>, node: &Spanned<Node>, expected: &str) -> Result<f64, MapError> {
        let v = match &node.value {
            Node::Int(i) => Some(*i as f64),
            Node::Float(x) => Some(*x),
            Node::Str(s) => s.trim().parse::<f64>().ok(),
            _ => None,
        };
        match v {
            Some(v) if v.is_finite() => Ok(v),
            _ => Err(self.field_error(field, node, expected)),
        }
    }

    /// A required finite number accepted by `ok`; `expected` describes the accepted values.
    pub(crate) fn number(
        &self,
        field: &'static str,
        expected: &str,
        ok: impl Fn(f64) -> bool,
    ) -> Result<(f64, Option<u64>), MapError> {
        let node = self.require(field)?;
        let v = self.number_of(field, node, expected)?;
        if !ok(v) {
            return Err(self.field_error(field, node, expected));
        }
        Ok((v, line_of(&node.referenced)))
    }

    /// A required non-empty string.
    pub(crate) fn string(&self, field: &'static str) -> Result<String, MapError> {
        let node = self.require(field)?;
        match &node.value {
            Node::Str(s) if !s.trim().is_empty() => Ok(s.clone()),
            _ => Err(self.field_error(field, node, "a non-empty file name")),
        }
    }

    /// An optional string that must be one of `choices`; returns its index, `None` when the key is absent.
    pub(crate) fn optional_choice(&self, field: &'static str, choices: &[&str]) -> Result<Option<usize>, MapError> {
        let Some(node) = self.get(field) else {
            return Ok(None);
        };
        let found = match &node.value {
            Node::Str(s) => choices.iter().position(|c| c == s),
            _ => None,
        };
        match found {
            Some(i) => Ok(Some(i)),
            None => {
                let expected = match choices {
                    [] => "nothing".to_owned(),
                    [one] => one.to_string(),
                    [init @ .., last] => format!("{} or {last}", init.join(", ")),
                };
                Err(self.field_error(field, node, &expected))
            }
        }
    }

    /// A required flag written `0`/`1` (as ROS map_saver writes it) or `false`/`true` (accepted by nav2).
    pub(crate) fn flag(&self, field: &'static str) -> Result<bool, MapError> {
        let node = self.require(field)?;
        match &node.value {
            Node::Int(0) | Node::Bool(false) => Ok(false),
            Node::Int(1) | Node::Bool(true) => Ok(true),
            _ => Err(self.field_error(field, node, "0, 1, false or true")),
        }
    }

    /// A required `[x, y, yaw]` sequence of three finite numbers (metres, metres, radians).
    pub(crate) fn origin(&self, field: &'static str) -> Result<Pose2, MapError> {
        let node = self.require(field)?;
        let expected = "a sequence of three numbers [x, y, yaw]";
        let Node::Seq(items) = &node.value else {
            return Err(self.field_error(field, node, expected));
        };
        if items.len() != 3 {
            return Err(MapError::Field {
                path: self.path.to_path_buf(),
                line: line_of(&node.referenced),
                column: column_of(&node.referenced),
                field: field.to_owned(),
                message: format!("expected {expected}, got {} elements", items.len()),
            });
        }
        let mut v = [0.0; 3];
        for (i, (item, slot)) in items.iter().zip(v.iter_mut()).enumerate() {
            let name = ["x (metres)", "y (metres)", "yaw (radians)"][i];
            *slot = self.number_of(format!("{field}[{i}]"), item, &format!("a finite number for {name}"))?;
            if i < 2 && slot.abs() > MAX_COORDINATE {
                let expected = format!("a number within ±{MAX_COORDINATE:e} for {name}");
                return Err(self.field_error(format!("{field}[{i}]"), item, &expected));
            }
        }
        Ok(Pose2::new(v[0], v[1], v[2]))
    }

    /// The required `resolution` field: a positive number, and at least [`MIN_RESOLUTION`] metres per cell.
    pub(crate) fn resolution(&self) -> Result<f64, MapError> {
        let (v, line) = self.number("resolution", "a positive number", |v| v > 0.0)?;
        if v < MIN_RESOLUTION {
            return Err(self.error_at(
                "resolution",
                line,
                format!(
                    "{v:e} m per cell is finer than the {MIN_RESOLUTION:e} m the sensor models can resolve (beam end \
                     points are computed in single-precision cells)"
                ),
            ));
        }
        Ok(v)
    }

    /// A Field error about `field` at `line` with a free message.
    pub(crate) fn error_at(&self, field: &str, line: Option<u64>, message: String) -> MapError {
        MapError::Field { path: self.path.to_path_buf(), line, column: None, field: field.to_owned(), message }
    }
}

/// The image path of a sidecar: relative paths are relative to the YAML file's folder (as in ROS map_server).
pub(crate) fn resolve_image(yaml_path: &Path, image: &str) -> PathBuf {
    let image = Path::new(image);
    if image.is_absolute() {
        return image.to_path_buf();
    }
    match yaml_path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.join(image),
        _ => image.to_path_buf(),
    }
}

/// A float as YAML 1.2 text that reads back bit for bit (Rust's shortest round-trip form), with a `.` in the
/// mantissa so that YAML 1.1 readers (PyYAML) also see a float.
pub(crate) fn float_text(x: f64) -> String {
    let s = format!("{x:?}");
    match s.find('e') {
        Some(i) if !s[..i].contains('.') => format!("{}.0{}", &s[..i], &s[i..]),
        _ => s,
    }
}

/// A file name as a YAML scalar: plain when it is made of safe characters, double-quoted with escapes otherwise.
pub(crate) fn string_text(s: &str) -> String {
    // Plain only when no YAML 1.1 or 1.2 reader could take it for a number, boolean or null.
    let reserved = ["null", "true", "false", "yes", "no", "on", "off", "y", "n", "inf", "nan", "infinity"];
    let plain = s.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_' || c == '/')
        && s.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-' | '/'))
        && !reserved.contains(&s.to_ascii_lowercase().as_str());
    if plain {
        return s.to_owned();
    }
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 || c as u32 == 0x7f => out.push_str(&format!("\\u{:04X}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float_text_round_trips() {
        for x in [0.05, -0.0, 1e-7, 123456789.125, -std::f64::consts::PI, 1e300, 5e-324] {
            let t = float_text(x);
            assert_eq!(t.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{t}");
            assert!(t.contains('.'), "{t}");
        }
    }

    #[test]
    fn string_text_quotes_when_needed() {
        assert_eq!(string_text("office.pgm"), "office.pgm");
        assert_eq!(string_text("a b.pgm"), "\"a b.pgm\"");
        assert_eq!(string_text("123"), "\"123\"");
        assert_eq!(string_text("true"), "\"true\"");
        assert_eq!(string_text("x\"y\\z"), "\"x\\\"y\\\\z\"");
        for s in ["a b.pgm", "123", "true", "x\"y\\z", "tab\there", ":colon", "-dash", "#hash", ".inf", "0x10", "No"] {
            let yaml = format!("image: {}\n", string_text(s));
            let doc = Doc::parse(&yaml, Path::new("t.yaml")).unwrap();
            assert_eq!(doc.string("image").unwrap(), s, "{yaml}");
        }
    }

    #[test]
    fn yaml_syntax_errors_have_line_and_column() {
        let err = Doc::parse("image: a\nimage: b\n", Path::new("m.yaml")).err().unwrap();
        let text = err.to_string();
        assert!(text.starts_with("m.yaml:2:1: YAML: field 'image': duplicate mapping key"), "{text}");
        let err = Doc::parse("image: a\nresolution: 1e400\n", Path::new("m.yaml")).err().unwrap();
        let text = err.to_string();
        assert!(text.starts_with("m.yaml:2:13: YAML: field 'resolution': non-finite float"), "{text}");
        let err = Doc::parse("- 1\n- 2\n", Path::new("m.yaml")).err().unwrap();
        assert!(err.to_string().starts_with("m.yaml:1:1: YAML:"), "{err}");
    }

    #[test]
    fn resolve_image_is_relative_to_the_yaml_folder() {
        assert_eq!(resolve_image(Path::new("maps/x.yaml"), "x.pgm"), PathBuf::from("maps/x.pgm"));
        assert_eq!(resolve_image(Path::new("x.yaml"), "x.pgm"), PathBuf::from("x.pgm"));
        assert_eq!(resolve_image(Path::new("maps/x.yaml"), "/abs/x.pgm"), PathBuf::from("/abs/x.pgm"));
    }
}
