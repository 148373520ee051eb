//! The ports of each process, opened once with the deployment's QoS: one bundle per process,
//! so a binary asks for its ports in one call and the buffer sizes, the order of creation and
//! the order of release are decided here, once.
//!
//! Each bundle keeps its services and its node alive for as long as its ports (fields drop in
//! declaration order: ports first, then services, then the node), so a process cannot release
//! its node while a port of it is still open.

use crate::deployment::{self, DeploymentError, Event, PubSub, Role};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use protocol::{Command, Sample, SettingsChange, Telemetry, Truth};
use rt::WaitMode;

/// A subscriber of a deployment stream.
pub type Sub<T> = Subscriber<ipc::Service, T, ()>;
/// A publisher of a deployment stream.
pub type Pub<T> = Publisher<ipc::Service, T, ()>;

/// Commands the plant keeps queued: more than one cycle's worth of late answers, which are
/// drained and dropped by k.
pub const PLANT_COMMAND_BUFFER: usize = 16;
/// Samples the controller keeps queued: after a stall of up to 64 ms every sample still feeds
/// the window in order.
pub const CONTROLLER_SAMPLE_BUFFER: usize = 64;
/// What the monitor keeps queued per stream: a second; the monitor may lag, never the loop
/// (the streams' overflow is safe: a full monitor buffer drops its oldest, never blocks).
pub const MONITOR_BUFFER: usize = deployment::SUBSCRIBER_BUFFER;

fn port_err(dep: &str, what: &str, e: impl std::fmt::Display) -> DeploymentError {
    DeploymentError::iox(format!("{what} of deployment {dep:?}"), e)
}

/// The listener side of an event, with its descriptor for a bounded wait.
pub struct Wakeup {
    listener: Listener<ipc::Service>,
    fd: i32,
}

impl Wakeup {
    fn new(listener: Listener<ipc::Service>) -> Self {
        // SAFETY: the descriptor stays owned by the listener, which lives as long as `self`.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        Self { listener, fd }
    }

    /// Waits for the peer's next notification, or until `deadline_ns`, or (poll modes) for one
    /// look: every wait is bounded by the deadline, never by a peer. Allocates nothing.
    pub fn wait(&self, mode: WaitMode, deadline_ns: u64, poll_sleep_ns: u64) {
        match mode {
            WaitMode::Event => {
                if rt::wait_readable_until(self.fd, deadline_ns) == rt::Woke::Readable {
                    // Drain the notifications; the payload is in the subscriber.
                    let _ = self.listener.try_wait(|_| {});
                }
            }
            WaitMode::Poll => std::hint::spin_loop(),
            WaitMode::SleepPoll => {
                rt::sleep_until_ns((rt::now_ns() + poll_sleep_ns).min(deadline_ns))
            }
        }
    }

    /// Drops pending notifications without waiting.
    pub fn drain(&self) {
        let _ = self.listener.try_wait(|_| {});
    }
}

/// The plant's ports: samples and truth out, commands in, "sample ready" notified and
/// "command ready" listened to.
pub struct PlantPorts {
    pub samples: Pub<Sample>,
    pub truth: Pub<Truth>,
    pub commands: Sub<Command>,
    pub sample_ready: Notifier<ipc::Service>,
    pub command_ready: Wakeup,
    commands_svc: PubSub<Command>,
    _services: (PubSub<Sample>, PubSub<Truth>, Event, Event),
    _node: Node<ipc::Service>,
}

impl PlantPorts {
    /// Opens the plant's node and ports in deployment `dep`, then secures the deployment's
    /// files (owner-only).
    pub fn open(dep: &str) -> Result<Self, DeploymentError> {
        let node = deployment::node(dep, "plant")?;
        let samples = deployment::pubsub::<Sample>(&node, dep)?;
        let truth = deployment::pubsub::<Truth>(&node, dep)?;
        let commands = deployment::pubsub::<Command>(&node, dep)?;
        let sample_ready = deployment::event(&node, dep, Role::SampleReady)?;
        let command_ready = deployment::event(&node, dep, Role::CommandReady)?;
        let ports = Self {
            samples: samples
                .publisher_builder()
                .create()
                .map_err(|e| port_err(dep, "sample publisher", e))?,
            truth: truth
                .publisher_builder()
                .create()
                .map_err(|e| port_err(dep, "truth publisher", e))?,
            commands: commands
                .subscriber_builder()
                .buffer_size(PLANT_COMMAND_BUFFER)
                .create()
                .map_err(|e| port_err(dep, "command subscriber", e))?,
            sample_ready: sample_ready
                .notifier_builder()
                .create()
                .map_err(|e| port_err(dep, "sample notifier", e))?,
            command_ready: Wakeup::new(
                command_ready
                    .listener_builder()
                    .create()
                    .map_err(|e| port_err(dep, "command listener", e))?,
            ),
            commands_svc: commands,
            _services: (samples, truth, sample_ready, command_ready),
            _node: node,
        };
        deployment::secure(dep)?;
        Ok(ports)
    }

    /// How many controllers publish commands now.
    pub fn controllers(&self) -> usize {
        self.commands_svc.dynamic_config().number_of_publishers()
    }
}

/// The controller's ports: samples in, commands and telemetry out. The command publisher is
/// created last, by [`ControllerPorts::start_commanding`]: the plant starts its clock when it
/// sees one, so the controller's memory is locked and its scheduling applied by then.
pub struct ControllerPorts {
    pub samples: Sub<Sample>,
    pub telemetry: Pub<Telemetry>,
    pub commands: Option<Pub<Command>>,
    pub sample_ready: Wakeup,
    pub command_ready: Notifier<ipc::Service>,
    commands_svc: PubSub<Command>,
    dep: String,
    _services: (PubSub<Sample>, PubSub<Telemetry>, Event, Event),
    _node: Node<ipc::Service>,
}

impl ControllerPorts {
    /// Opens the controller's node and ports (all but the command publisher) in `dep`, then
    /// secures the deployment's files.
    pub fn open(dep: &str) -> Result<Self, DeploymentError> {
        let node = deployment::node(dep, "controller")?;
        let samples = deployment::pubsub::<Sample>(&node, dep)?;
        let commands = deployment::pubsub::<Command>(&node, dep)?;
        let telemetry = deployment::pubsub::<Telemetry>(&node, dep)?;
        let sample_ready = deployment::event(&node, dep, Role::SampleReady)?;
        let command_ready = deployment::event(&node, dep, Role::CommandReady)?;
        let ports = Self {
            samples: samples
                .subscriber_builder()
                .buffer_size(CONTROLLER_SAMPLE_BUFFER)
                .create()
                .map_err(|e| port_err(dep, "sample subscriber", e))?,
            telemetry: telemetry
                .publisher_builder()
                .create()
                .map_err(|e| port_err(dep, "telemetry publisher", e))?,
            commands: None,
            sample_ready: Wakeup::new(
                sample_ready
                    .listener_builder()
                    .create()
                    .map_err(|e| port_err(dep, "sample listener", e))?,
            ),
            command_ready: command_ready
                .notifier_builder()
                .create()
                .map_err(|e| port_err(dep, "command notifier", e))?,
            commands_svc: commands,
            dep: dep.to_string(),
            _services: (samples, telemetry, sample_ready, command_ready),
            _node: node,
        };
        deployment::secure(dep)?;
        Ok(ports)
    }

    /// Creates the command publisher (the plant may start its clock from now on).
    pub fn start_commanding(&mut self) -> Result<(), DeploymentError> {
        if self.commands.is_none() {
            self.commands = Some(
                self.commands_svc
                    .publisher_builder()
                    .create()
                    .map_err(|e| port_err(&self.dep, "command publisher", e))?,
            );
        }
        Ok(())
    }
}

/// The monitor's ports: a subscriber on each of the four streams, a second deep, and one on
/// the controller's settings changes.
pub struct MonitorPorts {
    pub samples: Sub<Sample>,
    pub commands: Sub<Command>,
    pub telemetry: Sub<Telemetry>,
    pub truth: Sub<Truth>,
    pub settings_changes: Sub<SettingsChange>,
    _services: MonitorServices,
    _node: Node<ipc::Service>,
}

/// The services a monitor's subscribers belong to, held open while it runs.
type MonitorServices = (
    PubSub<Sample>,
    PubSub<Command>,
    PubSub<Telemetry>,
    PubSub<Truth>,
    PubSub<SettingsChange>,
);

impl MonitorPorts {
    /// Opens a monitor node and its subscribers in `dep`, then secures the deployment's files.
    pub fn open(dep: &str) -> Result<Self, DeploymentError> {
        let node = deployment::node(dep, "monitor")?;
        let s = deployment::pubsub::<Sample>(&node, dep)?;
        let c = deployment::pubsub::<Command>(&node, dep)?;
        let t = deployment::pubsub::<Telemetry>(&node, dep)?;
        let g = deployment::pubsub::<Truth>(&node, dep)?;
        let x = deployment::pubsub::<SettingsChange>(&node, dep)?;
        fn sub_of<T: std::fmt::Debug + ZeroCopySend>(
            dep: &str,
            svc: &PubSub<T>,
            what: &str,
            buffer: usize,
        ) -> Result<Sub<T>, DeploymentError> {
            svc.subscriber_builder()
                .buffer_size(buffer)
                .create()
                .map_err(|e| port_err(dep, what, e))
        }
        let ports = Self {
            samples: sub_of(dep, &s, "sample subscriber", MONITOR_BUFFER)?,
            commands: sub_of(dep, &c, "command subscriber", MONITOR_BUFFER)?,
            telemetry: sub_of(dep, &t, "telemetry subscriber", MONITOR_BUFFER)?,
            truth: sub_of(dep, &g, "truth subscriber", MONITOR_BUFFER)?,
            settings_changes: sub_of(
                dep,
                &x,
                "settings change subscriber",
                protocol::streams::SETTINGS_CHANGES.buffer,
            )?,
            _services: (s, c, t, g, x),
            _node: node,
        };
        deployment::secure(dep)?;
        Ok(ports)
    }
}
