//! Studies in the SQLite store (the statements are shared with PostgreSQL, see
//! `store::studies::sql`).

use super::SqliteStore;
use super::rows::{is_foreign_key_violation, map_err, map_insert_err};
use crate::store::studies::{sql, status_move};
use crate::store::{StoreError, StudyRecord, StudyRunRecord, StudyStatus, format_ts};
use sqlx::Row;
use time::OffsetDateTime;

impl SqliteStore {
    pub(super) async fn insert_study_impl(&self, study: &StudyRecord) -> Result<(), StoreError> {
        let h = study.header.clone();
        let document = study.document.clone();
        let created_at = format_ts(h.created_at)?;
        let started_at = h.started_at.map(format_ts).transpose()?;
        let finished_at = h.finished_at.map(format_ts).transpose()?;
        // as for a world: a duplicate id fails the INSERT, which SQLite undoes, and the
        // counter's UPDATE never runs
        self.writer
            .write_single(move |c| {
                Box::pin(async move {
                    let rows = sqlx::query(
                        "INSERT INTO studies (id, seq, created_at, name, status, runs_total, \
                         runs_done, runs_failed, started_at, finished_at, error, document) \
                         SELECT $1, value + 1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11 \
                         FROM store_counters WHERE name = 'study_seq' RETURNING seq; \
                         UPDATE store_counters SET value = value + 1 WHERE name = 'study_seq'",
                    )
                    .bind(h.id.as_str())
                    .bind(created_at)
                    .bind(h.name)
                    .bind(h.status.as_str())
                    .bind(h.runs_total)
                    .bind(h.runs_done)
                    .bind(h.runs_failed)
                    .bind(started_at)
                    .bind(finished_at)
                    .bind(h.error)
                    .bind(document)
                    .fetch_all(&mut *c)
                    .await
                    .map_err(|e| map_insert_err(e, "study", &h.id))?;
                    match rows.first() {
                        Some(_) => Ok(()),
                        None => Err(StoreError::corrupt_value(
                            "the study_seq counter row is missing",
                        )),
                    }
                })
            })
            .await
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
        let (id, at, error) = (id.to_string(), format_ts(at)?, error.map(str::to_string));
        self.writer
            .write_single(move |c| {
                Box::pin(async move {
                    let q = sqlx::query(statement).bind(id);
                    let q = if to == StudyStatus::Running {
                        q.bind(at)
                    } else {
                        q.bind(to.as_str()).bind(at).bind(error)
                    };
                    let done = q.execute(&mut *c).await.map_err(map_err)?;
                    Ok(done.rows_affected() > 0)
                })
            })
            .await
    }

    pub(super) async fn add_study_runs_impl(
        &self,
        id: &str,
        runs: &[StudyRunRecord],
        results: Option<&str>,
    ) -> Result<u64, StoreError> {
        if runs.is_empty() && results.is_none() {
            return Ok(0);
        }
        let (id, runs, results) = (id.to_string(), runs.to_vec(), results.map(str::to_string));
        self.writer
            .write(move |c| {
                Box::pin(async move {
                    let (mut stored, mut failed) = (0i64, 0i64);
                    for chunk in runs.chunks(sql::RUNS_PER_INSERT) {
                        let mut q = sqlx::QueryBuilder::<sqlx::Sqlite>::new(sql::INSERT_RUNS);
                        q.push_values(chunk, |mut b, r| {
                            b.push_bind(id.as_str())
                                .push_bind(r.index)
                                .push_bind(r.failed)
                                .push_bind(r.row.as_str());
                        });
                        q.push(sql::INSERT_RUNS_TAIL);
                        let rows = q.build().fetch_all(&mut *c).await.map_err(|e| {
                            if is_foreign_key_violation(&e) {
                                StoreError::Missing {
                                    kind: "study",
                                    id: id.clone(),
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
                        .bind(id.as_str())
                        .bind(stored)
                        .bind(failed)
                        .bind(results)
                        .execute(&mut *c)
                        .await
                        .map_err(map_err)?;
                    Ok(stored as u64)
                })
            })
            .await
    }

    pub(super) async fn set_study_run_flight_impl(
        &self,
        id: &str,
        index: i64,
        flight_id: &str,
    ) -> Result<bool, StoreError> {
        let (id, flight_id) = (id.to_string(), flight_id.to_string());
        self.writer
            .write_single(move |c| {
                Box::pin(async move {
                    let done = sqlx::query(sql::SET_RUN_FLIGHT)
                        .bind(id)
                        .bind(index)
                        .bind(flight_id)
                        .execute(&mut *c)
                        .await
                        .map_err(map_err)?;
                    Ok(done.rows_affected() > 0)
                })
            })
            .await
    }

    pub(super) async fn delete_study_impl(&self, id: &str) -> Result<bool, StoreError> {
        let id = id.to_string();
        self.writer
            .write_single(move |c| {
                Box::pin(async move {
                    let done = sqlx::query("DELETE FROM studies WHERE id = $1")
                        .bind(id)
                        .execute(&mut *c)
                        .await
                        .map_err(map_err)?;
                    Ok(done.rows_affected() > 0)
                })
            })
            .await
    }
}

crate::store::studies::study_reads!(SqliteStore);
