//! Stored worlds: obstacle maps that flights may refer to by id.

use time::OffsetDateTime;

/// A stored world. The document and its summary are kept as the JSON text they were
/// written as, like a plan: the store neither parses nor rewrites them.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldRecord {
    /// Unique id chosen by the caller.
    pub id: String,
    /// When the world was stored.
    pub created_at: OffsetDateTime,
    /// An optional name given by the user.
    pub name: Option<String>,
    /// The world document: JSON text, opaque to the store.
    pub document: String,
    /// What a listing shows of the world (block count, bounds, ...): JSON text, opaque
    /// to the store.
    pub summary: String,
}

/// What [`RunStore::list_worlds`](super::RunStore::list_worlds) returns of a world:
/// everything but its document, which can hold thousands of blocks and is fetched
/// one world at a time with [`RunStore::get_world`](super::RunStore::get_world).
#[derive(Clone, Debug, PartialEq)]
pub struct WorldHeader {
    /// The world's id.
    pub id: String,
    /// When the world was stored.
    pub created_at: OffsetDateTime,
    /// Its name, if it has one.
    pub name: Option<String>,
    /// Its summary: JSON text, opaque to the store.
    pub summary: String,
}

impl From<&WorldRecord> for WorldHeader {
    fn from(w: &WorldRecord) -> Self {
        WorldHeader {
            id: w.id.clone(),
            created_at: w.created_at,
            name: w.name.clone(),
            summary: w.summary.clone(),
        }
    }
}

/// One page of [`RunStore::list_worlds`](super::RunStore::list_worlds).
#[derive(Clone, Debug, PartialEq)]
pub struct WorldPage {
    /// Worlds, newest first.
    pub items: Vec<WorldHeader>,
    /// Opaque cursor for the next (older) page; `None` on the last page.
    pub next_cursor: Option<String>,
}

/// Result of [`RunStore::delete_world`](super::RunStore::delete_world).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DeleteWorldOutcome {
    /// The world was deleted. Finished flights that flew in it keep its id.
    Deleted,
    /// No world has this id.
    NotFound,
    /// A queued or running flight refers to the world, which was left alone.
    InUse,
}
