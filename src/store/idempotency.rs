//! Idempotency keys: what a request carrying an `Idempotency-Key` was first answered
//! with, so that a retry of the same request gets the same answer.
//!
//! A key is unique within its scope (the kind of resource it creates, such as
//! [`SCOPE_FLIGHTS`]). It records the SHA-256 of the body it first came with and the id
//! of the resource that body created. The store compares nothing: it hands back what
//! is stored and the caller decides (same hash: answer with the same resource; another
//! hash: refuse). A key lives until [`RunStore::purge_idempotency`] removes it.
//!
//! [`RunStore::purge_idempotency`]: super::RunStore::purge_idempotency

use time::OffsetDateTime;

use super::{FlightRecord, StoreError, to_utc};

/// The scope of the keys of flight submissions, the one
/// [`RunStore::insert_flight_idempotent`](super::RunStore::insert_flight_idempotent)
/// uses.
pub const SCOPE_FLIGHTS: &str = "flights";
/// The scope of the keys of study submissions.
pub const SCOPE_STUDIES: &str = "studies";

/// A stored idempotency key.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IdemRecord {
    /// What kind of resource the key creates (`"flights"`, `"studies"`).
    pub scope: String,
    /// The `Idempotency-Key` header value, as sent.
    pub key: String,
    /// SHA-256 of the request body the key first came with, as hex; opaque to the
    /// store, which only hands it back.
    pub body_sha256_hex: String,
    /// Id of the resource that request created.
    pub target_id: String,
    /// When the key was stored; [`RunStore::purge_idempotency`] goes by it.
    ///
    /// [`RunStore::purge_idempotency`]: super::RunStore::purge_idempotency
    pub created_at: OffsetDateTime,
}

/// Result of [`RunStore::idempotency_put`](super::RunStore::idempotency_put).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum IdemOutcome {
    /// The key was free and is now stored as given.
    Stored,
    /// The key was already stored; nothing changed. This is what it holds.
    Existing(IdemRecord),
}

/// Result of
/// [`RunStore::insert_flight_idempotent`](super::RunStore::insert_flight_idempotent).
#[derive(Clone, Debug, PartialEq)]
pub enum InsertOutcome {
    /// The key was free: the flight and the key are stored, in one transaction.
    Inserted(FlightRecord),
    /// The key was already stored; nothing was written.
    Existing {
        /// The body hash the key first came with.
        body_sha256_hex: String,
        /// The id of the flight the key first created.
        flight_id: String,
        /// That flight as it is now; `None` if it has since been deleted.
        flight: Option<FlightRecord>,
    },
}

/// Formats a key timestamp as RFC 3339 in UTC with all nine fractional digits, so
/// that text order is time order and the purge can use an index. Years outside 0 to
/// 9999 are refused, as for every timestamp of the store.
pub(crate) fn format_key_ts(at: OffsetDateTime) -> Result<String, StoreError> {
    let t = to_utc(at);
    if !(0..=9999).contains(&t.year()) {
        // the RFC 3339 formatter refuses the same years, with an error to pass on
        return super::format_ts(t);
    }
    Ok(format!(
        "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:09}Z",
        t.year(),
        u8::from(t.month()),
        t.day(),
        t.hour(),
        t.minute(),
        t.second(),
        t.nanosecond()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use time::Duration;

    #[test]
    fn key_timestamps_sort_as_text_in_time_order() {
        let base = OffsetDateTime::from_unix_timestamp(1_767_225_600).expect("base");
        let steps = [0i64, 1, 10, 999_999_999, 1_000_000_000, 1_500_000_000];
        let texts: Vec<String> = steps
            .iter()
            .map(|ns| format_key_ts(base + Duration::nanoseconds(*ns)).expect("format"))
            .collect();
        assert!(texts.windows(2).all(|w| w[0] < w[1]), "{texts:?}");
        assert!(texts.iter().all(|t| t.len() == texts[0].len()));
        let back = super::super::parse_ts(&texts[3], "t").expect("parse back");
        assert_eq!(back, base + Duration::nanoseconds(999_999_999));
    }

    #[test]
    fn key_timestamps_outside_rfc3339_years_are_refused() {
        let far = OffsetDateTime::UNIX_EPOCH - Duration::days(365 * 3000);
        assert!(matches!(
            format_key_ts(far),
            Err(StoreError::Timestamp { .. })
        ));
    }
}
