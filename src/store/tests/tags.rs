//! Contract tests of flight names and tags, and of listing flights by them.

use super::{Store, add, completed, get, new_flight, ts};
use crate::store::{DeleteOutcome, FlightFilter, FlightRecord, FlightStatus, NewFlight};

fn tagged(id: &str, secs: i64, name: Option<&str>, tags: &[&str]) -> NewFlight {
    NewFlight {
        name: name.map(str::to_string),
        tags: tags.iter().map(|t| t.to_string()).collect(),
        ..new_flight(id, secs)
    }
}

async fn walk(store: &Store, filter: &FlightFilter, limit: u32) -> Vec<FlightRecord> {
    let mut all = Vec::new();
    let mut cursor: Option<String> = None;
    for _ in 0..100 {
        let page = store
            .list_flights(filter, limit, cursor.as_deref())
            .await
            .expect("list page");
        assert!(page.items.len() <= limit as usize);
        all.extend(page.items);
        match page.next_cursor {
            Some(c) => cursor = Some(c),
            None => return all,
        }
    }
    panic!("pagination does not terminate");
}

async fn name_and_tags_round_trip(store: Store) {
    let plain = add(&store, "plain", 0).await;
    assert_eq!(
        (plain.name, plain.tags, plain.world_id),
        (None, vec![], None)
    );

    let flight = tagged("t", 1, Some("démo run #1"), &["wind", "b", "wind", "a b"]);
    let rec = store.insert_flight(&flight).await.expect("insert");
    assert_eq!(rec.name.as_deref(), Some("démo run #1"));
    assert_eq!(rec.tags, ["wind", "b", "wind", "a b"], "as given, in order");
    assert_eq!(get(&store, "t").await, rec);
    let listed = walk(&store, &FlightFilter::default(), 10).await;
    assert_eq!(listed, vec![rec.clone(), get(&store, "plain").await]);

    // state changes keep them
    assert!(store.mark_running("t", ts(2)).await.expect("run"));
    assert!(
        store
            .finish_flight("t", completed(1), ts(3))
            .await
            .expect("finish")
    );
    let done = get(&store, "t").await;
    assert_eq!((done.name, done.tags), (rec.name, rec.tags));
}

/// Which flights `filter` should list, decided here independently of the store.
fn expected(flights: &[FlightRecord], filter: &FlightFilter) -> Vec<FlightRecord> {
    flights
        .iter()
        .filter(|f| filter.status.is_none() || filter.status == Some(f.status))
        .filter(|f| filter.name.is_none() || filter.name == f.name)
        .filter(|f| match &filter.tag {
            None => true,
            Some(t) => f.tags.contains(t),
        })
        .cloned()
        .collect()
}

async fn list_by_status_name_and_tag(store: Store) {
    for i in 0..30i64 {
        let name = (i % 4 != 0).then(|| format!("run-{}", i % 3));
        let mut tags = vec!["all"];
        if i % 2 == 0 {
            tags.push("even");
        }
        if i % 5 == 0 {
            tags.extend(["five", "five"]);
        }
        let id = format!("f-{i:02}");
        store
            .insert_flight(&tagged(&id, i, name.as_deref(), &tags))
            .await
            .expect("insert");
        if i % 3 == 0 {
            assert!(
                store
                    .finish_flight(&id, completed(1), ts(50))
                    .await
                    .expect("finish")
            );
        }
    }
    let mut newest_first = walk(&store, &FlightFilter::default(), 500).await;
    assert_eq!(newest_first.len(), 30);
    assert!(newest_first.windows(2).all(|w| w[0].seq > w[1].seq));

    let statuses = [
        None,
        Some(FlightStatus::Queued),
        Some(FlightStatus::Completed),
    ];
    let names = [
        None,
        Some("run-1"),
        Some("RUN-1"),
        Some("run-1 "),
        Some("nobody"),
    ];
    let tags = [
        None,
        Some("all"),
        Some("even"),
        Some("five"),
        Some("fiv"),
        Some("none"),
    ];
    let mut nonempty = 0;
    for status in statuses {
        for name in names {
            for tag in tags {
                let filter = FlightFilter {
                    status,
                    name: name.map(str::to_string),
                    tag: tag.map(str::to_string),
                };
                let want = expected(&newest_first, &filter);
                nonempty += usize::from(!want.is_empty());
                assert_eq!(walk(&store, &filter, 3).await, want, "{filter:?}");
            }
        }
    }
    assert!(nonempty >= 20, "the filters select something: {nonempty}");
    let five = walk(
        &store,
        &FlightFilter {
            tag: Some("five".into()),
            ..FlightFilter::default()
        },
        2,
    )
    .await;
    assert_eq!(five.len(), 6, "a flight with a tag twice is listed once");

    // a cursor from one filter's walk continues that walk
    let even = FlightFilter {
        tag: Some("even".into()),
        ..FlightFilter::default()
    };
    let page = store.list_flights(&even, 4, None).await.expect("page 1");
    let next = store
        .list_flights(&even, 4, page.next_cursor.as_deref())
        .await
        .expect("page 2");
    assert_eq!(next.items, expected(&newest_first, &even)[4..8].to_vec());

    // deleted flights leave the tag listing; an id used again brings only its new tags
    for f in newest_first.iter().filter(|f| f.status.is_finished()) {
        assert_eq!(
            store.delete_flight(&f.id).await.expect("delete"),
            DeleteOutcome::Deleted
        );
    }
    store
        .insert_flight(&tagged("f-00", 99, None, &["again"]))
        .await
        .expect("reuse id");
    newest_first = walk(&store, &FlightFilter::default(), 500).await;
    assert_eq!(newest_first.len(), 21);
    for tag in ["all", "five", "again"] {
        let filter = FlightFilter {
            tag: Some(tag.into()),
            ..FlightFilter::default()
        };
        assert_eq!(
            walk(&store, &filter, 4).await,
            expected(&newest_first, &filter)
        );
    }
    let again = FlightFilter {
        tag: Some("again".into()),
        ..FlightFilter::default()
    };
    assert_eq!(walk(&store, &again, 4).await.len(), 1);
    let five = FlightFilter {
        tag: Some("five".into()),
        ..FlightFilter::default()
    };
    assert_eq!(
        walk(&store, &five, 4).await.len(),
        4,
        "f-05, f-10, f-20, f-25 remain"
    );
}

suite!(name_and_tags_round_trip, list_by_status_name_and_tag);
