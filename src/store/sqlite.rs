//! The SQLite backend's connections: WAL, foreign keys, a busy timeout, and the pool's
//! care for a file that turns read-only. Its statements are the store's, written once
//! (`dialect.rs` says how they are sent here: `BEGIN IMMEDIATE` for every transaction
//! that writes, since SQLite has one writer, so no check-then-insert can race).
//!
//! A database that turns read-only (its file system remounted, its file's mode changed)
//! and writable again needs no restart: connections SQLite opened read-only are closed
//! instead of pooled, and so are those opened before the last write it refused
//! (`dialect::ReadOnlyRefusals`).

use chrono::{DateTime, Utc};
use std::ffi::c_int;
use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

use sqlx::sqlite::{
    SqliteConnectOptions, SqliteConnection, SqliteJournalMode, SqlitePoolOptions, SqliteRow,
    SqliteSynchronous,
};
use sqlx::{Row, SqlitePool};

use super::dialect::{Db, ReadOnlyRefusals};
use super::rows::StoredRow;
use super::{parse_time, Outage, Result};

/// How long a statement waits for the write lock, and a caller for a free connection,
/// before it gives up with [`Outage::Locked`]. Well under the HTTP request timeout, so
/// that a client held up by a lock gets a 503 that says so, not a 408.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// Makes the database file shrink when plans are deleted: `auto_vacuum = INCREMENTAL`,
/// so that `PRAGMA incremental_vacuum` after a sweep returns freed pages. The mode is
/// stored in the file and can only change through a VACUUM, which runs once, on the
/// first start with this version (a new file is empty then, so it costs nothing).
async fn reclaimable(pool: &SqlitePool) -> Result<()> {
    const INCREMENTAL: i64 = 2;
    let mut conn = pool.acquire().await?;
    let mode: i64 = sqlx::query_scalar("PRAGMA auto_vacuum")
        .fetch_one(&mut *conn)
        .await?;
    if mode != INCREMENTAL {
        sqlx::query("PRAGMA auto_vacuum = INCREMENTAL")
            .execute(&mut *conn)
            .await?;
        sqlx::query("VACUUM").execute(&mut *conn).await?;
    }
    Ok(())
}

/// Opens the SQLite file of `url` with a pool of `max_connections` (WAL lets readers
/// run beside the one writer), and applies the migrations.
pub(super) async fn connect(url: &str, max_connections: u32) -> Result<Db> {
    let options = SqliteConnectOptions::from_str(url)?
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Normal)
        .foreign_keys(true)
        .busy_timeout(BUSY_TIMEOUT);
    let refusals = Arc::new(ReadOnlyRefusals::default());
    let before_acquire = refusals.clone();
    let pool = SqlitePoolOptions::new()
        .max_connections(max_connections)
        .acquire_timeout(BUSY_TIMEOUT)
        .after_connect(|conn, _| Box::pin(keep_wal_files(conn)))
        .before_acquire(move |_, meta| {
            let fresh = before_acquire.opened_since_last(meta);
            Box::pin(async move { Ok(fresh) })
        })
        .after_release(|conn, _| Box::pin(still_usable(conn)))
        .connect_with(options)
        .await?;
    sqlx::migrate!("./migrations/sqlite").run(&pool).await?;
    reclaimable(&pool).await?;
    // The migrations' pages go into the file and the WAL starts empty: on a fresh file
    // they are 0.7 MB of WAL that would otherwise stay until the WAL next reaches its
    // checkpoint size (4 MB), on a small or nearly full disk space the plans need. Best
    // effort: a read-only file system (still served, for reads) or a full disk cannot.
    if let Err(e) = sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
        .execute(&pool)
        .await
    {
        tracing::warn!(error = %e, "the WAL could not be folded into the file at start");
    }
    Ok(Db::Sqlite(pool, refusals))
}

/// Keeps the `-wal` and `-shm` files when the last connection closes (SQLite deletes
/// them by default), so that the database can still be opened, and read, on a file
/// system that has turned read-only: SQLite cannot open a WAL database there without
/// them. sqlx closes idle connections after 10 minutes, so without this an idle service
/// would lose them too.
async fn keep_wal_files(conn: &mut SqliteConnection) -> std::result::Result<(), sqlx::Error> {
    let mut handle = conn.lock_handle().await?;
    let mut on: c_int = 1;
    // SAFETY: `lock_handle` keeps sqlx's worker thread off the connection while
    // `handle` lives, so the pointer is valid and used by this thread alone; the name
    // is NUL-terminated, and SQLITE_FCNTL_PERSIST_WAL reads and writes the one `c_int`
    // it is given, which outlives the call.
    let rc = unsafe {
        libsqlite3_sys::sqlite3_file_control(
            handle.as_raw_handle().as_ptr(),
            c"main".as_ptr(),
            libsqlite3_sys::SQLITE_FCNTL_PERSIST_WAL,
            (&raw mut on).cast(),
        )
    };
    // SQLITE_NOTFOUND for an in-memory database, which has no files to keep.
    if !matches!(
        rc,
        libsqlite3_sys::SQLITE_OK | libsqlite3_sys::SQLITE_NOTFOUND
    ) {
        tracing::warn!(rc, "SQLite would not keep the -wal and -shm files");
    }
    Ok(())
}

/// Whether a connection going back to the pool can serve the next caller.
///
/// - After SQLITE_FULL or SQLITE_IOERR, SQLite rolls the transaction back itself; the
///   ROLLBACK sqlx then sends fails, and sqlx would count the connection as inside a
///   transaction for good, so that every later `BEGIN` on it fails.
/// - SQLite opens the database file read-only, silently, when it cannot be opened for
///   writing (a read-only file system or file), and keeps it so after that clears.
///
/// Such a connection is closed, and the pool opens a new one when it needs one; while
/// the database stays read-only, each request opens its own.
async fn still_usable(conn: &mut SqliteConnection) -> std::result::Result<bool, sqlx::Error> {
    use sqlx::Connection;
    // The ping queues behind the ROLLBACK a dropped transaction sent, so the depth
    // read after it is the one that ROLLBACK left.
    conn.ping().await?;
    if conn.is_in_transaction() {
        return Ok(false);
    }
    let mut handle = conn.lock_handle().await?;
    // SAFETY: as in `keep_wal_files`; `sqlite3_db_readonly` only reads the connection's
    // state (1 read-only, 0 writable, -1 no database of that name).
    let read_only = unsafe {
        libsqlite3_sys::sqlite3_db_readonly(handle.as_raw_handle().as_ptr(), c"main".as_ptr())
    };
    Ok(read_only != 1)
}

/// The outage a SQLite result code reports, if it is one: SQLITE_BUSY and
/// SQLITE_LOCKED (past the busy timeout), SQLITE_READONLY, SQLITE_FULL, SQLITE_IOERR
/// and SQLITE_CANTOPEN, by their primary result code
/// (<https://sqlite.org/rescode.html>).
pub(super) fn outage(code: i32) -> Option<Outage> {
    // Extended result codes keep the primary code in the low byte.
    match code & 0xff {
        5 | 6 => Some(Outage::Locked), // SQLITE_BUSY, SQLITE_LOCKED
        8 => Some(Outage::ReadOnly),   // SQLITE_READONLY
        13 => Some(Outage::DiskFull),  // SQLITE_FULL
        10 | 14 => Some(Outage::Io),   // SQLITE_IOERR, SQLITE_CANTOPEN
        _ => None,
    }
}

impl StoredRow for SqliteRow {
    super::columns::stored_row_accessors!();

    fn opt_time(&self, col: &str) -> Result<Option<DateTime<Utc>>> {
        self.try_get::<Option<String>, _>(col)?
            .map(|t| parse_time(&t))
            .transpose()
    }
}
