//! Which flights a listing shows, and how a flight's name and tags are kept.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::sync::Arc;

use super::{FlightRecord, FlightStatus, StoreError};

/// Which flights [`RunStore::list_flights`](super::RunStore::list_flights) lists: those
/// matching every criterion given. `FlightFilter::default()` lists them all.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FlightFilter {
    /// Only flights in this state.
    pub status: Option<FlightStatus>,
    /// Only flights with exactly this name (case and spaces included).
    pub name: Option<String>,
    /// Only flights that carry this tag (exactly, among others).
    pub tag: Option<String>,
}

impl FlightFilter {
    /// The filter of flights in `status` (or of all flights for `None`).
    pub fn status(status: Option<FlightStatus>) -> Self {
        FlightFilter {
            status,
            ..FlightFilter::default()
        }
    }

    /// Whether `flight` passes the filter.
    pub fn matches(&self, flight: &FlightRecord) -> bool {
        self.status.is_none_or(|s| flight.status == s)
            && self
                .name
                .as_deref()
                .is_none_or(|n| flight.name.as_deref() == Some(n))
            && self
                .tag
                .as_deref()
                .is_none_or(|t| flight.tags.iter().any(|x| x == t))
    }
}

/// The SQL of one page of flights, for both backends (`$n` placeholders, standard SQL).
///
/// `$1` is the cursor's seq (rows before it), `$2` the number of rows to fetch; then,
/// for each criterion the filter has, in the order status, name, tag, the next number.
/// Built from the filter's shape alone: placeholders, never values. A tag is found
/// through `flight_tags`, whose key (tag, seq) serves the newest-first walk.
pub(crate) fn flight_page_sql(columns: &str, filter: &FlightFilter) -> String {
    let mut sql = format!("SELECT {columns} FROM flights WHERE seq < $1");
    let mut n = 2;
    if filter.status.is_some() {
        n += 1;
        let _ = write!(sql, " AND status = ${n}");
    }
    if filter.name.is_some() {
        n += 1;
        let _ = write!(sql, " AND name = ${n}");
    }
    if filter.tag.is_some() {
        n += 1;
        let _ = write!(
            sql,
            " AND EXISTS (SELECT 1 FROM flight_tags t WHERE t.tag = ${n} AND t.seq = flights.seq)"
        );
    }
    sql.push_str(" ORDER BY seq DESC LIMIT $2");
    sql
}

/// A flight's tags as stored in `flights.tags`: a JSON array of strings, in the order
/// given, duplicates kept, so that a flight reads back as it was written.
pub(crate) fn tags_to_json(tags: &[String]) -> Result<String, StoreError> {
    serde_json::to_string(tags).map_err(|e| StoreError::Encode(Arc::new(e)))
}

/// Parses `flights.tags`.
pub(crate) fn parse_tags(text: &str) -> Result<Vec<String>, StoreError> {
    serde_json::from_str(text).map_err(|e| StoreError::corrupt("column tags", e))
}

/// The distinct tags, for the `flight_tags` index (a flight is found once per tag).
pub(crate) fn distinct_tags(tags: &[String]) -> Vec<String> {
    tags.iter()
        .collect::<BTreeSet<_>>()
        .into_iter()
        .cloned()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn page_sql_numbers_the_criteria_in_order() {
        let all = flight_page_sql("id", &FlightFilter::default());
        assert_eq!(
            all,
            "SELECT id FROM flights WHERE seq < $1 ORDER BY seq DESC LIMIT $2"
        );
        let full = flight_page_sql(
            "id",
            &FlightFilter {
                status: Some(FlightStatus::Queued),
                name: Some("n".into()),
                tag: Some("t".into()),
            },
        );
        assert!(
            full.contains("status = $3 AND name = $4 AND EXISTS"),
            "{full}"
        );
        assert!(full.contains("t.tag = $5"), "{full}");
        let tag_only = flight_page_sql(
            "id",
            &FlightFilter {
                tag: Some("t".into()),
                ..FlightFilter::default()
            },
        );
        assert!(tag_only.contains("t.tag = $3"), "{tag_only}");
        assert!(!tag_only.contains("status"), "{tag_only}");
    }

    #[test]
    fn tags_round_trip_in_order_with_duplicates() {
        let tags: Vec<String> = ["b", "a", "b", "ünï \"q\""].map(String::from).to_vec();
        let text = tags_to_json(&tags).expect("encode");
        assert_eq!(parse_tags(&text).expect("parse"), tags);
        assert_eq!(distinct_tags(&tags), vec!["a", "b", "ünï \"q\""]);
        assert!(matches!(parse_tags("{}"), Err(StoreError::Corrupt { .. })));
    }
}
