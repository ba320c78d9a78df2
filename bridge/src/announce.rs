//! This host's processes as zenoh liveliness tokens: for each `--announce-node NAME`, a thread lists the
//! iceoryx2 nodes of the prefix every [`CHECK_EVERY`] and holds the token `selforg/L/H/node/NAME` while a live
//! node NAME exists. The peer's bridge mirrors it ([`crate::inbound`]), so a killed remote process is a dead
//! upstream there as it is here. The thread runs at nice 19 (listing costs ~1 ms) and sleeps in between.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::{CallbackProgression, Node, NodeState, ipc};
use zenoh::Wait;

use crate::link::Keys;

/// The longest a process's death goes unannounced (as the compensator's own check).
pub const CHECK_EVERY: Duration = Duration::from_millis(50);

/// Starts the thread (none when `names` is empty); it ends when `shared` asks for a stop.
pub fn start(
    prefix: &str,
    names: Vec<String>,
    session: zenoh::Session,
    keys: Keys,
    host: String,
    shared: Arc<crate::Shared>,
) -> anyhow::Result<Option<JoinHandle<()>>> {
    if names.is_empty() {
        return Ok(None);
    }
    let config = protocol::iceoryx2_config(prefix)?;
    let handle = std::thread::Builder::new().name("announce".into()).spawn(move || {
        if let Err(e) = runtime::sched::make_current_thread_low_priority() {
            runtime::log!(crate::PROCESS, "warning: the announce thread stays at normal priority: {e}");
        }
        let mut tokens: BTreeMap<String, zenoh::liveliness::LivelinessToken> = BTreeMap::new();
        while !shared.stop_requested() {
            let mut alive: Vec<String> = Vec::new();
            let listed = Node::<ipc::Service>::list(&config, |state| {
                if let NodeState::Alive(view) = state
                    && let Some(details) = view.details()
                {
                    let name = details.name().as_str().to_string();
                    if names.contains(&name) {
                        alive.push(name);
                    }
                }
                CallbackProgression::Continue
            });
            if listed.is_ok() {
                for name in &names {
                    let up = alive.contains(name);
                    if up && !tokens.contains_key(name) {
                        match session.liveliness().declare_token(keys.node(&host, name)).wait() {
                            Ok(token) => {
                                runtime::log!(crate::PROCESS, "announcing {name} (its node is alive here)");
                                tokens.insert(name.clone(), token);
                            }
                            Err(e) => runtime::log!(crate::PROCESS, "warning: cannot declare the token of {name}: {e}"),
                        }
                    } else if !up && let Some(token) = tokens.remove(name) {
                        runtime::log!(crate::PROCESS, "{name} is gone here: its token is withdrawn");
                        let _ = token.undeclare().wait();
                    }
                }
            }
            std::thread::park_timeout(CHECK_EVERY);
        }
    })?;
    Ok(Some(handle))
}
