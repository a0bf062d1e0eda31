//! Worlds: validate and store a map, read and list them, delete one no queued or
//! running flight uses, and put a stored world inline in a plan document.

use super::error::{ServiceError, ServiceResult};
use super::{Service, new_id};
use crate::flight::{PlanDocument, SpecError, WorldDocument};
use crate::store::{DeleteWorldOutcome, WorldPage, WorldRecord};
use time::OffsetDateTime;

/// Longest world name (characters).
pub const MAX_WORLD_NAME_CHARS: usize = 100;

impl Service {
    /// Validate and store a world. The stored document is the one given without the
    /// keys quadflight ignores.
    pub async fn create_world(
        &self,
        doc: WorldDocument,
        name: Option<String>,
    ) -> ServiceResult<(WorldRecord, WorldDocument)> {
        if let Some(n) = &name {
            let count = n.chars().count();
            if count == 0 || count > MAX_WORLD_NAME_CHARS || n.chars().any(char::is_control) {
                return Err(SpecError::new(
                    "name",
                    format!(
                        "must be 1 to {MAX_WORLD_NAME_CHARS} characters, none a control character"
                    ),
                )
                .into());
            }
        }
        // ten thousand blocks validate in well under a millisecond
        doc.to_world("")?;
        let encoding = |e| ServiceError::internal("encoding the world failed", e);
        let record = WorldRecord {
            id: new_id(),
            created_at: OffsetDateTime::now_utc(),
            name,
            document: serde_json::to_string(&doc).map_err(encoding)?,
            summary: serde_json::to_string(&doc.summary()).map_err(encoding)?,
        };
        self.store.insert_world(&record).await?;
        Ok((record, doc))
    }

    /// A stored world and its document.
    pub async fn world(&self, id: &str) -> ServiceResult<(WorldRecord, WorldDocument)> {
        let rec = self
            .store
            .get_world(id)
            .await?
            .ok_or_else(|| ServiceError::NotFound {
                what: "world",
                id: id.to_string(),
            })?;
        let doc = serde_json::from_str(&rec.document)
            .map_err(|e| ServiceError::internal("stored world unreadable", e))?;
        Ok((rec, doc))
    }

    /// A page of worlds, newest first.
    pub async fn list_worlds(&self, limit: u32, cursor: Option<&str>) -> ServiceResult<WorldPage> {
        Ok(self.store.list_worlds(limit, cursor).await?)
    }

    /// Delete a world no queued or running flight uses.
    pub async fn delete_world(&self, id: &str) -> ServiceResult<()> {
        match self.store.delete_world(id).await? {
            DeleteWorldOutcome::Deleted => Ok(()),
            DeleteWorldOutcome::NotFound => Err(ServiceError::NotFound {
                what: "world",
                id: id.to_string(),
            }),
            DeleteWorldOutcome::InUse => Err(ServiceError::Conflict(format!(
                "world {id} is used by a queued or running flight; cancel it or wait for it to finish"
            ))),
        }
    }

    /// The document of stored world `id`, named by `field` in the error when there is
    /// none.
    pub(super) async fn world_document(
        &self,
        id: &str,
        field: &str,
    ) -> ServiceResult<WorldDocument> {
        match self.world(id).await {
            Ok((_, doc)) => Ok(doc),
            Err(ServiceError::NotFound { .. }) => {
                Err(SpecError::not_found(field, format!("no world with id {id:?}")).into())
            }
            Err(e) => Err(e),
        }
    }

    /// A plan document with its `world_id` replaced by the stored world.
    pub async fn resolve_world(&self, mut doc: PlanDocument) -> ServiceResult<PlanDocument> {
        let Some(id) = doc.world_id.take() else {
            return Ok(doc);
        };
        if doc.world.is_some() {
            return Err(SpecError::combination(
                "world_id",
                "give either world or world_id, not both",
            )
            .into());
        }
        doc.world = Some(self.world_document(&id, "world_id").await?);
        Ok(doc)
    }
}
