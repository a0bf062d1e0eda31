//! Worlds in the SQLite store.

use super::SqliteStore;
use super::rows::world_header_from_row;
use super::rows::{col, is_foreign_key_violation, map_err, map_insert_err, world_from_row};
use crate::store::{
    DeleteWorldOutcome, StoreError, WorldPage, WorldRecord, decode_cursor, fetch_for_page,
    format_ts, into_page,
};

impl SqliteStore {
    pub(super) async fn insert_world_impl(&self, world: &WorldRecord) -> Result<(), StoreError> {
        let (id, name) = (world.id.clone(), world.name.clone());
        let (document, summary) = (world.document.clone(), world.summary.clone());
        let created_at = format_ts(world.created_at)?;
        // As for a flight: the row takes the next `seq`, then the counter moves on; a
        // duplicate id fails the INSERT, which SQLite undoes, and the UPDATE never runs.
        self.writer
            .write_single(move |c| {
                Box::pin(async move {
                    let rows = sqlx::query(
                        "INSERT INTO worlds (id, seq, created_at, name, document, summary) \
                         SELECT $1, value + 1, $2, $3, $4, $5 FROM store_counters \
                         WHERE name = 'world_seq' RETURNING seq; \
                         UPDATE store_counters SET value = value + 1 WHERE name = 'world_seq'",
                    )
                    .bind(id.as_str())
                    .bind(created_at)
                    .bind(name)
                    .bind(document)
                    .bind(summary)
                    .fetch_all(&mut *c)
                    .await
                    .map_err(|e| map_insert_err(e, "world", &id))?;
                    match rows.first() {
                        Some(_) => Ok(()),
                        None => Err(StoreError::corrupt_value(
                            "the world_seq counter row is missing",
                        )),
                    }
                })
            })
            .await
    }

    pub(super) async fn get_world_impl(&self, id: &str) -> Result<Option<WorldRecord>, StoreError> {
        let row =
            sqlx::query("SELECT id, created_at, name, document, summary FROM worlds WHERE id = $1")
                .bind(id)
                .fetch_optional(&self.pool)
                .await
                .map_err(map_err)?;
        row.as_ref().map(world_from_row).transpose()
    }

    pub(super) async fn list_worlds_impl(
        &self,
        limit: u32,
        cursor: Option<&str>,
    ) -> Result<WorldPage, StoreError> {
        let before = match cursor {
            Some(c) => decode_cursor(c)?,
            None => i64::MAX,
        };
        let rows = sqlx::query(
            "SELECT seq, id, created_at, name, summary FROM worlds \
             WHERE seq < $1 ORDER BY seq DESC LIMIT $2",
        )
        .bind(before)
        .bind(fetch_for_page(limit))
        .fetch_all(&self.pool)
        .await
        .map_err(map_err)?;
        let rows = rows
            .iter()
            .map(|r| Ok((col::<i64>(r, "seq")?, world_header_from_row(r)?)))
            .collect::<Result<Vec<_>, StoreError>>()?;
        let (rows, next_cursor) = into_page(rows, limit, |(seq, _)| *seq);
        Ok(WorldPage {
            items: rows.into_iter().map(|(_, w)| w).collect(),
            next_cursor,
        })
    }

    /// One statement: the foreign key from the flights that are queued or running
    /// (`active_world_id`) refuses the delete while any refers to the world, and the
    /// writer orders it against every insert of a flight.
    pub(super) async fn delete_world_impl(
        &self,
        id: &str,
    ) -> Result<DeleteWorldOutcome, StoreError> {
        let id = id.to_string();
        self.writer
            .write_single(move |c| {
                Box::pin(async move {
                    match sqlx::query("DELETE FROM worlds WHERE id = $1")
                        .bind(id.as_str())
                        .execute(&mut *c)
                        .await
                    {
                        Ok(done) if done.rows_affected() > 0 => Ok(DeleteWorldOutcome::Deleted),
                        Ok(_) => Ok(DeleteWorldOutcome::NotFound),
                        Err(e) if is_foreign_key_violation(&e) => Ok(DeleteWorldOutcome::InUse),
                        Err(e) => Err(map_err(e)),
                    }
                })
            })
            .await
    }
}
