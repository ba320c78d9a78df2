//! The heads message: every second each bridge puts its instance, its start and the newest sequence number of
//! every service it exports (`instance=…;started_ms=…;estimate=12;mode=0`). A peer that has less fetches the
//! rest from the replay ring, so a frame that no live put delivered (sent before the peer's subscription was
//! known, or lost as a session dropped) arrives at most a second late instead of never.

use crate::kind::Kind;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Heads {
    pub instance: u64,
    pub started_ms: u64,
    pub newest: Vec<(Kind, u64)>,
}

impl Heads {
    pub fn encode(&self) -> String {
        let mut s = format!("instance={:016x};started_ms={}", self.instance, self.started_ms);
        for (kind, seq) in &self.newest {
            s.push_str(&format!(";{}={seq}", kind.short()));
        }
        s
    }

    pub fn decode(text: &str) -> Result<Heads, String> {
        let mut heads = Heads { instance: 0, started_ms: 0, newest: Vec::new() };
        let mut have_instance = false;
        for part in text.split(';') {
            let (key, value) = part.split_once('=').ok_or_else(|| format!("heads: '{part}' is not key=value"))?;
            match key {
                "instance" => {
                    heads.instance =
                        u64::from_str_radix(value, 16).map_err(|_| format!("heads: instance '{value}'"))?;
                    have_instance = true;
                }
                "started_ms" => heads.started_ms = value.parse().map_err(|_| format!("heads: started_ms '{value}'"))?,
                service => heads
                    .newest
                    .push((service.parse()?, value.parse().map_err(|_| format!("heads: {service}={value}"))?)),
            }
        }
        if !have_instance {
            return Err(format!("heads: no instance in '{text}'"));
        }
        Ok(heads)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let h = Heads { instance: 0xdead, started_ms: 5, newest: vec![(Kind::Estimate, 12), (Kind::Mode, 0)] };
        assert_eq!(Heads::decode(&h.encode()), Ok(h));
        assert!(Heads::decode("estimate=1").unwrap_err().contains("no instance"));
        assert!(Heads::decode("instance=1;bogus=2").unwrap_err().contains("'bogus'"));
    }
}
