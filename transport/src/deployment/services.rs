//! Service factories with the deployment's one QoS, retried while another process creates them.

use super::*;
#[allow(unused_imports)]
use iceoryx2::config::Config;
#[allow(unused_imports)]
use iceoryx2::node::NodeView;
#[allow(unused_imports)]
use iceoryx2::prelude::*;
use protocol::streams::{OnStream, Stream};
#[allow(unused_imports)]
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
#[allow(unused_imports)]
use std::path::PathBuf;

/// A publish-subscribe service of a deployment.
pub type PubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
/// An event service of a deployment.
pub type Event = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// Opens (or creates) the publish-subscribe service of message type `T`'s stream (its
/// [`OnStream`] declaration) with the one QoS every process uses: the declared subscriber
/// buffer, and safe overflow, so a subscriber that lags (the monitor) loses its oldest samples,
/// not the newest. (What keeps a slow or dead subscriber from blocking the loop is iceoryx2
/// 0.10 itself: without safe overflow a full subscriber makes `send` return `UnableToDeliver`
/// for it, the others still get the sample; a run with safe overflow off passed the
/// monitor-SIGKILL test with a longest miss run of 2.)
pub fn pubsub<T: std::fmt::Debug + ZeroCopySend + OnStream>(
    node: &Node<ipc::Service>,
    dep: &str,
) -> Result<PubSub<T>, DeploymentError> {
    pubsub_on::<T>(node, dep, &T::STREAM)
}

/// [`pubsub`] on a stream named by its declaration, for a message type that travels on more
/// than one (the benches' ping and pong).
pub fn pubsub_on<T: std::fmt::Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    dep: &str,
    stream: &Stream,
) -> Result<PubSub<T>, DeploymentError> {
    let name = stream_service_name(dep, stream)?;
    retry_in_creation(|| {
        node.service_builder(&name)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(stream.buffer)
            .enable_safe_overflow(true)
            .max_subscribers(MAX_SUBSCRIBERS)
            .open_or_create()
    })
    .map_err(|e| DeploymentError::iox(format!("{} service of deployment {dep:?}", stream.name), e))
}

/// Runs `f` (an `open_or_create`) again while iceoryx2 says another process is still creating
/// the service (`HangsInCreation`: its static file is in the locked state past iceoryx2's open
/// timeout), up to 2 s, so a peer that is slow to start (a loaded machine) is waited for instead
/// of failing the run. Any other error is returned at once.
fn retry_in_creation<S, E: InCreation>(mut f: impl FnMut() -> Result<S, E>) -> Result<S, E> {
    let mut tries = 0;
    loop {
        match f() {
            Err(e) if e.in_creation() && tries < 40 => {
                tries += 1;
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            r => return r,
        }
    }
}

/// An `open_or_create` error that means "another process is still creating it", by iceoryx2's
/// own typed variants.
trait InCreation {
    fn in_creation(&self) -> bool;
}

impl InCreation
    for iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError
{
    fn in_creation(&self) -> bool {
        use iceoryx2::service::builder::publish_subscribe::{
            PublishSubscribeCreateError as C, PublishSubscribeOpenError as O,
            PublishSubscribeOpenOrCreateError as E,
        };
        matches!(
            self,
            E::PublishSubscribeOpenError(O::HangsInCreation)
                | E::PublishSubscribeCreateError(C::HangsInCreation)
        )
    }
}

impl InCreation for iceoryx2::service::builder::event::EventOpenOrCreateError {
    fn in_creation(&self) -> bool {
        use iceoryx2::service::builder::event::{
            EventCreateError as C, EventOpenError as O, EventOpenOrCreateError as E,
        };
        matches!(
            self,
            E::EventOpenError(O::HangsInCreation)
                | E::EventCreateError(C::IsBeingCreatedByAnotherInstance)
        )
    }
}

/// Opens (or creates) the event service of `role`.
pub fn event(node: &Node<ipc::Service>, dep: &str, role: Role) -> Result<Event, DeploymentError> {
    let name = service_name(dep, role)?;
    retry_in_creation(|| node.service_builder(&name).event().open_or_create()).map_err(|e| {
        DeploymentError::iox(format!("{} event of deployment {dep:?}", role.suffix()), e)
    })
}
