//! The layer's errors, one enum per kind of operation (as iceoryx2 has one per call), each
//! naming what it was for (the run, the node, the service) and carrying iceoryx2's own error
//! as its source. A caller tells them apart by matching, never by text.

use crate::private::PrivateError;
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::reader::{EntryHandleError, ReaderCreateError};
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::writer::{EntryHandleMutError, WriterCreateError};
use iceoryx2::port::SendError;
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::blackboard::{BlackboardCreateError, BlackboardOpenError};
use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::service_name::ServiceNameError;
use shared::AgentId;
use std::path::PathBuf;

/// Why a step of the shared-memory layer failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The run's iceoryx2 configuration.
    #[error("the iceoryx2 configuration of run `{run}`")]
    Config {
        /// The run.
        run: String,
        /// Which part.
        #[source]
        cause: ConfigError,
    },
    /// A process's node.
    #[error("iceoryx2 node `{name}`")]
    Node {
        /// The node's name.
        name: String,
        /// Which step.
        #[source]
        cause: NodeError,
    },
    /// A service of the run (a board, a topic, an event) or one of its ports.
    #[error("iceoryx2 service `{service}`")]
    Service {
        /// The service's name (`agent3/input/0`, `host/wake`, …).
        service: String,
        /// Which step.
        #[source]
        cause: ServiceError,
    },
    /// The run's doorbells.
    #[error("the doorbells")]
    Doorbells(#[from] DoorbellError),
    /// No host made the run's services in time.
    #[error("run `{run}`, agent {agent}")]
    NoHost {
        /// The run.
        run: String,
        /// The agent that waited.
        agent: AgentId,
        /// How long.
        #[source]
        cause: NoHost,
    },
}

impl LinkError {
    /// The error of service `service`'s step `cause`.
    pub fn service(service: impl Into<String>, cause: impl Into<ServiceError>) -> Self {
        Self::Service {
            service: service.into(),
            cause: cause.into(),
        }
    }

    /// A mapper of a step's error on service `service` into this.
    pub fn of<E: Into<ServiceError>>(service: &str) -> impl FnOnce(E) -> Self + '_ {
        move |e| Self::service(service, e)
    }

    /// Whether this is a board caught between being made and being ready: iceoryx2 0.10
    /// finishes a blackboard's static config before it creates the board's memory, and an
    /// opener in between is told the service is corrupted. Worth another look, for a while.
    pub fn settling(&self) -> bool {
        matches!(
            self,
            Self::Service {
                cause: ServiceError::BoardOpen(BlackboardOpenError::ServiceInCorruptedState),
                ..
            }
        )
    }
}

/// A part of a run's iceoryx2 configuration that could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The run's file prefix.
    #[error("its file prefix")]
    Prefix(#[source] SemanticStringError),
    /// The user's private folder, where iceoryx2's root goes.
    #[error("the private run folder")]
    Private(#[source] PrivateError),
    /// iceoryx2's root path in it.
    #[error("iceoryx2's root path `{path}`")]
    Root {
        /// The path.
        path: String,
        /// What iceoryx2 said.
        #[source]
        cause: SemanticStringError,
    },
}

/// A step of making a process's node.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// Not a node name.
    #[error("its name")]
    Name(#[source] SemanticStringError),
    /// The node could not be created.
    #[error("creating it")]
    Create(#[source] iceoryx2::node::NodeCreationFailure),
}

/// A step on a service of the run, and iceoryx2's error for it.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// Not a service name.
    #[error("its name")]
    Name(#[from] ServiceNameError),
    /// Creating a blackboard.
    #[error("creating the board")]
    BoardCreate(#[from] BlackboardCreateError),
    /// Opening a blackboard.
    #[error("opening the board")]
    BoardOpen(#[from] BlackboardOpenError),
    /// A board's reader.
    #[error("its reader")]
    Reader(#[from] ReaderCreateError),
    /// A board's writer.
    #[error("its writer")]
    Writer(#[from] WriterCreateError),
    /// A reader's handle of an entry.
    #[error("reading its entry")]
    Entry(#[from] EntryHandleError),
    /// A writer's handle of an entry.
    #[error("writing its entry")]
    EntryMut(#[from] EntryHandleMutError),
    /// The port is another process's.
    #[error(transparent)]
    Held(#[from] PortHeld),
    /// Creating a topic.
    #[error("creating the topic")]
    TopicCreate(#[from] PublishSubscribeCreateError),
    /// Opening a topic.
    #[error("opening the topic")]
    TopicOpen(#[from] PublishSubscribeOpenError),
    /// Opening or creating a topic.
    #[error("opening or creating the topic")]
    TopicOpenOrCreate(#[from] PublishSubscribeOpenOrCreateError),
    /// A topic's publisher.
    #[error("its publisher")]
    Publisher(#[from] PublisherCreateError),
    /// A topic's subscriber.
    #[error("its subscriber")]
    Subscriber(#[from] SubscriberCreateError),
    /// Publishing a sample.
    #[error("publishing")]
    Send(#[from] SendError),
    /// Opening an event.
    #[error("opening the event")]
    EventOpen(#[from] EventOpenError),
    /// Opening or creating an event.
    #[error("opening or creating the event")]
    EventOpenOrCreate(#[from] EventOpenOrCreateError),
    /// An event's notifier.
    #[error("its notifier")]
    Notifier(#[from] NotifierCreateError),
    /// An event's listener.
    #[error("its listener")]
    Listener(#[from] ListenerCreateError),
    /// Notifying.
    #[error("waking its listener")]
    Notify(#[from] NotifierNotifyError),
    /// Waiting on a listener.
    #[error("waiting")]
    Wait(#[from] ListenerWaitError),
}

/// A port another process holds (a board admits one reader and one writer).
#[derive(Debug, thiserror::Error)]
#[error("another process holds it: this agent's process already runs")]
pub struct PortHeld;

/// No host made the run's services in time.
#[derive(Debug, thiserror::Error)]
#[error("no host of this run created the agent's services within {waited:?} (is the host running, under this run name? on another host: is `sim-link` running on both?)")]
pub struct NoHost {
    /// How long the agent waited.
    pub waited: std::time::Duration,
}

/// A doorbell file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum DoorbellError {
    /// The OS refused.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        cause: std::io::Error,
    },
    /// Not sealed against a change of size: not the memory the host of this run made (a
    /// same-user process could shrink it under the mapping and kill every process of the run
    /// with SIGBUS).
    #[error("{}: not this run's doorbells (not sealed against shrinking and growing)", path.display())]
    Unsealed {
        /// The file.
        path: PathBuf,
    },
    /// Not the file the host of this run made: another owner, or another size.
    #[error("{}: not this run's doorbells (owner uid {owner}, {size} bytes; expected ours, {expected} bytes)", path.display())]
    Foreign {
        /// The file.
        path: PathBuf,
        /// Its owner.
        owner: u32,
        /// Its size.
        size: u64,
        /// The size the run's agent count gives.
        expected: u64,
    },
}
