//! The bare limit: a cross-process ping-pong with the pipeline's payload ([`RawSample`], 120 bytes) and the
//! pipeline's wait strategy, over one of three transports:
//!
//! | [`Transport`] | what it is | blocking wait | busy-poll wait |
//! |---|---|---|---|
//! | `iceoryx2` | raw iceoryx2 0.10: a publish-subscribe service per direction, each paired with an event service | notify after send; `WaitSet` on the listener, then `try_wait` and receive | spin on `receive()`, no notify |
//! | `bus` | the same through the `protocol` crate ([`Bus`], [`Sender`], [`Receiver`], [`Waiter`]) with the `raw` service's settings: exactly what a pipeline hop does | [`Waiter::wait`] (WaitSet) | [`Waiter::wait`] with busy-poll |
//! | `uds` | a connected `SOCK_STREAM` Unix domain socket, 120-byte messages | blocking `read` | non-blocking `read` in a spin |
//!
//! With `fanout` N > 1 (iceoryx2 and bus only) the ping service gets N − 1 more subscribers first: sink
//! processes that receive every ping with the same wait and drop it. They sit before the pong in iceoryx2's
//! delivery and notification order, as the estimator and the recorder sit before the compensator on `raw`, so
//! the forward leg shows what a fan-out costs the last receiver.
//!
//! Placement ([`Placement`]): a blocking hop costs very different amounts depending on whether the receiver
//! wakes on the sender's CPU (a local context switch) or on another, idle one (an inter-processor wake-up,
//! and on a VM the wake-up of a halted vCPU). Left to the scheduler, a back-to-back ping-pong lands in either
//! mode from one run to the next, so the limits are measured pinned: ping and pong on two different CPUs
//! (as most pipeline hops run, and as latency benchmarks usually pin), and on one CPU as the best case.
//!
//! The ping process spawns the pong (echo) process, shakes hands, sends `warmup` unmeasured rounds and then
//! `samples` measured ones, one in flight at a time (closed loop), back to back or paced at `rate_hz`. Every
//! message is stamped with `CLOCK_MONOTONIC` just before it is sent, and the receiver takes its stamp just after
//! the message is in hand, as the pipeline's hops do. Four histograms (ns):
//!
//! - `one_way`: RTT / 2 — the conventional one-way latency of a ping-pong, used as the per-hop limit;
//! - `forward` (ping → pong) and `back` (pong → ping): each leg measured directly from its stamps;
//! - `rtt`: the round trip.

use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::{CallbackProgression, NodeBuilder, ServiceName, WaitSet, WaitSetBuilder, ipc};
use protocol::payloads::RawSample;
use protocol::{Backpressure, Bus, BusConfig, Receiver, Sender, ServiceSpec, WaitOutcome, Waiter, monotonic_ns};
use runtime::LatencyHistogram;
use serde::{Deserialize, Serialize};

/// The transport of a ping-pong (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// Raw iceoryx2: publish-subscribe plus an event service per direction.
    Iceoryx2,
    /// iceoryx2 through the `protocol` crate, with the `raw` service's settings (a pipeline hop).
    Bus,
    /// A Unix domain stream socket.
    Uds,
}

impl Transport {
    /// All three, in report order.
    pub const ALL: [Transport; 3] = [Transport::Iceoryx2, Transport::Bus, Transport::Uds];

    /// The name used on the command line and in `latency.json`.
    pub fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Bus => "bus",
            Transport::Uds => "uds",
        }
    }
}

/// How a receiver waits for the next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Wait {
    /// Sleep in the kernel until woken (WaitSet / blocking read).
    Blocking,
    /// Spin on the input.
    BusyPoll,
}

impl Wait {
    /// Both, in report order.
    pub const ALL: [Wait; 2] = [Wait::Blocking, Wait::BusyPoll];

    /// The name used on the command line and in `latency.json`.
    pub fn name(self) -> &'static str {
        match self {
            Wait::Blocking => "blocking",
            Wait::BusyPoll => "busy-poll",
        }
    }
}

/// One ping-pong measurement.
#[derive(Debug, Clone)]
pub struct PingConfig {
    pub transport: Transport,
    pub wait: Wait,
    /// Measured round trips.
    pub samples: u64,
    /// Unmeasured round trips first (caches, page faults, connections).
    pub warmup: u64,
    /// Rounds started at this rate (each after the previous reply); `None`: back to back.
    pub rate_hz: Option<f64>,
    /// Subscribers of the ping service: the pong plus `fanout − 1` sinks (1 = a plain ping-pong).
    pub fanout: usize,
    /// Where ping and pong run (the sinks run anywhere).
    pub placement: Placement,
    /// The binary whose `pong` and `sink` subcommands echo and drop (`selforg-pingpong`).
    pub pong_exe: PathBuf,
}

/// Which CPUs the ping and the pong run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Placement {
    /// Wherever the scheduler puts them.
    Free,
    /// Ping on the first CPU, pong on the second.
    CrossCore(usize, usize),
    /// Both on this CPU.
    SameCore(usize),
}

impl Placement {
    /// `free`, `cpu0-cpu1`, `cpu0`.
    pub fn name(self) -> String {
        match self {
            Placement::Free => "free".to_string(),
            Placement::CrossCore(a, b) => format!("cpu{a}-cpu{b}"),
            Placement::SameCore(a) => format!("cpu{a}"),
        }
    }

    /// (ping's CPU, pong's CPU), `None` = any.
    fn cpus(self) -> (Option<usize>, Option<usize>) {
        match self {
            Placement::Free => (None, None),
            Placement::CrossCore(a, b) => (Some(a), Some(b)),
            Placement::SameCore(a) => (Some(a), Some(a)),
        }
    }
}

/// Restricts the calling thread to `cpu`, or lets it run on every CPU (`None`); returns the previous mask.
pub fn pin_to(cpu: Option<usize>) -> anyhow::Result<libc::cpu_set_t> {
    // SAFETY: cpu_set_t is plain data; sched_{get,set}affinity(0, ...) act on the calling thread.
    unsafe {
        let mut old: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, size_of::<libc::cpu_set_t>(), &mut old) != 0 {
            bail!("sched_getaffinity: {}", std::io::Error::last_os_error());
        }
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        match cpu {
            Some(c) => libc::CPU_SET(c, &mut set),
            None => {
                let n = std::thread::available_parallelism().map_or(1, |n| n.get());
                for c in 0..n.max(1) {
                    libc::CPU_SET(c, &mut set);
                }
            }
        }
        if libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), &set) != 0 {
            bail!("cannot run on CPU {cpu:?}: {}", std::io::Error::last_os_error());
        }
        Ok(old)
    }
}

fn restore_affinity(mask: &libc::cpu_set_t) {
    // SAFETY: as in pin_to.
    unsafe {
        libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), mask);
    }
}

/// The histograms of one ping-pong (ns; see the module docs).
pub struct PingResult {
    pub one_way: LatencyHistogram,
    pub forward: LatencyHistogram,
    pub back: LatencyHistogram,
    pub rtt: LatencyHistogram,
    /// Wall time of the measured rounds \[s\].
    pub wall_s: f64,
}

impl PingResult {
    /// (file stem, histogram) of each, as saved by [`PingResult::save`].
    pub fn named(&self) -> [(&'static str, &LatencyHistogram); 4] {
        [("one_way", &self.one_way), ("forward", &self.forward), ("back", &self.back), ("rtt", &self.rtt)]
    }

    /// Saves `DIR/STEM.hdr` for each histogram.
    pub fn save(&self, dir: &Path) -> anyhow::Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        for (stem, h) in self.named() {
            let path = dir.join(format!("{stem}.hdr"));
            h.save(&path).with_context(|| format!("cannot write {}", path.display()))?;
        }
        Ok(())
    }

    /// Loads what [`PingResult::save`] wrote.
    pub fn load(dir: &Path, wall_s: f64) -> anyhow::Result<PingResult> {
        let load = |stem: &str| -> anyhow::Result<LatencyHistogram> {
            let path = dir.join(format!("{stem}.hdr"));
            LatencyHistogram::load(&path)?.ok_or_else(|| anyhow!("{} is missing", path.display()))
        };
        Ok(PingResult {
            one_way: load("one_way")?,
            forward: load("forward")?,
            back: load("back")?,
            rtt: load("rtt")?,
            wall_s,
        })
    }
}

/// `seq` of the handshake messages (echoed, never measured).
const HELLO: u64 = u64::MAX - 1;
/// `seq` that ends the pong process.
const BYE: u64 = u64::MAX;
/// How long the ping waits for the pong to appear and answer its first hello.
const START_TIMEOUT: Duration = Duration::from_secs(10);
/// How long any one reply may take before the ping gives up.
const REPLY_TIMEOUT: Duration = Duration::from_secs(5);
/// Spins between two looks at the clock in busy-poll loops.
const SPINS_PER_CLOCK: u32 = 256;

/// One end of a ping-pong link.
trait Link {
    /// Sends `message` (stamps are the caller's).
    fn send(&mut self, message: &RawSample) -> anyhow::Result<()>;
    /// Waits up to `timeout` for the next message; returns it with the time it was in hand \[ns\].
    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Option<(RawSample, u64)>>;
    /// Subscribers connected to what this end sends.
    fn subscribers(&self) -> usize;
}

/// The ping side: spawns the pong, measures, stops it.
pub fn ping(config: &PingConfig) -> anyhow::Result<PingResult> {
    let previous = pin_to(config.placement.cpus().0)?;
    let result = ping_pinned(config);
    restore_affinity(&previous);
    result
}

fn ping_pinned(config: &PingConfig) -> anyhow::Result<PingResult> {
    let id = format!("bench-{}-{}", std::process::id(), monotonic_ns() % 1_000_000_007);
    let fanout = config.fanout.max(1);
    match config.transport {
        Transport::Iceoryx2 | Transport::Bus => {
            // Sinks first, so they precede the pong in delivery and notification order.
            let mut sinks = Vec::new();
            for _ in 1..fanout {
                sinks.push(spawn_role(config, "sink", &id)?);
            }
            let body = |link: &mut dyn Link| -> anyhow::Result<PingResult> {
                let deadline = Instant::now() + START_TIMEOUT;
                while link.subscribers() < fanout - 1 {
                    if Instant::now() >= deadline {
                        bail!(
                            "only {} of {} sinks subscribed within {START_TIMEOUT:?}",
                            link.subscribers(),
                            fanout - 1
                        );
                    }
                    std::thread::sleep(Duration::from_millis(2));
                }
                let mut child = spawn_role(config, "pong", &id)?;
                let result = measure(link, config, &mut child);
                finish_child(child, result.is_ok())?;
                result
            };
            let result = match config.transport {
                Transport::Iceoryx2 => with_iceoryx2(&id, Role::Ping, config.wait, body),
                _ => with_bus(&id, Role::Ping, config.wait, body),
            };
            // The sinks got the last message too.
            for sink in sinks {
                finish_child(sink, result.is_ok())?;
            }
            let _ = protocol::release_prefix(&id);
            result
        }
        Transport::Uds => {
            if fanout > 1 {
                bail!("--fanout is for iceoryx2 and bus only");
            }
            let path = std::env::temp_dir().join(format!("selforg-{id}.sock"));
            let _ = std::fs::remove_file(&path);
            let listener = UnixListener::bind(&path).with_context(|| format!("cannot bind {}", path.display()))?;
            let mut child =
                spawn_role(config, "pong", path.to_str().ok_or_else(|| anyhow!("socket path is not UTF-8"))?)?;
            let stream = accept_until(&listener, &mut child, START_TIMEOUT);
            let _ = std::fs::remove_file(&path);
            let result = stream.and_then(|s| {
                let mut link = UdsLink::new(s, config.wait)?;
                measure(&mut link, config, &mut child)
            });
            finish_child(child, result.is_ok())?;
            result
        }
    }
}

/// The pong side: echoes every message (stamping its reception in `sensor_instance` and its send in
/// `origin_ns`) until it receives the last one.
pub fn pong(transport: Transport, wait: Wait, id: &str) -> anyhow::Result<()> {
    match transport {
        Transport::Iceoryx2 => with_iceoryx2(id, Role::Pong, wait, echo),
        Transport::Bus => with_bus(id, Role::Pong, wait, echo),
        Transport::Uds => {
            let deadline = Instant::now() + START_TIMEOUT;
            let stream = loop {
                match UnixStream::connect(id) {
                    Ok(s) => break s,
                    Err(e) if Instant::now() >= deadline => return Err(e).context(format!("cannot connect to {id}")),
                    Err(_) => std::thread::sleep(Duration::from_millis(2)),
                }
            };
            echo(&mut UdsLink::new(stream, wait)?)
        }
    }
}

/// A sink: receives every ping (iceoryx2 and bus) and drops it, until the last one.
pub fn sink(transport: Transport, wait: Wait, id: &str) -> anyhow::Result<()> {
    let drop_all = |link: &mut dyn Link| loop {
        match link.recv(Duration::from_secs(30))? {
            Some((message, _)) if message.seq == BYE => return Ok(()),
            Some(_) => {}
            None => bail!("sink: no message for 30 s"),
        }
    };
    match transport {
        Transport::Iceoryx2 => with_iceoryx2(id, Role::Sink, wait, drop_all),
        Transport::Bus => with_bus(id, Role::Sink, wait, drop_all),
        Transport::Uds => bail!("a sink is for iceoryx2 and bus only"),
    }
}

fn echo(link: &mut dyn Link) -> anyhow::Result<()> {
    loop {
        let Some((mut message, received_ns)) = link.recv(Duration::from_secs(30))? else {
            bail!("pong: no message for 30 s");
        };
        if message.seq == BYE {
            return Ok(());
        }
        message.sensor_instance = received_ns;
        message.origin_ns = monotonic_ns();
        link.send(&message)?;
    }
}

fn measure(link: &mut dyn Link, config: &PingConfig, child: &mut Child) -> anyhow::Result<PingResult> {
    handshake(link, child)?;
    let mut result = PingResult {
        one_way: LatencyHistogram::new(),
        forward: LatencyHistogram::new(),
        back: LatencyHistogram::new(),
        rtt: LatencyHistogram::new(),
        wall_s: 0.0,
    };
    let period_ns = config.rate_hz.map(|r| (1e9 / r) as u64);
    let mut started = Instant::now();
    let mut next_ns = monotonic_ns();
    for round in 0..config.warmup + config.samples {
        if round == config.warmup {
            started = Instant::now();
            next_ns = monotonic_ns();
        }
        if let Some(period) = period_ns {
            let now = monotonic_ns();
            if next_ns > now {
                std::thread::sleep(Duration::from_nanos(next_ns - now));
            }
            next_ns += period;
        }
        let mut message = RawSample::zeroed();
        message.seq = round;
        let sent_ns = monotonic_ns();
        message.intended_ns = sent_ns;
        message.origin_ns = sent_ns;
        link.send(&message)?;
        let (reply, received_ns) = loop {
            match link.recv(REPLY_TIMEOUT)? {
                Some((reply, at)) if reply.seq == round => break (reply, at),
                Some(_) => continue, // a late answer to a handshake message
                None => bail!("no reply to round {round} within {REPLY_TIMEOUT:?}"),
            }
        };
        if round >= config.warmup {
            let rtt = received_ns.saturating_sub(sent_ns);
            result.rtt.record_since(0, rtt);
            result.one_way.record_since(0, rtt / 2);
            result.forward.record_since(sent_ns, reply.sensor_instance);
            result.back.record_since(reply.origin_ns, received_ns);
        }
    }
    result.wall_s = started.elapsed().as_secs_f64();
    let mut bye = RawSample::zeroed();
    bye.seq = BYE;
    link.send(&bye)?;
    Ok(result)
}

/// Sends hellos until one comes back (the pong's ports exist and are connected), then swallows the echoes of
/// the other hellos.
fn handshake(link: &mut dyn Link, child: &mut Child) -> anyhow::Result<()> {
    let deadline = Instant::now() + START_TIMEOUT;
    let mut hello = RawSample::zeroed();
    hello.seq = HELLO;
    loop {
        if let Some(status) = child.try_wait()? {
            bail!("the pong process exited before answering ({status})");
        }
        if Instant::now() >= deadline {
            bail!("the pong process did not answer within {START_TIMEOUT:?}");
        }
        link.send(&hello)?;
        if link.recv(Duration::from_millis(5))?.is_some() {
            break;
        }
    }
    while link.recv(Duration::from_millis(20))?.is_some() {}
    Ok(())
}

fn spawn_role(config: &PingConfig, role: &str, id: &str) -> anyhow::Result<Child> {
    let cpu = match (role, config.placement.cpus().1) {
        ("pong", Some(cpu)) => cpu.to_string(),
        _ => "any".to_string(),
    };
    Command::new(&config.pong_exe)
        .args([role, "--transport", config.transport.name(), "--wait", config.wait.name(), "--id", id])
        .args(["--cpu", &cpu])
        .spawn()
        .with_context(|| format!("cannot start {}", config.pong_exe.display()))
}

fn finish_child(mut child: Child, clean: bool) -> anyhow::Result<()> {
    let deadline = Instant::now() + Duration::from_secs(if clean { 5 } else { 0 });
    loop {
        if let Some(status) = child.try_wait()? {
            if clean && !status.success() {
                bail!("the pong process failed ({status})");
            }
            return Ok(());
        }
        if Instant::now() >= deadline {
            let _ = child.kill();
            let _ = child.wait();
            if clean {
                bail!("the pong process did not exit after the last message");
            }
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn accept_until(listener: &UnixListener, child: &mut Child, timeout: Duration) -> anyhow::Result<UnixStream> {
    listener.set_nonblocking(true)?;
    let deadline = Instant::now() + timeout;
    loop {
        match listener.accept() {
            Ok((stream, _)) => {
                stream.set_nonblocking(false)?;
                return Ok(stream);
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                if let Some(status) = child.try_wait()? {
                    bail!("the pong process exited before connecting ({status})");
                }
                if Instant::now() >= deadline {
                    bail!("the pong process did not connect within {timeout:?}");
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            Err(e) => return Err(e.into()),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Ping,
    Pong,
    /// Subscribes to the pings and drops them; its own service carries nothing.
    Sink,
}

/// Service names of the two directions: (this side publishes, this side subscribes).
fn directions(role: Role) -> (&'static str, &'static str) {
    match role {
        Role::Ping => ("bench/ping", "bench/pong"),
        Role::Pong => ("bench/pong", "bench/ping"),
        Role::Sink => ("bench/sink", "bench/ping"),
    }
}

/// Publishers a service admits (the sinks share `bench/sink`) and subscribers (the pong and the sinks).
const MAX_PORTS: usize = 8;

// ---------------------------------------------------------------------------------------------------------------
// Raw iceoryx2

struct Iceoryx2Link<'a> {
    out_service: &'a iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, RawSample, ()>,
    publisher: &'a Publisher<ipc::Service, RawSample, ()>,
    notifier: &'a Notifier<ipc::Service>,
    subscriber: &'a Subscriber<ipc::Service, RawSample, ()>,
    listener: &'a Listener<ipc::Service>,
    /// `None`: busy-poll.
    waitset: Option<&'a WaitSet<ipc::Service>>,
}

fn with_iceoryx2<R>(
    prefix: &str,
    role: Role,
    wait: Wait,
    body: impl FnOnce(&mut dyn Link) -> anyhow::Result<R>,
) -> anyhow::Result<R> {
    let config = protocol::iceoryx2_config(prefix)?;
    let node = NodeBuilder::new().config(&config).create::<ipc::Service>().map_err(|e| iox_err("node", e))?;
    let (out_name, in_name) = directions(role);
    let open_pubsub = |name: &str| {
        let service_name = ServiceName::new(name).map_err(|e| iox_err("service name", e))?;
        node.service_builder(&service_name)
            .publish_subscribe::<RawSample>()
            .history_size(0)
            .subscriber_max_buffer_size(16)
            .max_publishers(MAX_PORTS)
            .max_subscribers(MAX_PORTS)
            .open_or_create()
            .map_err(|e| iox_err(name, e))
    };
    let open_event = |name: &str| {
        let service_name = ServiceName::new(&format!("{name}/event")).map_err(|e| iox_err("service name", e))?;
        node.service_builder(&service_name)
            .event()
            .max_notifiers(MAX_PORTS)
            .max_listeners(MAX_PORTS)
            .open_or_create()
            .map_err(|e| iox_err(name, e))
    };
    let out_service = open_pubsub(out_name)?;
    let in_service = open_pubsub(in_name)?;
    let out_event = open_event(out_name)?;
    let in_event = open_event(in_name)?;
    let publisher = out_service.publisher_builder().create().map_err(|e| iox_err("publisher", e))?;
    let subscriber = in_service.subscriber_builder().create().map_err(|e| iox_err("subscriber", e))?;
    let notifier = out_event.notifier_builder().create().map_err(|e| iox_err("notifier", e))?;
    let listener = in_event.listener_builder().create().map_err(|e| iox_err("listener", e))?;
    let waitset = WaitSetBuilder::new().create::<ipc::Service>().map_err(|e| iox_err("waitset", e))?;
    let _guard = match wait {
        Wait::Blocking => Some(waitset.attach_notification(&listener).map_err(|e| iox_err("attach", e))?),
        Wait::BusyPoll => None,
    };
    let mut link = Iceoryx2Link {
        out_service: &out_service,
        publisher: &publisher,
        notifier: &notifier,
        subscriber: &subscriber,
        listener: &listener,
        waitset: (wait == Wait::Blocking).then_some(&waitset),
    };
    body(&mut link)
}

fn iox_err(what: &str, e: impl std::fmt::Debug) -> anyhow::Error {
    anyhow!("iceoryx2: {what}: {e:?}")
}

impl Link for Iceoryx2Link<'_> {
    fn send(&mut self, message: &RawSample) -> anyhow::Result<()> {
        let sample = self.publisher.loan_uninit().map_err(|e| anyhow!("iceoryx2: loan: {e:?}"))?;
        let delivered = sample.write_payload(*message).send().map_err(|e| anyhow!("iceoryx2: send: {e:?}"))?;
        if delivered == 0 {
            // Nobody connected yet (handshake): connect, the caller retries.
            self.publisher.update_connections().map_err(|e| anyhow!("iceoryx2: connections: {e:?}"))?;
        }
        if self.waitset.is_some() {
            self.notifier.notify().map_err(|e| anyhow!("iceoryx2: notify: {e:?}"))?;
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Option<(RawSample, u64)>> {
        let deadline = Instant::now() + timeout;
        let mut spins = 0u32;
        loop {
            if let Some(sample) = self.subscriber.receive().map_err(|e| anyhow!("iceoryx2: receive: {e:?}"))? {
                let now = monotonic_ns();
                return Ok(Some((*sample.payload(), now)));
            }
            match self.waitset {
                Some(waitset) => {
                    let left = deadline.saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        return Ok(None);
                    }
                    waitset
                        .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, left)
                        .map_err(|e| anyhow!("iceoryx2: wait: {e:?}"))?;
                    // Consume the notification, then receive (the drain-after-wake rule).
                    self.listener.try_wait(|_| {}).map_err(|e| anyhow!("iceoryx2: try_wait: {e:?}"))?;
                }
                None => {
                    spins = spins.wrapping_add(1);
                    if spins.is_multiple_of(SPINS_PER_CLOCK) && Instant::now() >= deadline {
                        return Ok(None);
                    }
                    std::hint::spin_loop();
                }
            }
        }
    }

    fn subscribers(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory as _;
        self.out_service.dynamic_config().number_of_subscribers()
    }
}

// ---------------------------------------------------------------------------------------------------------------
// iceoryx2 through the protocol crate

/// The `raw` service's settings under other names.
const fn bus_spec(name: &'static str, event_name: &'static str, attached_name: &'static str) -> ServiceSpec<RawSample> {
    let raw = protocol::services::RAW;
    ServiceSpec::new(name, event_name, "selforg-pingpong")
        .history_size(raw.history_size)
        .subscriber_buffer_size(raw.subscriber_buffer_size)
        .safe_overflow(raw.safe_overflow)
        .max_subscribers(raw.max_subscribers)
        .attach_handshake(attached_name)
}

const BUS_PING: ServiceSpec<RawSample> = bus_spec("bench/ping", "bench/ping/event", "bench/ping/attached");
const BUS_PONG: ServiceSpec<RawSample> = bus_spec("bench/pong", "bench/pong/event", "bench/pong/attached");
/// What the sinks "publish" (nothing): one service for all of them.
const BUS_SINK: ServiceSpec<RawSample> =
    bus_spec("bench/sink", "bench/sink/event", "bench/sink/attached").max_publishers(MAX_PORTS);

struct BusLink<'a> {
    sender: &'a Sender<RawSample>,
    receiver: &'a Receiver<RawSample>,
    waiter: Waiter<'a>,
}

fn with_bus<R>(
    prefix: &str,
    role: Role,
    wait: Wait,
    body: impl FnOnce(&mut dyn Link) -> anyhow::Result<R>,
) -> anyhow::Result<R> {
    let name = match role {
        Role::Ping => "ping",
        Role::Pong => "pong",
        Role::Sink => "sink",
    };
    let bus = Bus::open(BusConfig::new(prefix).with_busy_poll(wait == Wait::BusyPoll), name)?;
    let (out_spec, in_spec) = match role {
        Role::Ping => (BUS_PING, BUS_PONG),
        Role::Pong => (BUS_PONG, BUS_PING),
        Role::Sink => (BUS_SINK, BUS_PING),
    };
    // Discard, as a paced pipeline sends: one message is in flight, so nothing is ever dropped.
    let sender = bus.publisher(out_spec, Backpressure::Discard)?;
    let receiver = bus.subscriber(in_spec)?;
    let waiter = bus.waiter(&[&receiver])?;
    let mut link = BusLink { sender: &sender, receiver: &receiver, waiter };
    body(&mut link)
}

impl Link for BusLink<'_> {
    fn send(&mut self, message: &RawSample) -> anyhow::Result<()> {
        if self.sender.send(*message)? == 0 {
            self.sender.update_connections()?;
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Option<(RawSample, u64)>> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(message) = self.receiver.try_recv()? {
                return Ok(Some((message, monotonic_ns())));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            match self.waiter.wait_timeout(left)? {
                WaitOutcome::Stop => bail!("stop requested"),
                WaitOutcome::Timeout => return Ok(None),
                WaitOutcome::Ready | WaitOutcome::Tick => {}
            }
        }
    }

    fn subscribers(&self) -> usize {
        self.sender.subscriber_count()
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Unix domain socket

struct UdsLink {
    stream: UnixStream,
    busy: bool,
    /// The read timeout set on the socket (blocking mode), so it is set again only when it changes.
    read_timeout: Option<Duration>,
}

const MESSAGE_BYTES: usize = size_of::<RawSample>();

impl UdsLink {
    fn new(stream: UnixStream, wait: Wait) -> anyhow::Result<UdsLink> {
        let busy = wait == Wait::BusyPoll;
        stream.set_nonblocking(busy)?;
        Ok(UdsLink { stream, busy, read_timeout: None })
    }
}

fn as_bytes(message: &RawSample) -> [u8; MESSAGE_BYTES] {
    // SAFETY: RawSample is repr(C), Copy, made of integers and floats with explicit padding (no uninitialized
    // bytes), and exactly MESSAGE_BYTES long.
    unsafe { std::mem::transmute_copy(message) }
}

fn from_bytes(bytes: &[u8; MESSAGE_BYTES]) -> RawSample {
    // SAFETY: every bit pattern is a valid RawSample (integers and floats only).
    unsafe { std::mem::transmute_copy(bytes) }
}

impl Link for UdsLink {
    fn send(&mut self, message: &RawSample) -> anyhow::Result<()> {
        let bytes = as_bytes(message);
        let mut written = 0;
        while written < MESSAGE_BYTES {
            match self.stream.write(&bytes[written..]) {
                Ok(0) => bail!("uds: the peer closed the socket"),
                Ok(n) => written += n,
                Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {
                    std::hint::spin_loop()
                }
                Err(e) => return Err(e).context("uds: write"),
            }
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Option<(RawSample, u64)>> {
        let deadline = Instant::now() + timeout;
        let timeout = timeout.max(Duration::from_micros(1));
        if !self.busy && self.read_timeout != Some(timeout) {
            self.stream.set_read_timeout(Some(timeout))?;
            self.read_timeout = Some(timeout);
        }
        let mut bytes = [0u8; MESSAGE_BYTES];
        let mut read = 0;
        let mut spins = 0u32;
        while read < MESSAGE_BYTES {
            match self.stream.read(&mut bytes[read..]) {
                Ok(0) => bail!("uds: the peer closed the socket"),
                Ok(n) => read += n,
                Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::TimedOut => {
                    if !self.busy && read == 0 {
                        return Ok(None);
                    }
                    spins = spins.wrapping_add(1);
                    if read == 0 && spins.is_multiple_of(SPINS_PER_CLOCK) && Instant::now() >= deadline {
                        return Ok(None);
                    }
                    std::hint::spin_loop();
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e).context("uds: read"),
            }
        }
        Ok(Some((from_bytes(&bytes), monotonic_ns())))
    }

    fn subscribers(&self) -> usize {
        1
    }
}
