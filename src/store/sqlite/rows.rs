//! Mapping between SQLite's rows and errors and the store's types.

use sqlx::Row;
use sqlx::sqlite::{Sqlite, SqliteRow};
use time::OffsetDateTime;

use std::sync::Arc;

use crate::store::filter::parse_tags;
use crate::store::{
    FlightRecord, IdemRecord, StoreError, UnavailableReason, WorldHeader, WorldRecord, parse_json,
    parse_status, parse_ts,
};

/// The column list shared by every query that builds a [`FlightRecord`].
macro_rules! flight_cols {
    () => {
        "id, seq, status, created_at, started_at, finished_at, request, report, error, \
         attempts, telemetry_bytes, world_id, name, tags, source"
    };
}
pub(super) use flight_cols;

/// Maps a migration failure; database conditions inside it keep their
/// transient classification.
pub(super) fn map_migrate_err(e: sqlx::migrate::MigrateError) -> StoreError {
    use sqlx::migrate::MigrateError;
    match e {
        MigrateError::Execute(inner) | MigrateError::ExecuteMigration(inner, _)
            if classify(&inner).is_some() =>
        {
            map_err(inner)
        }
        other => StoreError::Migration(Arc::new(other)),
    }
}

/// Primary SQLite result code of a database error, if it carries one.
fn primary_code(e: &dyn sqlx::error::DatabaseError) -> Option<i32> {
    e.code()
        .and_then(|c| c.parse::<i32>().ok())
        .map(|c| c & 0xff)
}

/// The transient condition behind `e`, if it is one.
fn classify(e: &sqlx::Error) -> Option<UnavailableReason> {
    use UnavailableReason as R;
    match e {
        sqlx::Error::Database(db) => match primary_code(db.as_ref())? {
            5 => Some(R::Locked),
            6 => Some(R::TableLocked),
            7 => Some(R::OutOfMemory),
            8 => Some(R::ReadOnly),
            10 => Some(R::Io),
            13 => Some(R::Full),
            14 => Some(R::CannotOpen),
            15 => Some(R::LockProtocol),
            _ => None,
        },
        sqlx::Error::Io(_) => Some(R::Io),
        sqlx::Error::PoolTimedOut => Some(R::PoolTimedOut),
        sqlx::Error::PoolClosed => Some(R::PoolClosed),
        sqlx::Error::WorkerCrashed => Some(R::WorkerCrashed),
        _ => None,
    }
}

/// Maps a `sqlx` error to a [`StoreError`].
pub(super) fn map_err(e: sqlx::Error) -> StoreError {
    if let Some(reason) = classify(&e) {
        return StoreError::unavailable_from(reason, e);
    }
    match &e {
        sqlx::Error::Database(db) if matches!(primary_code(db.as_ref()), Some(11 | 26)) => {
            StoreError::corrupt("the database file", e)
        }
        sqlx::Error::ColumnDecode { index, .. } => {
            StoreError::corrupt(format!("column {index}"), e)
        }
        sqlx::Error::ColumnNotFound(column) => {
            StoreError::corrupt(format!("missing column {column}"), e)
        }
        sqlx::Error::Decode(_) => StoreError::corrupt("a stored value", e),
        _ => StoreError::Database(Arc::new(e)),
    }
}

/// Maps the error of a flight's insert: a taken id is [`StoreError::Duplicate`], and a
/// foreign key that fails is the flight's world, which is [`StoreError::Missing`].
pub(super) fn map_flight_insert_err(
    e: sqlx::Error,
    id: &str,
    world_id: Option<&str>,
) -> StoreError {
    match (&e, world_id) {
        (sqlx::Error::Database(db), Some(world)) if db.is_foreign_key_violation() => {
            StoreError::Missing {
                kind: "world",
                id: world.to_string(),
            }
        }
        _ => map_insert_err(e, "flight", id),
    }
}

/// Whether `e` is a foreign key violation.
pub(super) fn is_foreign_key_violation(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(db) if db.is_foreign_key_violation())
}

/// Maps an insert error, naming the duplicate id on a key violation.
pub(super) fn map_insert_err(e: sqlx::Error, kind: &'static str, id: &str) -> StoreError {
    match &e {
        sqlx::Error::Database(db) if db.is_unique_violation() => StoreError::Duplicate {
            kind,
            id: id.to_string(),
        },
        _ => map_err(e),
    }
}

/// Reads one column, reporting failures as [`StoreError::Corrupt`].
pub(super) fn col<'r, T>(row: &'r SqliteRow, name: &str) -> Result<T, StoreError>
where
    T: sqlx::Decode<'r, Sqlite> + sqlx::Type<Sqlite>,
{
    row.try_get::<T, _>(name)
        .map_err(|e| StoreError::corrupt(format!("column {name}"), e))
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
        world_id: col(row, "world_id")?,
        name: col(row, "name")?,
        tags: parse_tags(&col::<String>(row, "tags")?)?,
        source: crate::store::FlightSource::parse(&col::<String>(row, "source")?)?,
        replica: None,
    })
}

/// Builds a [`WorldRecord`] from a row of `id, created_at, name, document, summary`.
pub(super) fn world_from_row(row: &SqliteRow) -> Result<WorldRecord, StoreError> {
    Ok(WorldRecord {
        id: col(row, "id")?,
        created_at: ts_col(row, "created_at")?,
        name: col(row, "name")?,
        document: col(row, "document")?,
        summary: col(row, "summary")?,
    })
}

/// Builds a [`WorldHeader`] from a row of `id, created_at, name, summary`.
pub(super) fn world_header_from_row(row: &SqliteRow) -> Result<WorldHeader, StoreError> {
    Ok(WorldHeader {
        id: col(row, "id")?,
        created_at: ts_col(row, "created_at")?,
        name: col(row, "name")?,
        summary: col(row, "summary")?,
    })
}

/// The columns [`idem_from_row`] reads.
pub(super) const IDEM_COLS: &str = "scope, key, body_sha256, target_id, created_at";

/// Builds an [`IdemRecord`] from a row of [`IDEM_COLS`].
pub(super) fn idem_from_row(row: &SqliteRow) -> Result<IdemRecord, StoreError> {
    Ok(IdemRecord {
        scope: col(row, "scope")?,
        key: col(row, "key")?,
        body_sha256_hex: col(row, "body_sha256")?,
        target_id: col(row, "target_id")?,
        created_at: ts_col(row, "created_at")?,
    })
}
