//! API tokens. Only the SHA-256 of a token is stored; the plain token is shown once, at creation.
//! Roles are ordered `read < submit < admin`: a role grants everything the lower ones do.

use rand::RngCore;
use serde::Serialize;
use sha2::{Digest, Sha256};
use sqlx::Row;

use super::{Store, StoreError, now_ms};

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    Read,
    Submit,
    Admin,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Read => "read",
            Role::Submit => "submit",
            Role::Admin => "admin",
        }
    }
    pub fn parse(s: &str) -> Option<Role> {
        [Role::Read, Role::Submit, Role::Admin]
            .into_iter()
            .find(|r| r.as_str() == s)
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct TokenRow {
    pub id: i64,
    pub name: String,
    pub role: Role,
    pub created_at: i64,
    pub revoked_at: Option<i64>,
}

fn hash_token(token: &str) -> String {
    hex::encode(Sha256::digest(token.as_bytes()))
}

impl Store {
    /// Create a token; returns the plain token (prefix `dmc_`, 256 random bits) and its row.
    pub async fn create_token(
        &self,
        name: &str,
        role: Role,
    ) -> Result<(String, TokenRow), StoreError> {
        let mut bytes = [0u8; 32];
        rand::rngs::OsRng.fill_bytes(&mut bytes);
        let token = format!("dmc_{}", hex::encode(bytes));
        let now = now_ms();
        let id: i64 = sqlx::query_scalar(
            "INSERT INTO api_tokens (name, role, token_hash, created_at) VALUES ($1, $2, $3, $4) RETURNING id",
        )
        .bind(name)
        .bind(role.as_str())
        .bind(hash_token(&token))
        .bind(now)
        .fetch_one(&self.pool)
        .await?;
        Ok((
            token,
            TokenRow {
                id,
                name: name.to_string(),
                role,
                created_at: now,
                revoked_at: None,
            },
        ))
    }

    /// The role of an unrevoked token, if it is one of ours.
    pub async fn token_role(&self, token: &str) -> Result<Option<Role>, StoreError> {
        let role: Option<String> = sqlx::query_scalar(
            "SELECT role FROM api_tokens WHERE token_hash = $1 AND revoked_at IS NULL",
        )
        .bind(hash_token(token))
        .fetch_optional(&self.read)
        .await?;
        Ok(role.and_then(|r| Role::parse(&r)))
    }

    /// Whether any token was ever created (revoked ones included): from then on the API needs
    /// tokens, across restarts — revoking every token locks the API, it never opens it again.
    pub async fn tokens_ever_created(&self) -> Result<bool, StoreError> {
        let n: i64 =
            sqlx::query_scalar("SELECT COUNT(*) FROM (SELECT 1 FROM api_tokens LIMIT 1) t")
                .fetch_one(&self.read)
                .await?;
        Ok(n > 0)
    }

    pub async fn active_token_count(&self) -> Result<i64, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT COUNT(*) FROM api_tokens WHERE revoked_at IS NULL")
                .fetch_one(&self.read)
                .await?,
        )
    }

    pub async fn list_tokens(&self) -> Result<Vec<TokenRow>, StoreError> {
        let rows = sqlx::query(
            "SELECT id, name, role, created_at, revoked_at FROM api_tokens ORDER BY id",
        )
        .fetch_all(&self.read)
        .await?;
        rows.iter()
            .map(|r| {
                let role: String = r.try_get("role")?;
                Ok(TokenRow {
                    id: r.try_get("id")?,
                    name: r.try_get("name")?,
                    role: Role::parse(&role).ok_or(StoreError::BadEnum {
                        column: "api_tokens.role",
                        value: role,
                    })?,
                    created_at: r.try_get("created_at")?,
                    revoked_at: r.try_get("revoked_at")?,
                })
            })
            .collect()
    }

    /// Start a dashboard session for `token` lasting `ttl_ms`: the new session id (256 random
    /// bits; only its hash is stored) and the token's role, or `None` if the token is not an
    /// active one. Expired sessions are dropped on the way.
    pub async fn create_session(
        &self,
        token: &str,
        ttl_ms: i64,
    ) -> Result<Option<(String, Role)>, StoreError> {
        let now = now_ms();
        let row: Option<(i64, String)> = sqlx::query_as(
            "SELECT id, role FROM api_tokens WHERE token_hash = $1 AND revoked_at IS NULL",
        )
        .bind(hash_token(token))
        .fetch_optional(&self.read)
        .await?;
        let Some((token_id, role)) = row else {
            return Ok(None);
        };
        let role = Role::parse(&role).ok_or(StoreError::BadEnum {
            column: "api_tokens.role",
            value: role,
        })?;
        let mut bytes = [0u8; 32];
        rand::rngs::OsRng.fill_bytes(&mut bytes);
        let id = format!("dms_{}", hex::encode(bytes));
        sqlx::query("DELETE FROM sessions WHERE expires_at < $1")
            .bind(now)
            .execute(&self.pool)
            .await?;
        sqlx::query(
            "INSERT INTO sessions (id_hash, token_id, created_at, expires_at) VALUES ($1, $2, $3, $4)",
        )
        .bind(hash_token(&id))
        .bind(token_id)
        .bind(now)
        .bind(now + ttl_ms)
        .execute(&self.pool)
        .await?;
        Ok(Some((id, role)))
    }

    /// The role of a live session: not expired, not ended, its token not revoked.
    pub async fn session_role(&self, session: &str) -> Result<Option<Role>, StoreError> {
        let role: Option<String> = sqlx::query_scalar(
            "SELECT t.role FROM sessions s JOIN api_tokens t ON t.id = s.token_id \
             WHERE s.id_hash = $1 AND s.expires_at > $2 AND t.revoked_at IS NULL",
        )
        .bind(hash_token(session))
        .bind(now_ms())
        .fetch_optional(&self.read)
        .await?;
        Ok(role.and_then(|r| Role::parse(&r)))
    }

    /// End a session (logout); `false` if there was none.
    pub async fn end_session(&self, session: &str) -> Result<bool, StoreError> {
        let done = sqlx::query("DELETE FROM sessions WHERE id_hash = $1")
            .bind(hash_token(session))
            .execute(&self.pool)
            .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Revoke a token by id; `false` if there was no such active token.
    pub async fn revoke_token(&self, id: i64) -> Result<bool, StoreError> {
        let done = sqlx::query(
            "UPDATE api_tokens SET revoked_at = $1 WHERE id = $2 AND revoked_at IS NULL",
        )
        .bind(now_ms())
        .bind(id)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() == 1)
    }
}
