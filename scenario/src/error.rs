//! Errors of reading a scenario: each is one line, `FILE:LINE:COLUMN: what`, naming the table, key and value.

use std::fmt;

/// A 1-based line and column in a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Location {
    pub line: u32,
    pub column: u32,
}

impl Location {
    /// The line and column of byte offset `offset` in `text` (columns count characters).
    pub fn of_offset(text: &str, offset: usize) -> Location {
        let offset = offset.min(text.len());
        let before = &text[..floor_char_boundary(text, offset)];
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let line = before.matches('\n').count() + 1;
        let column = before[line_start..].chars().count() + 1;
        Location { line: line.try_into().unwrap_or(u32::MAX), column: column.try_into().unwrap_or(u32::MAX) }
    }
}

fn floor_char_boundary(text: &str, mut offset: usize) -> usize {
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    offset
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.line, self.column)
    }
}

/// Why a scenario could not be read. `origin` is the file path (or the name given to
/// [`Scenario::from_str`](crate::Scenario::from_str)); `table` is written as in the file, e.g. `[run]` or
/// `[[fault]] #2` (1-based).
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{origin}: cannot read scenario: {source}")]
    Read {
        origin: String,
        #[source]
        source: std::io::Error,
    },
    /// Not valid TOML, or a value of the wrong type (e.g. a string where a number belongs).
    #[error("{origin}:{location}: {message}")]
    Syntax { origin: String, location: Location, message: String },
    /// A key (or table) the format does not have.
    #[error("{origin}:{location}: unknown key '{key}' in {table} (expected {expected})")]
    UnknownKey { origin: String, location: Location, table: String, key: String, expected: String },
    /// A required key (or table) is absent.
    #[error("{origin}:{location}: missing key '{key}' in {table}")]
    MissingKey { origin: String, location: Location, table: String, key: String },
    /// A value that breaks a validation rule; `value` is the text as written in the file.
    #[error("{origin}:{location}: {table} {key} = {value}: {rule}")]
    Invalid { origin: String, location: Location, table: String, key: String, value: String, rule: Box<str> },
}

impl ScenarioError {
    /// Where in the file the error is, if it is about a place in the file.
    pub fn location(&self) -> Option<Location> {
        match self {
            ScenarioError::Read { .. } => None,
            ScenarioError::Syntax { location, .. }
            | ScenarioError::UnknownKey { location, .. }
            | ScenarioError::MissingKey { location, .. }
            | ScenarioError::Invalid { location, .. } => Some(*location),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_become_one_based_lines_and_columns() {
        let text = "a = 1\nbé = 2\n";
        assert_eq!(Location::of_offset(text, 0), Location { line: 1, column: 1 });
        assert_eq!(Location::of_offset(text, 6), Location { line: 2, column: 1 });
        // "bé = " is 6 bytes but 5 characters: the '2' is column 6.
        assert_eq!(Location::of_offset(text, 12), Location { line: 2, column: 6 });
        assert_eq!(Location::of_offset(text, 999).line, 3);
    }
}
