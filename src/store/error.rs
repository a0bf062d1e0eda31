//! Errors of the run store.
//!
//! Each variant says what went wrong in terms a caller can act on (retry later, fix the
//! request, fix the configuration, or report a bug) and keeps the driver's or codec's
//! error as its source. Sources are shared (`Arc`) so that one database failure can
//! answer every write of a group commit.

use std::sync::Arc;

use time::OffsetDateTime;

/// A cause of corrupt data: the error of the decoder that refused a stored value.
pub type CorruptCause = Arc<dyn std::error::Error + Send + Sync + 'static>;

/// Errors of the run store.
#[derive(Clone, Debug, thiserror::Error)]
pub enum StoreError {
    /// The database cannot serve the request right now. Transient: the store recovers
    /// once the condition clears, so the request is worth retrying later.
    #[error("store unavailable: {reason}")]
    Unavailable {
        /// What keeps the database from answering.
        reason: UnavailableReason,
        /// The driver's error, if the condition came from the driver.
        #[source]
        source: Option<Arc<sqlx::Error>>,
    },
    /// A pagination cursor that this store did not produce.
    #[error("invalid pagination cursor")]
    InvalidCursor,
    /// A record with this id is already stored.
    #[error("{kind} {id:?} already exists")]
    Duplicate {
        /// What kind of record (`"plan"`, `"flight"`).
        kind: &'static str,
        /// The id that is taken.
        id: String,
    },
    /// A record that a write refers to does not exist (a flight's world).
    #[error("{kind} {id:?} does not exist")]
    Missing {
        /// What kind of record (`"world"`).
        kind: &'static str,
        /// The id that names nothing.
        id: String,
    },
    /// A stored value (or the database file) cannot be decoded.
    #[error("corrupt store data: {what}")]
    Corrupt {
        /// Which value: a column, a counter, the database file.
        what: String,
        /// The decoder's error, if one refused the value.
        #[source]
        source: Option<CorruptCause>,
    },
    /// The database URL cannot be understood.
    #[error("invalid database url: {problem}")]
    InvalidUrl {
        /// What is wrong with it.
        problem: UrlProblem,
        /// The driver's error, if the driver refused its options.
        #[source]
        source: Option<Arc<sqlx::Error>>,
    },
    /// Applying the embedded schema migrations failed.
    #[error("database migration failed")]
    Migration(#[source] Arc<sqlx::migrate::MigrateError>),
    /// A timestamp outside the range the store can write (RFC 3339 years 0 to 9999).
    #[error("timestamp {at} cannot be stored")]
    Timestamp {
        /// The timestamp.
        at: OffsetDateTime,
        /// The formatter's error.
        #[source]
        source: Arc<time::error::Format>,
    },
    /// A JSON document could not be encoded for storage.
    #[error("a JSON document cannot be encoded for storage")]
    Encode(#[source] Arc<serde_json::Error>),
    /// A value is larger than the store can represent.
    #[error("{what} is too large to store ({len} bytes)")]
    TooLarge {
        /// What was too large.
        what: &'static str,
        /// Its size.
        len: usize,
    },
    /// The store's writer thread could not be started.
    #[error("the store's writer cannot start")]
    Writer(#[source] Arc<std::io::Error>),
    /// The task running a store call panicked or was cancelled before it answered;
    /// whether the call took effect is unknown.
    #[error("a store call was interrupted")]
    Interrupted(#[source] Arc<tokio::task::JoinError>),
    /// Any other failure reported by the database (a constraint violation other than a
    /// duplicate id, a syntax error, a protocol error).
    #[error("database error")]
    Database(#[source] Arc<sqlx::Error>),
}

/// Why the database cannot serve a request right now.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, thiserror::Error)]
pub enum UnavailableReason {
    /// The store was closed.
    #[error("the store is closed")]
    Closed,
    /// Another writer holds the lock past the busy timeout.
    #[error("the database is locked and the busy timeout expired")]
    Locked,
    /// A table is locked by another connection.
    #[error("a database table is locked")]
    TableLocked,
    /// The database ran out of memory.
    #[error("the database is out of memory")]
    OutOfMemory,
    /// The database (or its connection) accepts no writes.
    #[error("the database is read-only")]
    ReadOnly,
    /// Reading or writing the database's storage failed.
    #[error("disk I/O error")]
    Io,
    /// The database or its disk is full.
    #[error("the database or its disk is full")]
    Full,
    /// The database file cannot be opened.
    #[error("unable to open the database file")]
    CannotOpen,
    /// SQLite's file-locking protocol failed.
    #[error("database lock protocol error")]
    LockProtocol,
    /// The database server cannot be reached, or the connection to it broke.
    #[error("the database server cannot be reached")]
    Unreachable,
    /// The database server is starting, shutting down or refusing connections.
    #[error("the database server is not accepting requests")]
    ServerNotReady,
    /// The database server has no connections to spare.
    #[error("the database server has too many connections")]
    TooManyConnections,
    /// The statement was cancelled or timed out on the server, or lost a conflict with
    /// a concurrent transaction.
    #[error("the statement was cancelled or lost a conflict; retry")]
    Conflict,
    /// No pooled connection became free in time.
    #[error("timed out waiting for a database connection (pool exhausted or database unreachable)")]
    PoolTimedOut,
    /// The connection pool is closed.
    #[error("the database connection pool is closed")]
    PoolClosed,
    /// The driver's worker thread stopped.
    #[error("the database driver's worker thread stopped")]
    WorkerCrashed,
    /// Switched off on purpose (the in-memory store's fault switch).
    #[error("switched to unavailable")]
    SwitchedOff,
}

/// What is wrong with a database URL.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum UrlProblem {
    /// The URL is empty.
    #[error("empty database url")]
    Empty,
    /// The URL names no database file or database.
    #[error("the url names no database")]
    NoDatabase,
    /// The URL's scheme names no backend this build supports.
    #[error(
        "unsupported scheme {0:?} (expected sqlite:, postgres: or postgresql:, or a file path)"
    )]
    UnsupportedScheme(String),
    /// The driver refused the URL's options.
    #[error("the driver refused the url's options")]
    Options,
}

impl StoreError {
    /// Whether this is [`StoreError::Unavailable`], i.e. a transient condition
    /// worth answering with 503 and retrying later.
    pub fn is_unavailable(&self) -> bool {
        matches!(self, StoreError::Unavailable { .. })
    }

    /// The reason, if this is [`StoreError::Unavailable`].
    pub fn unavailable_reason(&self) -> Option<UnavailableReason> {
        match self {
            StoreError::Unavailable { reason, .. } => Some(*reason),
            _ => None,
        }
    }

    /// [`StoreError::Unavailable`] for a condition the store found itself.
    pub(crate) fn unavailable(reason: UnavailableReason) -> Self {
        StoreError::Unavailable {
            reason,
            source: None,
        }
    }

    /// [`StoreError::Unavailable`] caused by a driver error.
    pub(crate) fn unavailable_from(reason: UnavailableReason, source: sqlx::Error) -> Self {
        StoreError::Unavailable {
            reason,
            source: Some(Arc::new(source)),
        }
    }

    /// [`StoreError::Corrupt`] with the decoder's error.
    pub(crate) fn corrupt(
        what: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        StoreError::Corrupt {
            what: what.into(),
            source: Some(Arc::new(source)),
        }
    }

    /// [`StoreError::Corrupt`] with no decoder error (a value out of its domain).
    pub(crate) fn corrupt_value(what: impl Into<String>) -> Self {
        StoreError::Corrupt {
            what: what.into(),
            source: None,
        }
    }

    /// [`StoreError::InvalidUrl`] for a URL the store refuses itself.
    pub(crate) fn invalid_url(problem: UrlProblem) -> Self {
        StoreError::InvalidUrl {
            problem,
            source: None,
        }
    }

    /// The error and its chain of sources on one line (`error: cause: cause`), for logs.
    pub fn report(&self) -> Report<'_> {
        Report(self)
    }

    /// [`StoreError::Interrupted`] from the task's join error.
    pub fn interrupted(e: tokio::task::JoinError) -> Self {
        StoreError::Interrupted(Arc::new(e))
    }
}

/// Displays a [`StoreError`] with its sources; see [`StoreError::report`].
#[derive(Debug)]
pub struct Report<'a>(&'a StoreError);

impl std::fmt::Display for Report<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)?;
        let mut cause = std::error::Error::source(self.0);
        while let Some(e) = cause {
            write!(f, ": {e}")?;
            cause = e.source();
        }
        Ok(())
    }
}
