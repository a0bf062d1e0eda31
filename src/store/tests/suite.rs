//! The `suite!` macro: runs each contract test, a `async fn(Store)`, on every backend
//! (a temp-file SQLite database, an in-memory SQLite database, [`MemoryStore`] and a
//! fresh schema of the PostgreSQL test database), as a module per backend next to the
//! tests it is invoked with.
//!
//! [`MemoryStore`]: crate::store::MemoryStore

macro_rules! suite {
    ($($name:ident),* $(,)?) => {
        mod sqlite_file {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
                async fn $name() {
                    let db = $crate::store::tests::TempDb::new().await;
                    super::$name(std::sync::Arc::new(db.store.clone())).await;
                    db.store.close().await;
                }
            )*
        }
        mod sqlite_memory {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
                async fn $name() {
                    let store = $crate::store::SqliteStore::connect("sqlite::memory:")
                        .await
                        .expect("connect to memory db");
                    super::$name(std::sync::Arc::new(store)).await;
                }
            )*
        }
        mod memory {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
                async fn $name() {
                    let store = $crate::store::MemoryStore::new();
                    super::$name(std::sync::Arc::new(store)).await;
                }
            )*
        }
        mod postgres {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
                async fn $name() {
                    let Some(db) = $crate::store::tests::pg::PgTestDb::new(stringify!($name)).await
                    else {
                        return;
                    };
                    super::$name(std::sync::Arc::new(db.store.clone())).await;
                    db.store.close().await;
                }
            )*
        }
    };
}
