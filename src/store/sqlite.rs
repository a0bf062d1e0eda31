//! SQLite implementation of [`RunStore`].
//!
//! Durability: file databases run in WAL mode with `synchronous=FULL`, so a
//! commit is fsynced to the WAL before the call returns. `NORMAL` would
//! already survive a `kill -9` of the process in WAL mode (the committed frames
//! are in the OS page cache), but it can lose the most recent commits on power
//! loss or an OS crash. An accepted flight is a promise to the client, so every
//! write is durable before its call returns, without qualification. The cost is
//! kept down by group commit: all writes go through one connection, and those
//! waiting while it is busy share the next transaction and its one fsync (see
//! `commit_writes`, which runs on a thread of its own). Reads use a pool of other
//! connections and, under WAL, never wait for the writer.
//!
//! All SQL sticks to statements PostgreSQL also understands (`$n`
//! placeholders, `RETURNING`, `ON CONFLICT ... DO UPDATE`), so porting the
//! store mostly means a new connect function and `BYTEA` in the schema.

use std::fmt;
use std::future::Future;
use std::pin::Pin;
use std::str::FromStr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use sqlx::sqlite::{
    Sqlite, SqliteConnectOptions, SqliteConnection, SqliteJournalMode, SqlitePool,
    SqlitePoolOptions, SqliteRow, SqliteSynchronous,
};
use sqlx::{ConnectOptions, Connection, Row};
use time::OffsetDateTime;

use super::{
    DeleteOutcome, Finish, FlightPage, FlightRecord, FlightStatus, NewFlight, PlanRecord, RunStore,
    StoreError, blob_len, clamp_limit, decode_cursor, encode_cursor, format_ts, parse_ts, to_utc,
};

/// How long a statement waits for a competing writer before failing with
/// `SQLITE_BUSY` (reported as [`StoreError::Unavailable`]).
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);
/// Page size of new database files (bytes).
pub(crate) const PAGE_SIZE: u32 = 16_384;
/// WAL pages after which a commit copies the log into the database (SQLite's
/// `wal_autocheckpoint`; its default is 1 000). The committing connection checkpoints
/// inside its commit and every waiting write waits with it, so the size of a checkpoint
/// is the size of the commit path's worst stall. At 1 000 pages of 16 KiB, a checkpoint
/// copied 16 MB and `POST /v1/plans` under 64 connections had a p99 of 36–110 ms; at
/// 200 (3.2 MB) 21–32 ms, with the same plans and flights per second.
pub(crate) const WAL_AUTOCHECKPOINT_PAGES: u32 = 200;
/// How long a call waits for a free pooled connection.
const ACQUIRE_TIMEOUT: Duration = Duration::from_secs(10);
/// Pool size for file databases. SQLite has a single writer; a few
/// connections let readers proceed concurrently under WAL.
const FILE_POOL_SIZE: u32 = 4;

/// The embedded schema migrations (`migrations/` next to the crate manifest).
static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!();

/// The column list shared by every query that builds a [`FlightRecord`].
macro_rules! flight_cols {
    () => {
        "id, seq, status, created_at, started_at, finished_at, request, report, error, \
         attempts, telemetry_bytes"
    };
}

/// Keeps one connection to a shared-cache in-memory database open for the
/// lifetime of the store, so that the database survives even if the pool
/// recycles its connection.
struct KeepAlive {
    _conn: Mutex<SqliteConnection>,
}

/// Run store backed by SQLite.
///
/// Cheap to clone; clones share the connection pool.
#[derive(Clone)]
pub struct SqliteStore {
    /// Readers: under WAL they never wait for the writer.
    pool: SqlitePool,
    /// Writes, committed in groups by [`commit_writes`] on the one connection that
    /// writes. SQLite has a single writer; with several writing connections a loser
    /// sleeps in SQLite's busy handler (1, 2, 5, … 100 ms steps) instead of queueing,
    /// which left the workers idle and stalled requests for up to half a second. Here
    /// writers queue for that connection in order.
    writes: tokio::sync::mpsc::Sender<WriteMsg>,
    keep_alive: Option<Arc<KeepAlive>>,
}

impl fmt::Debug for SqliteStore {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SqliteStore")
            .field("pool", &self.pool)
            .field("in_memory", &self.keep_alive.is_some())
            .finish()
    }
}

/// A parsed database location.
struct Target {
    options: SqliteConnectOptions,
    in_memory: bool,
}

/// Turns the accepted URL forms into connect options (without store settings).
fn parse_target(url: &str) -> Result<Target, StoreError> {
    if url.trim().is_empty() {
        return Err(StoreError::InvalidUrl("empty database url".to_string()));
    }
    if let Some(rest) = url.strip_prefix("sqlite:") {
        let rest = rest.strip_prefix("//").unwrap_or(rest);
        let (database, params) = match rest.split_once('?') {
            Some((db, params)) => (db, Some(params)),
            None => (rest, None),
        };
        let param = |key: &str| {
            params.and_then(|p| {
                p.split('&')
                    .filter_map(|kv| kv.split_once('='))
                    .find(|(k, _)| *k == key)
                    .map(|(_, v)| v.to_string())
            })
        };
        let mode = param("mode");
        let in_memory = database == ":memory:" || mode.as_deref() == Some("memory");
        if !in_memory && database.is_empty() {
            return Err(StoreError::InvalidUrl(format!(
                "{url:?} names no database file"
            )));
        }
        let mut options = SqliteConnectOptions::from_str(url)
            .map_err(|e| StoreError::InvalidUrl(format!("{url:?}: {e}")))?;
        // Create the file unless the caller chose an explicit open mode.
        if mode.is_none() {
            options = options.create_if_missing(true);
        }
        Ok(Target { options, in_memory })
    } else if url == ":memory:" {
        parse_target("sqlite::memory:")
    } else {
        Ok(Target {
            options: SqliteConnectOptions::new()
                .filename(url)
                .create_if_missing(true),
            in_memory: false,
        })
    }
}

impl SqliteStore {
    /// Opens (creating if missing) the database at `url` and applies the
    /// embedded migrations.
    ///
    /// Accepted forms: `sqlite://relative.db`, `sqlite:///abs/path.db`,
    /// `sqlite:relative.db`, `sqlite::memory:` (or `:memory:`), and a plain
    /// file path (anything not starting with `sqlite:`; taken literally, no
    /// URL decoding). URL query parameters (`mode=ro`, ...) are passed to
    /// SQLite; with an explicit `mode` the file is not created.
    ///
    /// Files use WAL journaling, `synchronous=FULL`, foreign keys and a busy
    /// timeout. An in-memory database uses a single pooled connection so that
    /// every call sees the same data.
    pub async fn connect(url: &str) -> Result<SqliteStore, StoreError> {
        let Target { options, in_memory } = parse_target(url)?;
        let options = options.busy_timeout(BUSY_TIMEOUT).foreign_keys(true);

        let (pool_options, options, keep_alive) = if in_memory {
            let keeper = options.connect().await.map_err(map_err)?;
            let pool_options = SqlitePoolOptions::new()
                .max_connections(1)
                .min_connections(1)
                .idle_timeout(None)
                .max_lifetime(None)
                .acquire_timeout(ACQUIRE_TIMEOUT);
            let keep_alive = Arc::new(KeepAlive {
                _conn: Mutex::new(keeper),
            });
            (pool_options, options, Some(keep_alive))
        } else {
            // 16 KiB pages for new files: a flight's telemetry blob (~250 KB) spans 16
            // overflow pages instead of 60, each its own WAL frame and write; measured
            // ~5 % less server CPU per flight and ~10 % more plans/s than 4 KiB, and no
            // gain from 64 KiB. An existing file keeps its page size.
            //
            // Temporary storage in memory: inside a group commit every statement that
            // writes several pages (a flight row and its indexes, a telemetry blob) keeps
            // a statement journal, and with file temp storage any journal over 64 KiB
            // (four of these pages) spilled to a fresh temporary file, created, written,
            // truncated and closed in every group. It was a tenth of SQLite's threads'
            // time under the flight load. The journal holds only the pages of the
            // statement that is running.
            let options = options
                .page_size(PAGE_SIZE)
                .pragma("temp_store", "memory")
                .pragma("wal_autocheckpoint", WAL_AUTOCHECKPOINT_PAGES.to_string())
                .journal_mode(SqliteJournalMode::Wal)
                .synchronous(SqliteSynchronous::Full);
            let pool_options = SqlitePoolOptions::new()
                .max_connections(FILE_POOL_SIZE)
                .min_connections(1)
                .acquire_timeout(ACQUIRE_TIMEOUT);
            (pool_options, options, None)
        };

        // A file's writer is a connection of its own, outside any pool: a pooled
        // connection goes back to its pool through a task on the runtime that drops
        // it, which costs the writer a ping per group, and a connection dropped on a
        // runtime that then stops was never returned (the opening runtime's last
        // one, at the end of the migrations, sometimes was not, and the writer then
        // waited out the pool's timeout). Migrations run on it first, so readers open
        // an up-to-date schema.
        let writer = if in_memory {
            None
        } else {
            let mut conn = options.connect().await.map_err(map_err)?;
            if let Err(e) = MIGRATOR.run(&mut conn).await {
                let _ = conn.close().await;
                return Err(map_migrate_err(e));
            }
            Some(WriterConn::Own(conn))
        };
        let pool = match pool_options.connect_with(options).await {
            Ok(p) => p,
            Err(e) => {
                if let Some(WriterConn::Own(c)) = writer {
                    let _ = c.close().await;
                }
                return Err(map_err(e));
            }
        };
        let writer = match writer {
            Some(w) => w,
            None => {
                if let Err(e) = MIGRATOR.run(&pool).await {
                    pool.close().await;
                    return Err(map_migrate_err(e));
                }
                // in memory, readers and the writer share the one connection
                WriterConn::Pool(pool.clone())
            }
        };
        let (writes, queue) = tokio::sync::mpsc::channel(WRITE_BATCH * 4);
        if let Err(e) = spawn_writer(writer, queue) {
            pool.close().await;
            return Err(e);
        }
        Ok(SqliteStore {
            pool,
            writes,
            keep_alive,
        })
    }

    /// Run `f` on the writer in the next group commit and return its result once the
    /// group is durable.
    async fn write<T, F>(&self, f: F) -> Result<T, StoreError>
    where
        T: Send + 'static,
        F: for<'c> FnOnce(&'c mut SqliteConnection) -> WriteFuture<'c, T> + Send + 'static,
    {
        self.write_in(true, f).await
    }

    /// [`Self::write`] without a savepoint of its own, for a write that leaves nothing
    /// behind when it fails: one statement (SQLite undoes a failed statement by itself),
    /// or statements of which only the first can fail on its own. It saves the two
    /// statements of the savepoint, two round trips to the connection's thread, and the
    /// savepoint's journal. A write that fails on its own (a duplicate id) is still
    /// answered alone; a failure of the database fails the group, as in [`Self::write`].
    async fn write_single<T, F>(&self, f: F) -> Result<T, StoreError>
    where
        T: Send + 'static,
        F: for<'c> FnOnce(&'c mut SqliteConnection) -> WriteFuture<'c, T> + Send + 'static,
    {
        self.write_in(false, f).await
    }

    async fn write_in<T, F>(&self, savepoint: bool, f: F) -> Result<T, StoreError>
    where
        T: Send + 'static,
        F: for<'c> FnOnce(&'c mut SqliteConnection) -> WriteFuture<'c, T> + Send + 'static,
    {
        let (done, answer) = tokio::sync::oneshot::channel::<Result<T, StoreError>>();
        let op: WriteOp = Box::new(move |conn| {
            Box::pin(async move {
                let conn = match conn {
                    Ok(c) => c,
                    Err(e) => {
                        let _ = done.send(Err(e.clone()));
                        return Err(e);
                    }
                };
                let ran: Result<T, StoreError> = if savepoint {
                    async {
                        let mut savepoint = conn.begin().await.map_err(map_err)?;
                        let value = f(&mut savepoint).await?;
                        savepoint.commit().await.map_err(map_err)?;
                        Ok(value)
                    }
                    .await
                } else {
                    f(conn).await
                };
                match ran {
                    Ok(value) => Ok(Box::new(move |committed: Result<(), StoreError>| {
                        let _ = done.send(committed.map(|()| value));
                    }) as Answer),
                    Err(e) if e.is_unavailable() => {
                        let _ = done.send(Err(e.clone()));
                        Err(e)
                    }
                    Err(e) => Ok(Box::new(move |committed: Result<(), StoreError>| {
                        let _ = done.send(committed.and(Err(e)));
                    }) as Answer),
                }
            })
        });
        self.queue(WriteMsg::Op(op), answer).await
    }

    /// Put `msg` in the writer's queue and wait for its `answer`; a queue or an answer
    /// that is gone means the store was closed.
    async fn queue<T>(
        &self,
        msg: WriteMsg,
        answer: tokio::sync::oneshot::Receiver<Result<T, StoreError>>,
    ) -> Result<T, StoreError> {
        let closed = || StoreError::Unavailable("the store is closed".to_string());
        self.writes.send(msg).await.map_err(|_| closed())?;
        answer.await.map_err(|_| closed())?
    }

    /// Run an `UPDATE` of one flight (`$1` its id, `$2` a timestamp) whose `WHERE`
    /// says in which states it applies; true if it did.
    async fn guarded_update(
        &self,
        sql: &'static str,
        id: &str,
        at: OffsetDateTime,
    ) -> Result<bool, StoreError> {
        let (id, at) = (id.to_string(), format_ts(at)?);
        self.write_single(move |c| {
            Box::pin(async move {
                let result = sqlx::query(sql)
                    .bind(id)
                    .bind(at)
                    .execute(c)
                    .await
                    .map_err(map_err)?;
                Ok(result.rows_affected() > 0)
            })
        })
        .await
    }

    /// Closes all connections (checkpointing the WAL). Calls made afterwards
    /// fail with [`StoreError::Unavailable`].
    pub async fn close(&self) {
        let (ack, acked) = tokio::sync::oneshot::channel();
        if self.writes.send(WriteMsg::Close(ack)).await.is_ok() {
            // an error only means the writer had already stopped
            let _ = acked.await;
        }
        self.pool.close().await;
    }

    /// The underlying pool, for test-only raw SQL.
    #[cfg(test)]
    pub(crate) fn pool(&self) -> &SqlitePool {
        &self.pool
    }

    /// Test hook: runs `sql` (typically a `PRAGMA`) on every connection the
    /// pool can hold, by checking out all of them at once.
    #[cfg(test)]
    pub(crate) async fn exec_on_every_connection(
        &self,
        sql: &'static str,
    ) -> Result<(), StoreError> {
        let mut conns = Vec::new();
        for _ in 0..self.pool.options().get_max_connections() {
            conns.push(self.pool.acquire().await.map_err(map_err)?);
        }
        for conn in &mut conns {
            sqlx::query(sql)
                .execute(&mut **conn)
                .await
                .map_err(map_err)?;
        }
        drop(conns);
        if self.keep_alive.is_some() {
            return Ok(()); // in memory: the pool's one connection is also the writer
        }
        self.write_single(move |c| {
            Box::pin(async move {
                sqlx::query(sql).execute(c).await.map_err(map_err)?;
                Ok(())
            })
        })
        .await
    }
}

/// Most writes committed in one transaction.
const WRITE_BATCH: usize = 64;

/// How a write that ran in a group is answered once the group's commit is known.
type Answer = Box<dyn FnOnce(Result<(), StoreError>) + Send>;
/// A future borrowing the writer's connection.
type WriteFuture<'c, T> = Pin<Box<dyn Future<Output = Result<T, StoreError>> + Send + 'c>>;
/// One queued write. It gets the connection, inside the group's transaction, or the
/// error that ended the group before its turn, which it passes on to its caller.
type WriteOp = Box<
    dyn for<'c> FnOnce(Result<&'c mut SqliteConnection, StoreError>) -> WriteFuture<'c, Answer>
        + Send,
>;

/// A plan to insert, in the columns' text form.
struct PlanRow {
    id: String,
    created_at: String,
    request: String,
    plan: String,
}

/// What the writer's queue carries: a write, a plan to insert, or the request to stop.
enum WriteMsg {
    Op(WriteOp),
    /// Plans are data rather than a closure, so that all of a group's go into the
    /// database in one statement (see [`insert_plans`]).
    Plan(
        PlanRow,
        tokio::sync::oneshot::Sender<Result<(), StoreError>>,
    ),
    /// Close the writer's connection, then answer; writes queued after it are dropped
    /// and their callers told the store is closed.
    Close(tokio::sync::oneshot::Sender<()>),
}

/// The connection the writer commits on.
enum WriterConn {
    /// A file database: the writer's own connection, for as long as the writer runs.
    Own(SqliteConnection),
    /// In memory: the single pooled connection the readers use too.
    Pool(SqlitePool),
}

impl WriterConn {
    async fn begin(&mut self) -> Result<sqlx::Transaction<'_, Sqlite>, StoreError> {
        match self {
            WriterConn::Own(c) => c.begin().await,
            WriterConn::Pool(p) => p.begin().await,
        }
        .map_err(map_err)
    }

    async fn close(self) {
        match self {
            WriterConn::Own(c) => {
                let _ = c.close().await;
            }
            WriterConn::Pool(p) => p.close().await,
        }
    }
}

/// Group commit: every write waiting when the writer is free runs in one transaction,
/// so one fsync serves them all instead of one each. Writes arrive at thousands a second
/// (plans; a flight's insert, start and result); the commit, not the statements, was the
/// limit, and a worker waited up to 15 ms for its turn. Each caller still returns only
/// once its write is durable. The group's plans go first, in one statement; then each
/// other write, in a savepoint or as a single statement, so one that fails on its own (a
/// duplicate id) is undone alone; a failure of the database itself (full, read only,
/// I/O) fails the whole group, since SQLite may have rolled it back.
async fn commit_writes(mut writer: WriterConn, mut queue: tokio::sync::mpsc::Receiver<WriteMsg>) {
    let mut batch: Vec<WriteMsg> = Vec::with_capacity(WRITE_BATCH);
    let mut ops: Vec<WriteOp> = Vec::with_capacity(WRITE_BATCH);
    let mut plans: Vec<PlanRow> = Vec::with_capacity(WRITE_BATCH);
    let mut plan_answers = Vec::with_capacity(WRITE_BATCH);
    let mut closing = None;
    while closing.is_none() && queue.recv_many(&mut batch, WRITE_BATCH).await > 0 {
        for msg in batch.drain(..) {
            match msg {
                WriteMsg::Op(op) if closing.is_none() => ops.push(op),
                WriteMsg::Plan(row, done) if closing.is_none() => {
                    plans.push(row);
                    plan_answers.push(done);
                }
                // after the request to stop: dropped, so its caller hears "closed"
                WriteMsg::Op(_) | WriteMsg::Plan(..) => {}
                WriteMsg::Close(ack) => closing = Some(ack),
            }
        }
        let mut pending = ops.drain(..);
        let mut answers: Vec<Answer> = Vec::with_capacity(WRITE_BATCH);
        let mut inserted = Vec::new();
        let committed = async {
            let mut tx = writer.begin().await?;
            inserted = insert_plans(&mut tx, &plans).await?;
            for op in pending.by_ref() {
                answers.push(op(Ok(&mut *tx)).await?);
            }
            tx.commit().await.map_err(map_err)
        }
        .await;
        if let Err(e) = &committed {
            for op in pending {
                let _ = op(Err(e.clone())).await;
            }
        }
        for answer in answers {
            answer(committed.clone());
        }
        // a plan's own failure (a duplicate id) is its answer; otherwise the group's
        let mut own = inserted.into_iter();
        for done in plan_answers.drain(..) {
            let result = match own.next() {
                Some(Err(e)) => Err(e),
                _ => committed.clone(),
            };
            let _ = done.send(result);
        }
        plans.clear();
    }
    // later writes find the queue closed
    drop(queue);
    writer.close().await;
    if let Some(ack) = closing {
        let _ = ack.send(());
    }
}

/// Insert a group's plans in one statement, and say how each fared. Every statement is
/// a hand-off to the connection's thread and back; one per plan cost about 70 µs of
/// the writer's time each, most of it those two wake-ups, and the writer is the
/// service's serial part. Should the statement fail (a duplicate id, which SQLite undoes
/// by itself), the plans go in one at a time so each gets its own answer. A failure of
/// the database itself fails the group, as for any write.
async fn insert_plans(
    conn: &mut SqliteConnection,
    rows: &[PlanRow],
) -> Result<Vec<Result<(), StoreError>>, StoreError> {
    if rows.is_empty() {
        return Ok(Vec::new());
    }
    // built from the row count alone: placeholders, never values
    let mut query = sqlx::query(sqlx::AssertSqlSafe(plan_insert_sql(rows.len())));
    for r in rows {
        query = query
            .bind(r.id.as_str())
            .bind(r.created_at.as_str())
            .bind(r.request.as_str())
            .bind(r.plan.as_str());
    }
    match query.execute(&mut *conn).await.map_err(map_err) {
        Ok(_) => return Ok(rows.iter().map(|_| Ok(())).collect()),
        Err(e) if e.is_unavailable() => return Err(e),
        Err(_) => {}
    }
    let mut out = Vec::with_capacity(rows.len());
    for r in rows {
        let ran = sqlx::query(PLAN_INSERT)
            .bind(r.id.as_str())
            .bind(r.created_at.as_str())
            .bind(r.request.as_str())
            .bind(r.plan.as_str())
            .execute(&mut *conn)
            .await;
        match ran {
            Ok(_) => out.push(Ok(())),
            Err(e) => {
                let e = map_insert_err(e, "plan", &r.id);
                if e.is_unavailable() {
                    return Err(e);
                }
                out.push(Err(e));
            }
        }
    }
    Ok(out)
}

/// One plan's insert; [`plan_insert_sql`] writes the same for several.
const PLAN_INSERT: &str =
    "INSERT INTO plans (id, created_at, request, plan) VALUES ($1, $2, $3, $4)";

/// [`PLAN_INSERT`] for `n` plans: `VALUES ($1, $2, $3, $4), ($5, ...)`.
fn plan_insert_sql(n: usize) -> String {
    use std::fmt::Write as _;
    let mut sql = String::with_capacity(64 + n * 24);
    sql.push_str("INSERT INTO plans (id, created_at, request, plan) VALUES ");
    for i in 0..n {
        let k = 4 * i;
        let sep = if i == 0 { "" } else { ", " };
        let _ = write!(sql, "{sep}(${}, ${}, ${}, ${})", k + 1, k + 2, k + 3, k + 4);
    }
    sql
}

/// Start [`commit_writes`] on a thread of its own, driven by a runtime of its own.
///
/// The writer is one serial pipeline: each statement of a group is a hand-off to the
/// connection's thread and back, and the next statement waits for it. As a task on the
/// service's runtime each of those wake-ups came from outside the runtime and queued
/// behind every ready HTTP task: measured under 64 clients posting plans, the writer was
/// busy all the time, a group's `BEGIN` alone took 1.2 ms, and a third of the CPU stood
/// idle. On its own thread the wake-ups are the kernel's to schedule: `BEGIN` took
/// 0.4 ms and the same clients got about a third more plans through. It also no longer
/// depends on the runtime that opened the store being driven.
fn spawn_writer(
    writer: WriterConn,
    queue: tokio::sync::mpsc::Receiver<WriteMsg>,
) -> Result<(), StoreError> {
    let failed = |e: std::io::Error| StoreError::Other(format!("starting the store's writer: {e}"));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(failed)?;
    std::thread::Builder::new()
        .name("quadflight-store".to_string())
        .spawn(move || rt.block_on(commit_writes(writer, queue)))
        .map_err(failed)?;
    Ok(())
}

/// Maps a migration failure; database conditions inside it keep their
/// transient classification.
fn map_migrate_err(e: sqlx::migrate::MigrateError) -> StoreError {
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
fn map_err(e: sqlx::Error) -> StoreError {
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
fn map_insert_err(e: sqlx::Error, what: &str, id: &str) -> StoreError {
    if is_unique_violation(&e) {
        StoreError::Other(format!("{what} {id:?} already exists"))
    } else {
        map_err(e)
    }
}

/// Reads one column, reporting failures as [`StoreError::Corrupt`].
fn col<'r, T>(row: &'r SqliteRow, name: &str) -> Result<T, StoreError>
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
fn ts_col(row: &SqliteRow, name: &str) -> Result<OffsetDateTime, StoreError> {
    let text: String = col(row, name)?;
    parse_ts(&text, name)
}

/// Reads a nullable timestamp column.
fn opt_ts_col(row: &SqliteRow, name: &str) -> Result<Option<OffsetDateTime>, StoreError> {
    let text: Option<String> = col(row, name)?;
    text.map(|t| parse_ts(&t, name)).transpose()
}

/// Decodes a stored status.
fn parse_status(text: &str) -> Result<FlightStatus, StoreError> {
    FlightStatus::parse(text)
        .ok_or_else(|| StoreError::Corrupt(format!("unknown flight status {text:?}")))
}

/// Serialises a JSON document for storage.
fn to_json(value: &serde_json::Value) -> Result<String, StoreError> {
    serde_json::to_string(value).map_err(|e| StoreError::Other(format!("JSON encoding: {e}")))
}

/// Builds a [`FlightRecord`] from a row selected with `flight_cols!()`.
fn flight_from_row(row: &SqliteRow) -> Result<FlightRecord, StoreError> {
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

#[async_trait::async_trait]
impl RunStore for SqliteStore {
    async fn ping(&self) -> Result<(), StoreError> {
        let now = format_ts(OffsetDateTime::now_utc())?;
        self.write_single(move |c| {
            Box::pin(async move {
                sqlx::query(
                    "INSERT INTO store_heartbeat (id, beat_at) VALUES (1, $1) \
                     ON CONFLICT (id) DO UPDATE SET beat_at = excluded.beat_at",
                )
                .bind(now)
                .execute(c)
                .await
                .map_err(map_err)?;
                Ok(())
            })
        })
        .await
    }

    async fn insert_plan(&self, plan: &PlanRecord) -> Result<(), StoreError> {
        let row = PlanRow {
            id: plan.id.clone(),
            created_at: format_ts(plan.created_at)?,
            request: plan.request.clone(),
            plan: plan.plan.clone(),
        };
        let (done, answer) = tokio::sync::oneshot::channel();
        self.queue(WriteMsg::Plan(row, done), answer).await
    }

    async fn get_plan(&self, id: &str) -> Result<Option<PlanRecord>, StoreError> {
        let row = sqlx::query("SELECT id, created_at, request, plan FROM plans WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await
            .map_err(map_err)?;
        row.map(|row| {
            Ok(PlanRecord {
                id: col(&row, "id")?,
                created_at: ts_col(&row, "created_at")?,
                request: col(&row, "request")?,
                plan: col(&row, "plan")?,
            })
        })
        .transpose()
    }

    async fn insert_flight(&self, flight: &NewFlight) -> Result<FlightRecord, StoreError> {
        let created_at = format_ts(flight.created_at)?;
        let request = to_json(&flight.request)?;

        let id = flight.id.clone();
        // One call, two statements: the row takes the next `seq`, then the counter moves
        // on. A duplicate id fails the INSERT, which SQLite undoes, and the UPDATE never
        // runs, so a failed insert consumes no `seq` without a savepoint.
        let seq = self
            .write_single(move |c| {
                Box::pin(async move {
                    let rows = sqlx::query(
                        "INSERT INTO flights (id, seq, status, created_at, request, attempts) \
                         SELECT $1, value + 1, 'queued', $2, $3, 0 FROM store_counters \
                         WHERE name = 'flight_seq' RETURNING seq; \
                         UPDATE store_counters SET value = value + 1 WHERE name = 'flight_seq'",
                    )
                    .bind(id.as_str())
                    .bind(created_at)
                    .bind(request)
                    .fetch_all(&mut *c)
                    .await
                    .map_err(|e| map_insert_err(e, "flight", &id))?;
                    let row = rows.first().ok_or_else(|| {
                        StoreError::Corrupt("the flight_seq counter row is missing".to_string())
                    })?;
                    col::<i64>(row, "seq")
                })
            })
            .await?;

        Ok(FlightRecord {
            id: flight.id.clone(),
            seq,
            status: FlightStatus::Queued,
            created_at: to_utc(flight.created_at),
            started_at: None,
            finished_at: None,
            request: flight.request.clone(),
            report: None,
            error: None,
            attempts: 0,
            telemetry_bytes: None,
        })
    }

    async fn get_flight(&self, id: &str) -> Result<Option<FlightRecord>, StoreError> {
        let row = sqlx::query(concat!(
            "SELECT ",
            flight_cols!(),
            " FROM flights WHERE id = $1"
        ))
        .bind(id)
        .fetch_optional(&self.pool)
        .await
        .map_err(map_err)?;
        row.as_ref().map(flight_from_row).transpose()
    }

    async fn list_flights(
        &self,
        status: Option<FlightStatus>,
        limit: u32,
        cursor: Option<&str>,
    ) -> Result<FlightPage, StoreError> {
        let before = match cursor {
            Some(c) => decode_cursor(c)?,
            None => i64::MAX,
        };
        let limit = clamp_limit(limit);
        // One extra row tells whether another page follows.
        let fetch = i64::try_from(limit + 1)
            .map_err(|_| StoreError::Other("page limit out of range".to_string()))?;
        let rows = match status {
            Some(status) => {
                sqlx::query(concat!(
                    "SELECT ",
                    flight_cols!(),
                    " FROM flights WHERE status = $1 AND seq < $2 ORDER BY seq DESC LIMIT $3"
                ))
                .bind(status.as_str())
                .bind(before)
                .bind(fetch)
                .fetch_all(&self.pool)
                .await
            }
            None => {
                sqlx::query(concat!(
                    "SELECT ",
                    flight_cols!(),
                    " FROM flights WHERE seq < $1 ORDER BY seq DESC LIMIT $2"
                ))
                .bind(before)
                .bind(fetch)
                .fetch_all(&self.pool)
                .await
            }
        }
        .map_err(map_err)?;

        let mut items = rows
            .iter()
            .map(flight_from_row)
            .collect::<Result<Vec<_>, _>>()?;
        let next_cursor = if items.len() > limit {
            items.truncate(limit);
            items.last().map(|f| encode_cursor(f.seq))
        } else {
            None
        };
        Ok(FlightPage { items, next_cursor })
    }

    async fn mark_running(&self, id: &str, at: OffsetDateTime) -> Result<bool, StoreError> {
        self.guarded_update(
            "UPDATE flights SET status = 'running', started_at = $2, \
             attempts = attempts + 1 WHERE id = $1 AND status IN ('queued', 'running')",
            id,
            at,
        )
        .await
    }

    async fn finish_flight(
        &self,
        id: &str,
        finish: Finish,
        at: OffsetDateTime,
    ) -> Result<bool, StoreError> {
        let status = finish.status();
        let (report, error, telemetry) = match finish {
            Finish::Completed { report, telemetry } => (Some(report), None, Some(telemetry)),
            Finish::Failed { error } => (None, Some(error), None),
            Finish::Cancelled { report, telemetry } => (report, None, telemetry),
        };
        let report = report.as_ref().map(to_json).transpose()?;
        let telemetry_bytes = telemetry.as_deref().map(blob_len).transpose()?;
        let finished_at = format_ts(at)?;

        let id = id.to_string();
        self.write_single(move |c| {
            Box::pin(async move {
                // The guarded UPDATE decides whether this call is the one that finishes
                // the flight; the telemetry INSERT runs only if it changed the row
                // (`changes()` is the count of the statement before it). One call.
                let query = match &telemetry {
                    Some(_) => sqlx::query(
                        "UPDATE flights SET status = $2, finished_at = $3, report = $4, \
                         error = $5, telemetry_bytes = $6 \
                         WHERE id = $1 AND status IN ('queued', 'running'); \
                         INSERT INTO flight_telemetry (flight_id, data) \
                         SELECT $1, $7 WHERE changes() > 0 \
                         ON CONFLICT (flight_id) DO UPDATE SET data = excluded.data",
                    ),
                    None => sqlx::query(
                        "UPDATE flights SET status = $2, finished_at = $3, report = $4, \
                         error = $5, telemetry_bytes = $6 \
                         WHERE id = $1 AND status IN ('queued', 'running')",
                    ),
                };
                let mut query = query
                    .bind(id.as_str())
                    .bind(status.as_str())
                    .bind(finished_at)
                    .bind(report)
                    .bind(error)
                    .bind(telemetry_bytes);
                if let Some(data) = telemetry {
                    query = query.bind(data);
                }
                let changed = query
                    .execute(&mut *c)
                    .await
                    .map_err(map_err)?
                    .rows_affected();
                Ok(changed > 0)
            })
        })
        .await
    }

    async fn cancel_queued(&self, id: &str, at: OffsetDateTime) -> Result<bool, StoreError> {
        self.guarded_update(
            "UPDATE flights SET status = 'cancelled', finished_at = $2 \
             WHERE id = $1 AND status = 'queued'",
            id,
            at,
        )
        .await
    }

    async fn get_telemetry(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        let row = sqlx::query("SELECT data FROM flight_telemetry WHERE flight_id = $1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await
            .map_err(map_err)?;
        row.map(|row| col::<Vec<u8>>(&row, "data")).transpose()
    }

    async fn delete_flight(&self, id: &str) -> Result<DeleteOutcome, StoreError> {
        // telemetry goes by ON DELETE CASCADE
        let id = id.to_string();
        self.write(move |c| {
            Box::pin(async move {
                let deleted = sqlx::query(
                    "DELETE FROM flights WHERE id = $1 \
                     AND status IN ('completed', 'failed', 'cancelled')",
                )
                .bind(id.as_str())
                .execute(&mut *c)
                .await
                .map_err(map_err)?
                .rows_affected();
                if deleted > 0 {
                    return Ok(DeleteOutcome::Deleted);
                }
                let exists = sqlx::query("SELECT status FROM flights WHERE id = $1")
                    .bind(id.as_str())
                    .fetch_optional(&mut *c)
                    .await
                    .map_err(map_err)?
                    .is_some();
                Ok(if exists {
                    DeleteOutcome::NotFinished
                } else {
                    DeleteOutcome::NotFound
                })
            })
        })
        .await
    }

    async fn unfinished_flights(&self) -> Result<Vec<FlightRecord>, StoreError> {
        let rows = sqlx::query(concat!(
            "SELECT ",
            flight_cols!(),
            " FROM flights WHERE status IN ('queued', 'running') ORDER BY seq ASC"
        ))
        .fetch_all(&self.pool)
        .await
        .map_err(map_err)?;
        rows.iter().map(flight_from_row).collect()
    }

    async fn count_by_status(&self) -> Result<Vec<(FlightStatus, i64)>, StoreError> {
        let rows = sqlx::query("SELECT status, COUNT(*) AS n FROM flights GROUP BY status")
            .fetch_all(&self.pool)
            .await
            .map_err(map_err)?;
        let mut counts: Vec<(FlightStatus, i64)> =
            FlightStatus::ALL.iter().map(|s| (*s, 0)).collect();
        for row in &rows {
            let status: String = col(row, "status")?;
            let status = parse_status(&status)?;
            let n: i64 = col(row, "n")?;
            if let Some(entry) = counts.iter_mut().find(|(s, _)| *s == status) {
                entry.1 = n;
            }
        }
        Ok(counts)
    }
}

#[cfg(test)]
mod unit_tests {
    use super::*;

    #[test]
    fn the_plan_insert_for_several_numbers_every_value() {
        assert_eq!(plan_insert_sql(1), PLAN_INSERT);
        let three = plan_insert_sql(3);
        assert!(
            three.ends_with("VALUES ($1, $2, $3, $4), ($5, $6, $7, $8), ($9, $10, $11, $12)"),
            "{three}"
        );
    }

    #[test]
    fn url_forms() {
        let t = parse_target("sqlite::memory:").expect("memory url");
        assert!(t.in_memory);
        let t = parse_target(":memory:").expect("bare memory");
        assert!(t.in_memory);
        let t = parse_target("sqlite://quadflight.db").expect("relative url");
        assert!(!t.in_memory);
        assert_eq!(
            t.options.get_filename(),
            std::path::Path::new("quadflight.db")
        );
        let t = parse_target("sqlite:///abs/path.db").expect("absolute url");
        assert_eq!(
            t.options.get_filename(),
            std::path::Path::new("/abs/path.db")
        );
        let t = parse_target("/tmp/some dir/x?.db").expect("plain path");
        assert!(!t.in_memory);
        assert_eq!(
            t.options.get_filename(),
            std::path::Path::new("/tmp/some dir/x?.db")
        );
        assert!(matches!(parse_target(""), Err(StoreError::InvalidUrl(_))));
        assert!(matches!(
            parse_target("sqlite://"),
            Err(StoreError::InvalidUrl(_))
        ));
        assert!(matches!(
            parse_target("sqlite://x.db?bogus=1"),
            Err(StoreError::InvalidUrl(_))
        ));
    }
}
