//! Turns a TOML or serde error into a [`ScenarioError`] that names the table and key it is about.
//!
//! toml's errors carry a byte span; serde's messages carry the key (`unknown field `x`, expected `a` or `b``,
//! `missing field `x``). The table is found by re-parsing the document with spans ([`DeTable`]) and looking for
//! the key or value that sits at the error's span.

use crate::error::{Location, ScenarioError};
use std::ops::Range;
use toml::de::{DeTable, DeValue};

/// One step of a path into the document: a key, or an index into an array (of tables).
#[derive(Debug, Clone, PartialEq)]
enum Segment {
    Key(String),
    Index(usize),
}

/// Formats the table at `path` as it is written in the file: `[run]`, `[[fault]] #2`, or "the file".
fn table_name(path: &[Segment]) -> String {
    match path {
        [] => "the file".to_string(),
        [Segment::Key(name)] => format!("[{name}]"),
        [Segment::Key(name), Segment::Index(i)] => format!("[[{name}]] #{}", i + 1),
        _ => {
            let parts: Vec<String> = path
                .iter()
                .map(|s| match s {
                    Segment::Key(k) => k.clone(),
                    Segment::Index(i) => format!("#{}", i + 1),
                })
                .collect();
            format!("[{}]", parts.join("."))
        }
    }
}

/// The `[[name]] #n` form of the n-th (0-based) entry of an array of tables.
pub(crate) fn array_entry_name(name: &str, index: usize) -> String {
    table_name(&[Segment::Key(name.to_string()), Segment::Index(index)])
}

/// The path to the key or value whose span is `span`, if any.
fn find(table: &DeTable<'_>, span: &Range<usize>, path: &mut Vec<Segment>) -> Option<Vec<Segment>> {
    for (key, value) in table {
        path.push(Segment::Key(key.get_ref().to_string()));
        // Inner matches first: an array of one table has the same span as that table.
        let found = if key.span() == *span {
            Some(path.clone())
        } else {
            find_in_value(value.get_ref(), span, path).or_else(|| (value.span() == *span).then(|| path.clone()))
        };
        path.pop();
        if found.is_some() {
            return found;
        }
    }
    None
}

fn find_in_value(value: &DeValue<'_>, span: &Range<usize>, path: &mut Vec<Segment>) -> Option<Vec<Segment>> {
    match value {
        DeValue::Table(table) => find(table, span, path),
        DeValue::Array(items) => items.iter().enumerate().find_map(|(i, item)| {
            path.push(Segment::Index(i));
            let found =
                find_in_value(item.get_ref(), span, path).or_else(|| (item.span() == *span).then(|| path.clone()));
            path.pop();
            found
        }),
        _ => None,
    }
}

/// The text between the first pair of backticks in `text`.
fn first_quoted(text: &str) -> Option<&str> {
    let start = text.find('`')? + 1;
    let len = text[start..].find('`')?;
    Some(&text[start..start + len])
}

/// serde's list of expected names (`` `a`, `b` or `c` ``, `there are no fields`) as `a, b, c`.
fn expected_names(message: &str) -> String {
    match message.split_once("expected ") {
        Some((_, list)) => {
            let names: Vec<&str> = list.split('`').skip(1).step_by(2).collect();
            if names.is_empty() { list.to_string() } else { names.join(", ") }
        }
        None => "no keys here".to_string(),
    }
}

/// Converts a toml/serde error for the document `text` read from `origin`.
pub(crate) fn from_toml_error(origin: &str, text: &str, error: &toml::de::Error) -> ScenarioError {
    let span = error.span().unwrap_or(0..0);
    let location = Location::of_offset(text, span.start);
    let origin = origin.to_string();
    let message = error.message().trim().to_string();
    let path = DeTable::parse(text).ok().and_then(|doc| find(doc.get_ref(), &span, &mut Vec::new()));

    if let (Some(rest), Some(path)) = (message.strip_prefix("unknown field "), &path) {
        let key = first_quoted(rest).unwrap_or(rest).to_string();
        let table = table_name(&path[..path.len().saturating_sub(1)]);
        return ScenarioError::UnknownKey { origin, location, table, key, expected: expected_names(rest) };
    }
    if let Some(rest) = message.strip_prefix("missing field ") {
        let key = first_quoted(rest).unwrap_or(rest).to_string();
        let table = path.as_deref().map_or_else(|| "the file".to_string(), table_name);
        return ScenarioError::MissingKey { origin, location, table, key };
    }
    let message = match path.as_deref() {
        Some([table @ .., Segment::Key(key)]) => format!("{} {key}: {message}", table_name(table)),
        _ => message,
    };
    ScenarioError::Syntax { origin, location, message }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expected_lists_lose_their_backticks() {
        assert_eq!(expected_names("`x`, expected `a` or `b`"), "a, b");
        assert_eq!(expected_names("`x`, expected one of `a`, `b`, `c`"), "a, b, c");
        assert_eq!(expected_names("`x`, there are no fields"), "no keys here");
    }

    #[test]
    fn tables_are_named_as_written() {
        assert_eq!(table_name(&[]), "the file");
        assert_eq!(table_name(&[Segment::Key("run".into())]), "[run]");
        assert_eq!(array_entry_name("fault", 1), "[[fault]] #2");
    }
}
