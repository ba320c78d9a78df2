//! The replay ring of one exported service: the last `depth` frames sent, so that a peer that missed some (a
//! link that went down, a session that expired, a late joiner) asks for them again by sequence number.
//!
//! This is the bridge's bounded retry: nothing the ring still holds is lost across a link outage; a peer that
//! is further behind than `depth` frames counts the rest as lost (`lost` in its `stats/bridge.json`).

use std::collections::VecDeque;

/// What a peer asks for (query parameters `after`, `before`, `latest`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Range {
    /// Only frames with `seq > after`.
    pub after: u64,
    /// Only frames with `seq < before`.
    pub before: Option<u64>,
    /// Of those, only the newest `latest`.
    pub latest: Option<usize>,
}

impl Range {
    /// The query parameters of this range (`after=N;before=M;latest=K`).
    pub fn to_parameters(self) -> String {
        let mut p = format!("after={}", self.after);
        if let Some(b) = self.before {
            p.push_str(&format!(";before={b}"));
        }
        if let Some(l) = self.latest {
            p.push_str(&format!(";latest={l}"));
        }
        p
    }

    /// Parses what [`Range::to_parameters`] wrote (a missing key is the default).
    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> Result<Range, String> {
        let num = |key: &str| -> Result<Option<u64>, String> {
            get(key)
                .map(|v| v.parse::<u64>().map_err(|_| format!("query parameter {key}={v:?} is not a number")))
                .transpose()
        };
        Ok(Range {
            after: num("after")?.unwrap_or(0),
            before: num("before")?,
            latest: num("latest")?.map(|l| l as usize),
        })
    }
}

/// The last `depth` frames with their sequence numbers (ascending).
#[derive(Debug)]
pub struct Ring {
    depth: usize,
    frames: VecDeque<(u64, Vec<u8>)>,
}

impl Ring {
    pub fn new(depth: usize) -> Ring {
        Ring { depth: depth.max(1), frames: VecDeque::with_capacity(depth.max(1)) }
    }

    /// Keeps `frame` (sequence `seq`, larger than every earlier one), dropping the oldest beyond `depth`.
    pub fn push(&mut self, seq: u64, frame: Vec<u8>) {
        if self.frames.len() == self.depth {
            self.frames.pop_front();
        }
        self.frames.push_back((seq, frame));
    }

    /// The frames of `range`, oldest first.
    pub fn select(&self, range: Range) -> Vec<(u64, Vec<u8>)> {
        let mut out: Vec<(u64, Vec<u8>)> = self
            .frames
            .iter()
            .filter(|(seq, _)| *seq > range.after && range.before.is_none_or(|b| *seq < b))
            .cloned()
            .collect();
        if let Some(latest) = range.latest
            && out.len() > latest
        {
            out.drain(..out.len() - latest);
        }
        out
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring(depth: usize, n: u64) -> Ring {
        let mut r = Ring::new(depth);
        for seq in 1..=n {
            r.push(seq, vec![seq as u8]);
        }
        r
    }

    fn seqs(v: Vec<(u64, Vec<u8>)>) -> Vec<u64> {
        v.into_iter().map(|(s, _)| s).collect()
    }

    #[test]
    fn keeps_the_last_depth_frames() {
        let r = ring(4, 10);
        assert_eq!(r.len(), 4);
        assert_eq!(seqs(r.select(Range::default())), vec![7, 8, 9, 10]);
    }

    #[test]
    fn selects_after_before_latest() {
        let r = ring(16, 10);
        assert_eq!(seqs(r.select(Range { after: 7, ..Range::default() })), vec![8, 9, 10]);
        assert_eq!(seqs(r.select(Range { after: 2, before: Some(5), latest: None })), vec![3, 4]);
        assert_eq!(seqs(r.select(Range { after: 0, before: Some(6), latest: Some(1) })), vec![5]);
    }

    #[test]
    fn parameters_round_trip() {
        let range = Range { after: 3, before: Some(9), latest: Some(1) };
        let text = range.to_parameters();
        let parsed = Range::from_lookup(|k| {
            text.split(';').find_map(|kv| kv.split_once('=').filter(|(key, _)| *key == k).map(|(_, v)| v.to_string()))
        });
        assert_eq!(parsed, Ok(range));
        assert!(Range::from_lookup(|k| (k == "after").then(|| "x".to_string())).unwrap_err().contains("after"));
    }
}
