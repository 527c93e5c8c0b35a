//! A stored row as both backends read it back, by column name ([`StoredRow`]): the one
//! trait the dialect's rows (`dialect.rs`) and every reader of rows (`rows.rs`, the
//! queue, the subjects) share.

use chrono::{DateTime, Utc};

use super::{Result, StoreError};

/// A row of either backend, read by column name. Times are the one column type the
/// backends keep differently: RFC 3339 text on SQLite, `TIMESTAMPTZ` on PostgreSQL.
pub trait StoredRow {
    /// A non-null text column.
    fn text(&self, col: &str) -> Result<String>;
    /// A nullable text column.
    fn opt_text(&self, col: &str) -> Result<Option<String>>;
    /// A non-null integer column.
    fn int(&self, col: &str) -> Result<i64>;
    /// A nullable integer column.
    fn opt_int(&self, col: &str) -> Result<Option<i64>>;
    /// A non-null floating-point column.
    fn real(&self, col: &str) -> Result<f64>;
    /// A nullable floating-point column.
    fn opt_real(&self, col: &str) -> Result<Option<f64>>;
    /// A boolean column (an integer 0/1 on SQLite).
    fn flag(&self, col: &str) -> Result<bool>;
    /// A nullable time column.
    fn opt_time(&self, col: &str) -> Result<Option<DateTime<Utc>>>;

    /// A non-null time column.
    fn time(&self, col: &str) -> Result<DateTime<Utc>> {
        self.opt_time(col)?
            .ok_or_else(|| StoreError::Corrupt(format!("{col} is null")))
    }

    /// A non-negative integer column.
    fn count(&self, col: &str) -> Result<u64> {
        let n = self.int(col)?;
        u64::try_from(n).map_err(|_| StoreError::Corrupt(format!("{col} = {n}")))
    }
}

/// Implements the accessors of [`StoredRow`] that decode the same way on a backend's
/// row type; its `opt_time` is the backend's own.
macro_rules! stored_row_accessors {
    () => {
        fn text(&self, col: &str) -> $crate::store::Result<String> {
            Ok(::sqlx::Row::try_get(self, col)?)
        }
        fn opt_text(&self, col: &str) -> $crate::store::Result<Option<String>> {
            Ok(::sqlx::Row::try_get(self, col)?)
        }
        fn int(&self, col: &str) -> $crate::store::Result<i64> {
            Ok(::sqlx::Row::try_get(self, col)?)
        }
        fn opt_int(&self, col: &str) -> $crate::store::Result<Option<i64>> {
            Ok(::sqlx::Row::try_get(self, col)?)
        }
        fn real(&self, col: &str) -> $crate::store::Result<f64> {
            Ok(::sqlx::Row::try_get(self, col)?)
        }
        fn opt_real(&self, col: &str) -> $crate::store::Result<Option<f64>> {
            Ok(::sqlx::Row::try_get(self, col)?)
        }
        fn flag(&self, col: &str) -> $crate::store::Result<bool> {
            Ok(::sqlx::Row::try_get(self, col)?)
        }
    };
}
pub(super) use stored_row_accessors;
