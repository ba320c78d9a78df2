//! The zenoh side: the session (peer mode, multicast scouting off, explicit endpoints) and the key expressions.
//!
//! Keys, for link `L` and host `H` (letters, digits, `-`):
//!
//! | key | what |
//! |---|---|
//! | `selforg/L/H/data/<service>` | the frames H exports (put, reliable, congestion control `block`) |
//! | `selforg/L/H/replay/<service>` | H's replay ring: `?after=N;before=M;latest=K` answers one reply per frame |
//! | `selforg/L/H/alive/<instance>/<ms>` | liveliness token of H's bridge (one per start: `instance` in hex, its start in UTC ms) |
//! | `selforg/L/H/heads` | put every second: H's instance and newest sequence number per exported service |
//! | `selforg/L/H/node/<name>` | liveliness token per process of H that H announces (`--announce-node`) |
//! | `selforg/L/H/bye` | put once when H's bridge stops on request (its peer may end its run then) |

use std::time::Duration;

use zenoh::Wait;

/// Why the session could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("zenoh configuration key '{key}' = {value}: {message}")]
    Config { key: String, value: String, message: String },
    #[error("cannot open the zenoh session (listen {listen:?}, connect {connect:?}): {message}")]
    Open { listen: Vec<String>, connect: Vec<String>, message: String },
    #[error("'{value}' is not a valid {what} (letters, digits and '-' only)")]
    BadName { what: &'static str, value: String },
}

/// How this host reaches its peer.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// zenoh link lease [ms]: a silent link is declared dead after this long (keep-alives every lease / 4).
    pub lease_ms: u64,
    /// First and longest wait between reconnection attempts [ms].
    pub retry_init_ms: u64,
    pub retry_max_ms: u64,
}

/// Checks a host or link name.
pub fn check_name(what: &'static str, value: &str) -> Result<(), LinkError> {
    if value.is_empty() || !value.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-') {
        return Err(LinkError::BadName { what, value: value.to_string() });
    }
    Ok(())
}

/// The zenoh configuration of `cfg`: peer mode, no multicast scouting, no gossip, only the given endpoints.
pub fn zenoh_config(cfg: &LinkConfig) -> Result<zenoh::Config, LinkError> {
    let mut config = zenoh::Config::default();
    let json = |v: &Vec<String>| serde_json::to_string(v).expect("strings");
    let entries = [
        ("mode", "\"peer\"".to_string()),
        ("scouting/multicast/enabled", "false".to_string()),
        ("scouting/gossip/enabled", "false".to_string()),
        ("listen/endpoints", json(&cfg.listen)),
        ("connect/endpoints", json(&cfg.connect)),
        (
            "connect/retry",
            format!(
                r#"{{"period_init_ms": {}, "period_max_ms": {}, "period_increase_factor": 2}}"#,
                cfg.retry_init_ms, cfg.retry_max_ms
            ),
        ),
        ("transport/link/tx/lease", cfg.lease_ms.to_string()),
        ("transport/link/tx/keep_alive", "4".to_string()),
    ];
    for (key, value) in entries {
        config.insert_json5(key, &value).map_err(|e| LinkError::Config {
            key: key.to_string(),
            value: value.clone(),
            message: e.to_string(),
        })?;
    }
    Ok(config)
}

/// Opens the session.
pub fn open(cfg: &LinkConfig) -> Result<zenoh::Session, LinkError> {
    let config = zenoh_config(cfg)?;
    zenoh::open(config).wait().map_err(|e| LinkError::Open {
        listen: cfg.listen.clone(),
        connect: cfg.connect.clone(),
        message: e.to_string(),
    })
}

/// Key expressions of one link.
#[derive(Debug, Clone)]
pub struct Keys {
    pub link: String,
}

impl Keys {
    pub fn data(&self, host: &str, service: &str) -> String {
        format!("selforg/{}/{host}/data/{service}", self.link)
    }
    pub fn replay(&self, host: &str, service: &str) -> String {
        format!("selforg/{}/{host}/replay/{service}", self.link)
    }
    pub fn alive(&self, host: &str, instance: u64, started_ms: u64) -> String {
        format!("selforg/{}/{host}/alive/{instance:016x}/{started_ms}", self.link)
    }
    pub fn heads(&self, host: &str) -> String {
        format!("selforg/{}/{host}/heads", self.link)
    }
    pub fn node(&self, host: &str, name: &str) -> String {
        format!("selforg/{}/{host}/node/{name}", self.link)
    }
    pub fn bye(&self, host: &str) -> String {
        format!("selforg/{}/{host}/bye", self.link)
    }
    /// Everything of `host`'s liveliness.
    pub fn liveliness_of(&self, host: &str) -> String {
        format!("selforg/{}/{host}/**", self.link)
    }
}

/// A token key of `host` parsed back: the bridge instance or an announced process.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Token {
    /// The bridge instance and its start (UTC ms).
    Alive {
        instance: u64,
        started_ms: u64,
    },
    Node(String),
}

impl Keys {
    pub fn parse_token(&self, host: &str, key: &str) -> Option<Token> {
        let rest = key.strip_prefix(&format!("selforg/{}/{host}/", self.link))?;
        if let Some(alive) = rest.strip_prefix("alive/") {
            let (hex, ms) = alive.split_once('/')?;
            return Some(Token::Alive { instance: u64::from_str_radix(hex, 16).ok()?, started_ms: ms.parse().ok()? });
        }
        rest.strip_prefix("node/").map(|n| Token::Node(n.to_string()))
    }
}

/// How long a replay query waits for its replies.
pub const REPLAY_TIMEOUT: Duration = Duration::from_secs(2);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_parse_back() {
        let k = Keys { link: "t1".into() };
        assert_eq!(
            k.parse_token("b", &k.alive("b", 0xabc, 17)),
            Some(Token::Alive { instance: 0xabc, started_ms: 17 })
        );
        assert_eq!(k.parse_token("b", &k.node("b", "supervisor")), Some(Token::Node("supervisor".into())));
        assert_eq!(k.parse_token("a", &k.node("b", "supervisor")), None);
    }

    #[test]
    fn config_is_peer_without_multicast() {
        let cfg = LinkConfig {
            listen: vec!["tcp/127.0.0.1:0".into()],
            connect: vec![],
            lease_ms: 1000,
            retry_init_ms: 100,
            retry_max_ms: 500,
        };
        let c = zenoh_config(&cfg).unwrap();
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(c.get_json("mode").unwrap(), "\"peer\"");
        assert!(check_name("host", "a_b").unwrap_err().to_string().contains("'a_b'"));
    }
}
