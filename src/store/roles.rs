//! The `role_leases` table: a role that exactly one process may play at a time (the campaign
//! driver), held under a renewable lease. Any process may ask for a role; it gets it if nobody
//! holds it or the holder's lease has expired (the holder crashed or was paused), and keeps it by
//! renewing before expiry. The upsert is one statement on both back ends, so two processes asking
//! at once cannot both win.

use super::{Store, StoreError};

impl Store {
    /// Take or renew `role` for `owner` until `lease_ms` from now on the database's clock (as job
    /// leases, [`super::jobs::db_now_sql`]). `true` if `owner` holds it.
    pub async fn hold_role(
        &self,
        role: &str,
        owner: &str,
        lease_ms: i64,
    ) -> Result<bool, StoreError> {
        let now = super::jobs::db_now_sql(self.backend);
        let held: Option<String> = sqlx::query_scalar(&format!(
            "INSERT INTO role_leases (role, owner, expires_at) VALUES ($1, $2, {now} + $3) \
             ON CONFLICT (role) DO UPDATE SET owner = excluded.owner, expires_at = excluded.expires_at \
             WHERE role_leases.owner = excluded.owner OR role_leases.expires_at < {now} \
             RETURNING owner"
        ))
        .bind(role)
        .bind(owner)
        .bind(lease_ms)
        .fetch_optional(&self.pool)
        .await?;
        Ok(held.is_some())
    }

    /// Give `role` up (graceful shutdown), so another process takes it without waiting for the
    /// lease to expire. `false` if `owner` did not hold it.
    pub async fn release_role(&self, role: &str, owner: &str) -> Result<bool, StoreError> {
        let done = sqlx::query("DELETE FROM role_leases WHERE role = $1 AND owner = $2")
            .bind(role)
            .bind(owner)
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected() == 1)
    }

    /// The current holder of `role` and its lease expiry, if any.
    pub async fn role_holder(&self, role: &str) -> Result<Option<(String, i64)>, StoreError> {
        Ok(
            sqlx::query_as("SELECT owner, expires_at FROM role_leases WHERE role = $1")
                .bind(role)
                .fetch_optional(&self.read)
                .await?,
        )
    }
}
