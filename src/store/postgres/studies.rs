//! Studies in the PostgreSQL store (the statements are shared with SQLite, see
//! `store::studies::sql`).

use super::PostgresStore;
use super::rows::{is_foreign_key_violation, map_err, map_insert_err};
use crate::store::studies::{sql, status_move};
use crate::store::{StoreError, StudyRecord, StudyRunRecord, StudyStatus, format_ts};
use sqlx::Row;
use time::OffsetDateTime;

impl PostgresStore {
    pub(super) async fn insert_study_impl(&self, study: &StudyRecord) -> Result<(), StoreError> {
        let h = &study.header;
        // as for a world: the counter row moves on in the statement that inserts
        sqlx::query_scalar::<_, i64>(
            "WITH next AS (UPDATE store_counters SET value = value + 1 \
                           WHERE name = 'study_seq' RETURNING value) \
             INSERT INTO studies (id, seq, created_at, name, status, runs_total, runs_done, \
             runs_failed, started_at, finished_at, error, document) \
             SELECT $1, value, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11 FROM next RETURNING seq",
        )
        .bind(h.id.as_str())
        .bind(format_ts(h.created_at)?)
        .bind(h.name.as_deref())
        .bind(h.status.as_str())
        .bind(h.runs_total)
        .bind(h.runs_done)
        .bind(h.runs_failed)
        .bind(h.started_at.map(format_ts).transpose()?)
        .bind(h.finished_at.map(format_ts).transpose()?)
        .bind(h.error.as_deref())
        .bind(study.document.as_str())
        .fetch_optional(&self.pool)
        .await
        .map_err(|e| map_insert_err(e, "study", &h.id))?
        .ok_or_else(|| StoreError::corrupt_value("the study_seq counter row is missing"))?;
        Ok(())
    }

    pub(super) async fn set_study_status_impl(
        &self,
        id: &str,
        to: StudyStatus,
        at: OffsetDateTime,
        error: Option<&str>,
    ) -> Result<bool, StoreError> {
        let Some(statement) = status_move(to) else {
            return Ok(false);
        };
        let q = sqlx::query(statement).bind(id);
        let q = if to == StudyStatus::Running {
            q.bind(format_ts(at)?)
        } else {
            q.bind(to.as_str()).bind(format_ts(at)?).bind(error)
        };
        let done = q.execute(&self.pool).await.map_err(map_err)?;
        Ok(done.rows_affected() > 0)
    }

    /// One transaction: the runs and the counters land together.
    pub(super) async fn add_study_runs_impl(
        &self,
        id: &str,
        runs: &[StudyRunRecord],
        results: Option<&str>,
    ) -> Result<u64, StoreError> {
        if runs.is_empty() && results.is_none() {
            return Ok(0);
        }
        let mut tx = self.pool.begin().await.map_err(map_err)?;
        let (mut stored, mut failed) = (0i64, 0i64);
        for chunk in runs.chunks(sql::RUNS_PER_INSERT) {
            let mut q = sqlx::QueryBuilder::<sqlx::Postgres>::new(sql::INSERT_RUNS);
            q.push_values(chunk, |mut b, r| {
                b.push_bind(id)
                    .push_bind(r.index)
                    .push_bind(r.failed)
                    .push_bind(r.row.as_str());
            });
            q.push(sql::INSERT_RUNS_TAIL);
            let rows = q.build().fetch_all(&mut *tx).await.map_err(|e| {
                if is_foreign_key_violation(&e) {
                    StoreError::Missing {
                        kind: "study",
                        id: id.to_string(),
                    }
                } else {
                    map_err(e)
                }
            })?;
            stored += rows.len() as i64;
            for r in &rows {
                let f: bool = r
                    .try_get("failed")
                    .map_err(|e| StoreError::corrupt("column failed", e))?;
                failed += i64::from(f);
            }
        }
        sqlx::query(sql::COUNT_RUNS)
            .bind(id)
            .bind(stored)
            .bind(failed)
            .bind(results)
            .execute(&mut *tx)
            .await
            .map_err(map_err)?;
        tx.commit().await.map_err(map_err)?;
        Ok(stored as u64)
    }

    pub(super) async fn set_study_run_flight_impl(
        &self,
        id: &str,
        index: i64,
        flight_id: &str,
    ) -> Result<bool, StoreError> {
        let done = sqlx::query(sql::SET_RUN_FLIGHT)
            .bind(id)
            .bind(index)
            .bind(flight_id)
            .execute(&self.pool)
            .await
            .map_err(map_err)?;
        Ok(done.rows_affected() > 0)
    }

    pub(super) async fn delete_study_impl(&self, id: &str) -> Result<bool, StoreError> {
        let done = sqlx::query("DELETE FROM studies WHERE id = $1")
            .bind(id)
            .execute(&self.pool)
            .await
            .map_err(map_err)?;
        Ok(done.rows_affected() > 0)
    }
}

crate::store::studies::study_reads!(PostgresStore);
