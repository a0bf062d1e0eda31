//! The group-commit writer of the SQLite store.
//!
//! SQLite has one writer at a time. Every write of the store goes through one
//! connection, driven by [`commit_writes`] on a thread of its own; the writes that
//! queue while it is busy share the next transaction and its one fsync. Each caller
//! still returns only once its own write is durable.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

use sqlx::Connection;
use sqlx::sqlite::{Sqlite, SqliteConnection, SqlitePool};

use super::rows::{map_err, map_insert_err};
use crate::store::{StoreError, UnavailableReason};

/// Most writes committed in one transaction.
pub(super) const WRITE_BATCH: usize = 64;

/// How a write that ran in a group is answered once the group's commit is known.
type Answer = Box<dyn FnOnce(Result<(), StoreError>) + Send>;
/// A future borrowing the writer's connection.
pub(super) type WriteFuture<'c, T> =
    Pin<Box<dyn Future<Output = Result<T, StoreError>> + Send + 'c>>;
/// One queued write. It gets the connection, inside the group's transaction, or the
/// error that ended the group before its turn, which it passes on to its caller.
type WriteOp = Box<
    dyn for<'c> FnOnce(Result<&'c mut SqliteConnection, StoreError>) -> WriteFuture<'c, Answer>
        + Send,
>;

/// A plan to insert, in the columns' text form.
pub(super) struct PlanRow {
    pub(super) id: String,
    pub(super) created_at: String,
    pub(super) request: String,
    pub(super) plan: String,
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
pub(super) enum WriterConn {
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

/// The store's handle on its writer: writes are queued here and answered once the
/// group they joined is committed (or has failed).
///
/// Cheap to clone; clones queue to the same writer.
#[derive(Clone)]
pub(super) struct Writer {
    writes: tokio::sync::mpsc::Sender<WriteMsg>,
}

impl Writer {
    /// Start the writer on `conn`, on a thread of its own (see [`spawn_writer`]).
    pub(super) fn start(conn: WriterConn) -> Result<Writer, StoreError> {
        let (writes, queue) = tokio::sync::mpsc::channel(WRITE_BATCH * 4);
        spawn_writer(conn, queue)?;
        Ok(Writer { writes })
    }

    /// Run `f` on the writer in the next group commit and return its result once the
    /// group is durable.
    pub(super) async fn write<T, F>(&self, f: F) -> Result<T, StoreError>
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
    pub(super) async fn write_single<T, F>(&self, f: F) -> Result<T, StoreError>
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

    /// Insert a plan in the next group, together with the group's other plans.
    pub(super) async fn insert_plan(&self, row: PlanRow) -> Result<(), StoreError> {
        let (done, answer) = tokio::sync::oneshot::channel();
        self.queue(WriteMsg::Plan(row, done), answer).await
    }

    /// Put `msg` in the writer's queue and wait for its `answer`; a queue or an answer
    /// that is gone means the store was closed.
    async fn queue<T>(
        &self,
        msg: WriteMsg,
        answer: tokio::sync::oneshot::Receiver<Result<T, StoreError>>,
    ) -> Result<T, StoreError> {
        let closed = || StoreError::unavailable(UnavailableReason::Closed);
        self.writes.send(msg).await.map_err(|_| closed())?;
        answer.await.map_err(|_| closed())?
    }

    /// Stop the writer once the writes queued before this call are answered, and close
    /// its connection.
    pub(super) async fn close(&self) {
        let (ack, acked) = tokio::sync::oneshot::channel();
        if self.writes.send(WriteMsg::Close(ack)).await.is_ok() {
            // an error only means the writer had already stopped
            let _ = acked.await;
        }
    }
}

/// Group commit: every write waiting when the writer is free runs in one transaction,
/// so one fsync serves them all instead of one each. Under load the commit, not the
/// statements, is what limits the writes per second, so sharing it is what lets the
/// store keep up. Each caller still returns only once its write is durable. The group's
/// plans go first, in one statement; then each other write, in a savepoint or as a
/// single statement, so one that fails on its own (a duplicate id) is undone alone; a
/// failure of the database itself (full, read only, I/O) fails the whole group, since
/// SQLite may have rolled it back.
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
/// a hand-off to the connection's thread and back, two wake-ups that cost more of the
/// writer's time than the insert itself, and the writer is the service's serial part.
/// Should the statement fail (a duplicate id, which SQLite undoes by itself), the plans
/// go in one at a time so each gets its own answer. A failure of the database itself
/// fails the group, as for any write.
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
/// service's runtime each of those wake-ups would come from outside the runtime and
/// queue behind every ready HTTP task, so the writer's latency would grow with the HTTP
/// load it has to serve. On its own thread the wake-ups are the kernel's to schedule.
/// It also does not depend on the runtime that opened the store being driven.
fn spawn_writer(
    writer: WriterConn,
    queue: tokio::sync::mpsc::Receiver<WriteMsg>,
) -> Result<(), StoreError> {
    let failed = |e: std::io::Error| StoreError::Writer(Arc::new(e));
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

#[cfg(test)]
mod tests {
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
}
