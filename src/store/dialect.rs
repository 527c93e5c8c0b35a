//! The one part of the store that differs between the backends: how a statement is
//! sent. Every store operation is written once, against [`Db`] and [`Tx`], in SQL both
//! backends understand, with `?` placeholders; this file holds what is left:
//!
//! - **placeholders**: `?` (and `?N`) as written, on SQLite; numbered `$N` on PostgreSQL;
//! - **time encoding**: a [`Arg::Time`] is RFC 3339 text with microseconds on SQLite,
//!   a `TIMESTAMPTZ` on PostgreSQL (rows read back the same way, `StoredRow::opt_time`);
//! - **transaction start**: `BEGIN IMMEDIATE` on SQLite, whose one writer then
//!   serialises every read-then-write; a plain `BEGIN` on PostgreSQL, with an advisory
//!   lock for enqueues, row locks ([`Tx::lock`]) and a snapshot for reads;
//! - **row locks** (`FOR UPDATE`, `SKIP LOCKED`), which SQLite has no need of;
//! - **NOTIFY**, which wakes the other replicas of a PostgreSQL database (SQLite has
//!   one process, which wakes its own workers);
//! - **refused writes**: SQLite's read-only refusals are noted, so that the pool
//!   replaces connections that would go on refusing (`sqlite.rs`).

use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

use chrono::{DateTime, Utc};
use sqlx::pool::PoolConnectionMetadata;
use sqlx::postgres::{PgArguments, PgRow};
use sqlx::sqlite::{SqliteArguments, SqliteRow};
use sqlx::{PgPool, Postgres, Sqlite, SqlitePool, Transaction};

use super::columns::StoredRow;
use super::{time_text, Result, StoreError};

/// Channels a PostgreSQL commit notifies; on SQLite a notification is nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Channel {
    /// A job was queued (a new plan, a retry, a requeued lease).
    Queued,
    /// A plan ended, was cancelled or was deleted; the payload is its id.
    Finished,
}

impl Channel {
    /// The PostgreSQL channel name.
    pub(super) fn name(self) -> &'static str {
        match self {
            Channel::Queued => "amr_planner_queued",
            Channel::Finished => "amr_planner_finished",
        }
    }
}

/// Key of the transaction-scoped advisory lock that serialises enqueues on PostgreSQL
/// (the ASCII of "amrplan" as a number; any constant no other application on the
/// database uses), so that a queue-capacity check and its insert are one step across
/// replicas (two concurrent `COUNT`s under READ COMMITTED would both see room).
const ENQUEUE_LOCK: i64 = 0x0061_6d72_706c_616e;

/// A value bound to a `?` of a statement.
#[derive(Debug, Clone, Copy)]
pub enum Arg<'a> {
    /// Text, or NULL.
    Text(Option<&'a str>),
    /// An integer, or NULL.
    Int(Option<i64>),
    /// A floating-point number, or NULL.
    Real(Option<f64>),
    /// A boolean (an integer 0/1 on SQLite).
    Bool(bool),
    /// A time, or NULL, in each backend's encoding.
    Time(Option<DateTime<Utc>>),
}

impl<'a> From<&'a str> for Arg<'a> {
    fn from(v: &'a str) -> Self {
        Arg::Text(Some(v))
    }
}
impl<'a> From<&'a String> for Arg<'a> {
    fn from(v: &'a String) -> Self {
        Arg::Text(Some(v))
    }
}
impl<'a> From<Option<&'a str>> for Arg<'a> {
    fn from(v: Option<&'a str>) -> Self {
        Arg::Text(v)
    }
}
impl<'a> From<&'a Option<String>> for Arg<'a> {
    fn from(v: &'a Option<String>) -> Self {
        Arg::Text(v.as_deref())
    }
}
impl From<i64> for Arg<'_> {
    fn from(v: i64) -> Self {
        Arg::Int(Some(v))
    }
}
impl From<Option<i64>> for Arg<'_> {
    fn from(v: Option<i64>) -> Self {
        Arg::Int(v)
    }
}
impl From<f64> for Arg<'_> {
    fn from(v: f64) -> Self {
        Arg::Real(Some(v))
    }
}
impl From<Option<f64>> for Arg<'_> {
    fn from(v: Option<f64>) -> Self {
        Arg::Real(v)
    }
}
impl From<bool> for Arg<'_> {
    fn from(v: bool) -> Self {
        Arg::Bool(v)
    }
}
impl From<DateTime<Utc>> for Arg<'_> {
    fn from(v: DateTime<Utc>) -> Self {
        Arg::Time(Some(v))
    }
}
impl From<Option<DateTime<Utc>>> for Arg<'_> {
    fn from(v: Option<DateTime<Utc>>) -> Self {
        Arg::Time(v)
    }
}

/// The arguments of a statement, in the order of its `?`s: `args![id, now]`.
macro_rules! args {
    ($($value:expr),* $(,)?) => {
        &[$($crate::store::dialect::Arg::from($value)),*][..]
    };
}
pub(super) use args;

fn bind_sqlite<'q>(
    sql: &'q str,
    args: &[Arg<'q>],
) -> sqlx::query::Query<'q, Sqlite, SqliteArguments<'q>> {
    args.iter().fold(sqlx::query(sql), |q, arg| match *arg {
        Arg::Text(v) => q.bind(v),
        Arg::Int(v) => q.bind(v),
        Arg::Real(v) => q.bind(v),
        Arg::Bool(v) => q.bind(v),
        Arg::Time(v) => q.bind(v.map(time_text)),
    })
}

fn bind_postgres<'q>(
    sql: &'q str,
    args: &[Arg<'q>],
) -> sqlx::query::Query<'q, Postgres, PgArguments> {
    args.iter().fold(sqlx::query(sql), |q, arg| match *arg {
        Arg::Text(v) => q.bind(v),
        Arg::Int(v) => q.bind(v),
        Arg::Real(v) => q.bind(v),
        Arg::Bool(v) => q.bind(v),
        Arg::Time(v) => q.bind(v),
    })
}

/// `sql` with PostgreSQL's placeholders: each `?N` becomes `$N`, and each bare `?` the
/// next number. The store's statements have no `?` inside a string literal.
pub(super) fn numbered(sql: &str) -> String {
    let mut out = String::with_capacity(sql.len() + 16);
    let mut next = 0;
    let mut chars = sql.chars().peekable();
    while let Some(c) = chars.next() {
        if c != '?' {
            out.push(c);
            continue;
        }
        out.push('$');
        if chars.peek().is_some_and(char::is_ascii_digit) {
            while let Some(d) = chars.next_if(char::is_ascii_digit) {
                out.push(d);
            }
        } else {
            next += 1;
            out.push_str(&next.to_string());
        }
    }
    out
}

/// A row of either backend.
pub enum Row {
    /// A SQLite row.
    Sqlite(SqliteRow),
    /// A PostgreSQL row.
    Postgres(PgRow),
}

impl StoredRow for Row {
    fn text(&self, col: &str) -> Result<String> {
        match self {
            Row::Sqlite(r) => r.text(col),
            Row::Postgres(r) => r.text(col),
        }
    }
    fn opt_text(&self, col: &str) -> Result<Option<String>> {
        match self {
            Row::Sqlite(r) => r.opt_text(col),
            Row::Postgres(r) => r.opt_text(col),
        }
    }
    fn int(&self, col: &str) -> Result<i64> {
        match self {
            Row::Sqlite(r) => r.int(col),
            Row::Postgres(r) => r.int(col),
        }
    }
    fn opt_int(&self, col: &str) -> Result<Option<i64>> {
        match self {
            Row::Sqlite(r) => r.opt_int(col),
            Row::Postgres(r) => r.opt_int(col),
        }
    }
    fn real(&self, col: &str) -> Result<f64> {
        match self {
            Row::Sqlite(r) => r.real(col),
            Row::Postgres(r) => r.real(col),
        }
    }
    fn opt_real(&self, col: &str) -> Result<Option<f64>> {
        match self {
            Row::Sqlite(r) => r.opt_real(col),
            Row::Postgres(r) => r.opt_real(col),
        }
    }
    fn flag(&self, col: &str) -> Result<bool> {
        match self {
            Row::Sqlite(r) => r.flag(col),
            Row::Postgres(r) => r.flag(col),
        }
    }
    fn opt_time(&self, col: &str) -> Result<Option<DateTime<Utc>>> {
        match self {
            Row::Sqlite(r) => r.opt_time(col),
            Row::Postgres(r) => r.opt_time(col),
        }
    }
}

/// The connections of one database, of either backend.
#[derive(Debug, Clone)]
pub(super) enum Db {
    /// A SQLite file, and the record of the writes it refused as read-only.
    Sqlite(SqlitePool, Arc<ReadOnlyRefusals>),
    /// A PostgreSQL database.
    Postgres(PgPool),
}

/// A transaction of either backend. Dropped without [`Tx::commit`], it rolls back.
#[derive(Debug)]
pub enum Tx {
    /// On SQLite.
    Sqlite(Transaction<'static, Sqlite>, Arc<ReadOnlyRefusals>),
    /// On PostgreSQL.
    Postgres(Transaction<'static, Postgres>),
}

/// The error of a statement on SQLite, noted if SQLite refused it as read-only.
fn sqlite_error(refusals: &ReadOnlyRefusals, e: sqlx::Error) -> StoreError {
    let e = StoreError::from(e);
    if let StoreError::Unavailable {
        outage: super::Outage::ReadOnly,
        ..
    } = e
    {
        refusals.note();
    }
    e
}

/// Runs one statement of `$sql` with `$args` on `$exec` (a pool or a transaction of
/// either backend), fetching with `$fetch`.
macro_rules! run {
    (pg $pg:expr, $sql:expr, $args:expr, $fetch:ident) => {{
        let sql = numbered($sql);
        bind_postgres(&sql, $args)
            .$fetch($pg)
            .await
            .map_err(StoreError::from)
    }};
    ($sqlite:expr, $refusals:expr, $sql:expr, $args:expr, $fetch:ident) => {
        bind_sqlite($sql, $args)
            .$fetch($sqlite)
            .await
            .map_err(|e| sqlite_error($refusals, e))
    };
}

impl Db {
    /// Starts a transaction that will write: `BEGIN IMMEDIATE` on SQLite takes the
    /// write lock now, so that nothing read in it can change before it writes.
    pub(super) async fn begin_write(&self) -> Result<Tx> {
        match self {
            Db::Sqlite(pool, refusals) => pool
                .begin_with("BEGIN IMMEDIATE")
                .await
                .map(|tx| Tx::Sqlite(tx, refusals.clone()))
                .map_err(|e| sqlite_error(refusals, e)),
            Db::Postgres(pool) => Ok(Tx::Postgres(pool.begin().await?)),
        }
    }

    /// Starts a transaction that enqueues: as [`Db::begin_write`], and on PostgreSQL
    /// with the advisory lock that makes the capacity check and the insert one step
    /// across replicas (held to the commit).
    pub(super) async fn begin_enqueue(&self) -> Result<Tx> {
        let mut tx = self.begin_write().await?;
        if let Tx::Postgres(pg) = &mut tx {
            sqlx::query("SELECT pg_advisory_xact_lock($1)")
                .bind(ENQUEUE_LOCK)
                .execute(&mut **pg)
                .await?;
        }
        Ok(tx)
    }

    /// Starts a read-only transaction: one snapshot for every read in it, so that a
    /// delete between two reads cannot leave half a plan.
    pub(super) async fn begin_read(&self) -> Result<Tx> {
        match self {
            // Deferred: in WAL mode the snapshot starts at the first read.
            Db::Sqlite(pool, refusals) => pool
                .begin_with("BEGIN")
                .await
                .map(|tx| Tx::Sqlite(tx, refusals.clone()))
                .map_err(|e| sqlite_error(refusals, e)),
            Db::Postgres(pool) => Ok(Tx::Postgres(
                pool.begin_with("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY")
                    .await?,
            )),
        }
    }

    /// Runs a statement on its own; returns the rows it changed.
    pub(super) async fn execute(&self, sql: &str, args: &[Arg<'_>]) -> Result<u64> {
        match self {
            Db::Sqlite(pool, refusals) => {
                Ok(run!(pool, refusals, sql, args, execute)?.rows_affected())
            }
            Db::Postgres(pool) => Ok(run!(pg pool, sql, args, execute)?.rows_affected()),
        }
    }

    /// Runs a statement on its own; returns its first row, if any.
    pub(super) async fn fetch_optional(&self, sql: &str, args: &[Arg<'_>]) -> Result<Option<Row>> {
        match self {
            Db::Sqlite(pool, refusals) => {
                Ok(run!(pool, refusals, sql, args, fetch_optional)?.map(Row::Sqlite))
            }
            Db::Postgres(pool) => Ok(run!(pg pool, sql, args, fetch_optional)?.map(Row::Postgres)),
        }
    }

    /// Runs a statement on its own; returns its rows.
    pub(super) async fn fetch_all(&self, sql: &str, args: &[Arg<'_>]) -> Result<Vec<Row>> {
        match self {
            Db::Sqlite(pool, refusals) => Ok(run!(pool, refusals, sql, args, fetch_all)?
                .into_iter()
                .map(Row::Sqlite)
                .collect()),
            Db::Postgres(pool) => Ok(run!(pg pool, sql, args, fetch_all)?
                .into_iter()
                .map(Row::Postgres)
                .collect()),
        }
    }

    /// `clause` (a row lock) on PostgreSQL, nothing on SQLite, as [`Tx::lock`]: for a
    /// statement that locks and writes on its own.
    pub(super) fn lock(&self, clause: &'static str) -> &'static str {
        match self {
            Db::Sqlite(..) => "",
            Db::Postgres(_) => clause,
        }
    }

    /// Gives the space of deleted rows back to the file system, where the backend can:
    /// an incremental vacuum on SQLite. PostgreSQL's autovacuum makes the space
    /// reusable, and a `VACUUM FULL` that gave it back would lock the tables.
    pub(super) async fn reclaim_space(&self) -> Result<()> {
        if let Db::Sqlite(..) = self {
            self.execute("PRAGMA incremental_vacuum", &[]).await?;
        }
        Ok(())
    }
}

impl Tx {
    /// Runs a statement in the transaction; returns the rows it changed.
    pub async fn execute(&mut self, sql: &str, args: &[Arg<'_>]) -> Result<u64> {
        match self {
            Tx::Sqlite(tx, refusals) => {
                Ok(run!(&mut **tx, refusals, sql, args, execute)?.rows_affected())
            }
            Tx::Postgres(tx) => Ok(run!(pg &mut **tx, sql, args, execute)?.rows_affected()),
        }
    }

    /// Runs a statement in the transaction; returns its first row, if any.
    pub async fn fetch_optional(&mut self, sql: &str, args: &[Arg<'_>]) -> Result<Option<Row>> {
        match self {
            Tx::Sqlite(tx, refusals) => {
                Ok(run!(&mut **tx, refusals, sql, args, fetch_optional)?.map(Row::Sqlite))
            }
            Tx::Postgres(tx) => {
                Ok(run!(pg &mut **tx, sql, args, fetch_optional)?.map(Row::Postgres))
            }
        }
    }

    /// Runs a statement in the transaction; returns its one row (an error if none).
    pub async fn fetch_one(&mut self, sql: &str, args: &[Arg<'_>]) -> Result<Row> {
        match self {
            Tx::Sqlite(tx, refusals) => Ok(Row::Sqlite(run!(
                &mut **tx, refusals, sql, args, fetch_one
            )?)),
            Tx::Postgres(tx) => Ok(Row::Postgres(run!(pg &mut **tx, sql, args, fetch_one)?)),
        }
    }

    /// Runs a statement in the transaction; returns its rows.
    pub async fn fetch_all(&mut self, sql: &str, args: &[Arg<'_>]) -> Result<Vec<Row>> {
        match self {
            Tx::Sqlite(tx, refusals) => Ok(run!(&mut **tx, refusals, sql, args, fetch_all)?
                .into_iter()
                .map(Row::Sqlite)
                .collect()),
            Tx::Postgres(tx) => Ok(run!(pg &mut **tx, sql, args, fetch_all)?
                .into_iter()
                .map(Row::Postgres)
                .collect()),
        }
    }

    /// `clause` (a row lock: `FOR UPDATE`, `FOR UPDATE SKIP LOCKED`, …) on PostgreSQL;
    /// nothing on SQLite, whose transactions that write hold the one write lock
    /// already.
    pub(super) fn lock(&self, clause: &'static str) -> &'static str {
        match self {
            Tx::Sqlite(..) => "",
            Tx::Postgres(_) => clause,
        }
    }

    /// Sends `payload` on `channel` to the other replicas when the transaction
    /// commits (NOTIFY is delivered at commit, so a woken worker finds the job).
    /// Nothing on SQLite.
    pub(super) async fn notify(&mut self, channel: Channel, payload: &str) -> Result<()> {
        if let Tx::Postgres(tx) = self {
            sqlx::query("SELECT pg_notify($1, $2)")
                .bind(channel.name())
                .bind(payload)
                .execute(&mut **tx)
                .await?;
        }
        Ok(())
    }

    /// [`Tx::notify`] of each of `payloads`, in one statement.
    pub(super) async fn notify_all(&mut self, channel: Channel, payloads: &[String]) -> Result<()> {
        if let Tx::Postgres(tx) = self {
            if !payloads.is_empty() {
                sqlx::query("SELECT pg_notify($1, p) FROM unnest($2::text[]) AS p")
                    .bind(channel.name())
                    .bind(payloads)
                    .execute(&mut **tx)
                    .await?;
            }
        }
        Ok(())
    }

    /// Commits.
    pub async fn commit(self) -> Result<()> {
        match self {
            Tx::Sqlite(tx, refusals) => tx.commit().await.map_err(|e| sqlite_error(&refusals, e)),
            Tx::Postgres(tx) => Ok(tx.commit().await?),
        }
    }

    /// Rolls back.
    pub async fn rollback(self) -> Result<()> {
        match self {
            Tx::Sqlite(tx, _) => Ok(tx.rollback().await?),
            Tx::Postgres(tx) => Ok(tx.rollback().await?),
        }
    }
}

/// The `(?, ?, …), (?, ?, …)` of a multi-row `VALUES` of `rows` rows of `cols` columns.
pub(super) fn values(rows: usize, cols: usize) -> String {
    let row = format!("({})", vec!["?"; cols].join(", "));
    vec![row; rows].join(", ")
}

/// When SQLite last refused a write as read-only.
///
/// A connection SQLite opened while the database could not be written keeps that state
/// for its life, even once the file is writable again. `sqlite.rs`'s `still_usable` catches the
/// connections whose database file was opened read-only, but not all of them: SQLite
/// shares one mapping of the `-shm` file among all the connections of a process to the
/// same file, so a connection opened after the file system turned writable again, while
/// an older read-only one was still open, can get a writable database file and a
/// read-only `-shm`, and have every write refused although `sqlite3_db_readonly` says 0.
/// So any connection opened before the last refusal is closed before it is handed out.
#[derive(Debug, Default)]
pub struct ReadOnlyRefusals {
    last: Mutex<Option<Instant>>,
}

impl ReadOnlyRefusals {
    /// Notes a refusal now.
    pub(super) fn note(&self) {
        *self.last.lock().unwrap_or_else(PoisonError::into_inner) = Some(Instant::now());
    }

    /// Whether the connection was opened after the last refusal (or there was none).
    pub(super) fn opened_since_last(&self, meta: PoolConnectionMetadata) -> bool {
        let last = *self.last.lock().unwrap_or_else(PoisonError::into_inner);
        last.is_none_or(|refused| meta.age < refused.elapsed())
    }
}

#[cfg(test)]
mod tests {
    use super::{numbered, values};

    #[test]
    fn placeholders_are_numbered_for_postgres() {
        assert_eq!(
            numbered("UPDATE t SET a = ?, b = ? WHERE c = ?"),
            "UPDATE t SET a = $1, b = $2 WHERE c = $3"
        );
        assert_eq!(
            numbered("WHERE (?1 IS NULL OR s = ?1) AND id < ?2 LIMIT ?3"),
            "WHERE ($1 IS NULL OR s = $1) AND id < $2 LIMIT $3"
        );
        assert_eq!(numbered("SELECT 1"), "SELECT 1");
    }

    #[test]
    fn values_has_a_placeholder_per_cell() {
        assert_eq!(values(2, 3), "(?, ?, ?), (?, ?, ?)");
        assert_eq!(values(1, 1), "(?)");
    }
}
