//! Mapping between SQLite's rows and errors and the store's types.

use sqlx::Row;
use sqlx::sqlite::{Sqlite, SqliteRow};
use time::OffsetDateTime;

use crate::store::{FlightRecord, FlightStatus, StoreError, parse_ts};

/// The column list shared by every query that builds a [`FlightRecord`].
macro_rules! flight_cols {
    () => {
        "id, seq, status, created_at, started_at, finished_at, request, report, error, \
         attempts, telemetry_bytes"
    };
}
pub(super) use flight_cols;

/// Maps a migration failure; database conditions inside it keep their
/// transient classification.
pub(super) fn map_migrate_err(e: sqlx::migrate::MigrateError) -> StoreError {
    use sqlx::migrate::MigrateError;
    match e {
        MigrateError::Execute(inner) | MigrateError::ExecuteMigration(inner, _) => {
            match map_err(inner) {
                unavailable @ StoreError::Unavailable(_) => unavailable,
                other => StoreError::Migration(other.to_string()),
            }
        }
        other => StoreError::Migration(other.to_string()),
    }
}

/// Primary SQLite result code of a database error, if it carries one.
fn primary_code(e: &dyn sqlx::error::DatabaseError) -> Option<i32> {
    e.code()
        .and_then(|c| c.parse::<i32>().ok())
        .map(|c| c & 0xff)
}

/// Whether `e` is a violation of a unique or primary-key constraint.
fn is_unique_violation(e: &sqlx::Error) -> bool {
    match e {
        sqlx::Error::Database(db) => db.is_unique_violation(),
        _ => false,
    }
}

/// Maps a `sqlx` error to a [`StoreError`].
pub(super) fn map_err(e: sqlx::Error) -> StoreError {
    match e {
        sqlx::Error::Database(db) => {
            let msg = db.message().to_string();
            match primary_code(db.as_ref()) {
                Some(5) => StoreError::Unavailable(format!(
                    "database is locked and the busy timeout expired: {msg}"
                )),
                Some(6) => StoreError::Unavailable(format!("database table is locked: {msg}")),
                Some(7) => StoreError::Unavailable(format!("SQLite is out of memory: {msg}")),
                Some(8) => StoreError::Unavailable(format!("database is read-only: {msg}")),
                Some(10) => StoreError::Unavailable(format!("disk I/O error: {msg}")),
                Some(13) => StoreError::Unavailable(format!("database or disk is full: {msg}")),
                Some(14) => {
                    StoreError::Unavailable(format!("unable to open the database file: {msg}"))
                }
                Some(15) => StoreError::Unavailable(format!("database lock protocol error: {msg}")),
                Some(11) | Some(26) => {
                    StoreError::Corrupt(format!("database file is damaged: {msg}"))
                }
                Some(19) => StoreError::Other(format!("constraint violation: {msg}")),
                _ => StoreError::Other(format!("database error: {db}")),
            }
        }
        sqlx::Error::Io(io) => StoreError::Unavailable(format!("database I/O error: {io}")),
        sqlx::Error::PoolTimedOut => StoreError::Unavailable(
            "timed out waiting for a database connection (pool exhausted or database unreachable)"
                .to_string(),
        ),
        sqlx::Error::PoolClosed => {
            StoreError::Unavailable("the database connection pool is closed".to_string())
        }
        sqlx::Error::WorkerCrashed => {
            StoreError::Unavailable("the SQLite worker thread stopped".to_string())
        }
        sqlx::Error::ColumnDecode { index, source } => {
            StoreError::Corrupt(format!("column {index}: {source}"))
        }
        sqlx::Error::ColumnNotFound(column) => {
            StoreError::Corrupt(format!("missing column {column}"))
        }
        sqlx::Error::Decode(source) => StoreError::Corrupt(source.to_string()),
        other => StoreError::Other(other.to_string()),
    }
}

/// Maps an insert error, naming the duplicate id on a key violation.
pub(super) fn map_insert_err(e: sqlx::Error, what: &str, id: &str) -> StoreError {
    if is_unique_violation(&e) {
        StoreError::Other(format!("{what} {id:?} already exists"))
    } else {
        map_err(e)
    }
}

/// Reads one column, reporting failures as [`StoreError::Corrupt`].
pub(super) fn col<'r, T>(row: &'r SqliteRow, name: &str) -> Result<T, StoreError>
where
    T: sqlx::Decode<'r, Sqlite> + sqlx::Type<Sqlite>,
{
    row.try_get::<T, _>(name)
        .map_err(|e| StoreError::Corrupt(format!("column {name}: {e}")))
}

/// Reads a JSON text column.
fn json_col(row: &SqliteRow, name: &str) -> Result<serde_json::Value, StoreError> {
    let text: String = col(row, name)?;
    parse_json(&text, name)
}

/// Reads a nullable JSON text column.
fn opt_json_col(row: &SqliteRow, name: &str) -> Result<Option<serde_json::Value>, StoreError> {
    let text: Option<String> = col(row, name)?;
    text.map(|t| parse_json(&t, name)).transpose()
}

/// Parses stored JSON text.
fn parse_json(text: &str, name: &str) -> Result<serde_json::Value, StoreError> {
    serde_json::from_str(text).map_err(|e| StoreError::Corrupt(format!("column {name}: {e}")))
}

/// Reads a timestamp column.
pub(super) fn ts_col(row: &SqliteRow, name: &str) -> Result<OffsetDateTime, StoreError> {
    let text: String = col(row, name)?;
    parse_ts(&text, name)
}

/// Reads a nullable timestamp column.
fn opt_ts_col(row: &SqliteRow, name: &str) -> Result<Option<OffsetDateTime>, StoreError> {
    let text: Option<String> = col(row, name)?;
    text.map(|t| parse_ts(&t, name)).transpose()
}

/// Decodes a stored status.
pub(super) fn parse_status(text: &str) -> Result<FlightStatus, StoreError> {
    FlightStatus::parse(text)
        .ok_or_else(|| StoreError::Corrupt(format!("unknown flight status {text:?}")))
}

/// Serialises a JSON document for storage.
pub(super) fn to_json(value: &serde_json::Value) -> Result<String, StoreError> {
    serde_json::to_string(value).map_err(|e| StoreError::Other(format!("JSON encoding: {e}")))
}

/// Builds a [`FlightRecord`] from a row selected with `flight_cols!()`.
pub(super) fn flight_from_row(row: &SqliteRow) -> Result<FlightRecord, StoreError> {
    let status: String = col(row, "status")?;
    Ok(FlightRecord {
        id: col(row, "id")?,
        seq: col(row, "seq")?,
        status: parse_status(&status)?,
        created_at: ts_col(row, "created_at")?,
        started_at: opt_ts_col(row, "started_at")?,
        finished_at: opt_ts_col(row, "finished_at")?,
        request: json_col(row, "request")?,
        report: opt_json_col(row, "report")?,
        error: col(row, "error")?,
        attempts: col(row, "attempts")?,
        telemetry_bytes: col(row, "telemetry_bytes")?,
    })
}
