//! Versioned parameter sets with lineage (`parent_id`: e.g. a campaign's calibrated set → the gap
//! analysis's extended set) and measurements (the lab values campaigns and gap analysis target).

use serde::Serialize;
use serde_json::Value;
use sqlx::Row;
use sqlx::any::AnyRow;

use super::{Store, StoreError, now_ms, parse_json};

#[derive(Debug, Clone)]
pub struct NewParameterSet {
    pub name: String,
    pub parent_id: Option<i64>,
    /// Who made it: `campaign`, `gap`, `manual`.
    pub source: String,
    pub campaign_id: Option<String>,
    pub params: Value,
    pub note: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ParameterSetRow {
    pub id: i64,
    pub name: String,
    /// 1 for the first set of a name, then +1 per new set of that name.
    pub version: i64,
    pub parent_id: Option<i64>,
    pub source: String,
    pub campaign_id: Option<String>,
    pub params: Value,
    pub note: Option<String>,
    pub created_at: i64,
}

#[derive(Debug, Clone)]
pub struct NewMeasurement {
    pub experiment: String,
    pub quantity: String,
    pub value: f64,
    pub unit: String,
    pub sd: Option<f64>,
    pub n: Option<i64>,
    pub condition: Value,
    pub source: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct MeasurementRow {
    pub id: i64,
    pub experiment: String,
    pub quantity: String,
    pub value: f64,
    pub unit: String,
    pub sd: Option<f64>,
    pub n: Option<i64>,
    pub condition: Value,
    pub source: Option<String>,
    pub created_at: i64,
}

fn set_from_row(row: &AnyRow) -> Result<ParameterSetRow, StoreError> {
    let params: String = row.try_get("params")?;
    Ok(ParameterSetRow {
        id: row.try_get("id")?,
        name: row.try_get("name")?,
        version: row.try_get("version")?,
        parent_id: row.try_get("parent_id")?,
        source: row.try_get("source")?,
        campaign_id: row.try_get("campaign_id")?,
        params: parse_json("parameter_sets.params", &params)?,
        note: row.try_get("note")?,
        created_at: row.try_get("created_at")?,
    })
}

pub(super) async fn insert_parameter_set_in(
    conn: &mut sqlx::AnyConnection,
    backend: super::Backend,
    p: &NewParameterSet,
    now: i64,
) -> Result<i64, StoreError> {
    // The next version number is read and inserted in one statement; on PostgreSQL two
    // transactions could still read the same MAX, so they serialise on the set's name first.
    super::lock_in_tx(conn, backend, "parameter_set", &p.name).await?;
    let id: i64 = sqlx::query_scalar(
        "INSERT INTO parameter_sets (name, version, parent_id, source, campaign_id, params, note, created_at) \
         VALUES ($1, (SELECT COALESCE(MAX(version), 0) + 1 FROM parameter_sets WHERE name = $2), $3, $4, $5, $6, $7, $8) \
         RETURNING id",
    )
    .bind(&p.name)
    .bind(&p.name)
    .bind(p.parent_id)
    .bind(&p.source)
    .bind(&p.campaign_id)
    .bind(p.params.to_string())
    .bind(&p.note)
    .bind(now)
    .fetch_one(&mut *conn)
    .await?;
    Ok(id)
}

impl Store {
    /// Store a new version of a parameter set. A `parent_id` that does not exist is refused by the
    /// foreign key (reported as a database error).
    pub async fn insert_parameter_set(
        &self,
        p: &NewParameterSet,
    ) -> Result<ParameterSetRow, StoreError> {
        let mut tx = self.begin_write().await?;
        let id = insert_parameter_set_in(&mut tx, self.backend, p, now_ms()).await?;
        let row = sqlx::query("SELECT * FROM parameter_sets WHERE id = $1")
            .bind(id)
            .fetch_one(&mut *tx)
            .await?;
        tx.commit().await?;
        set_from_row(&row)
    }

    pub async fn parameter_set(&self, id: i64) -> Result<Option<ParameterSetRow>, StoreError> {
        let row = sqlx::query("SELECT * FROM parameter_sets WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.read)
            .await?;
        row.as_ref().map(set_from_row).transpose()
    }

    /// The newest version of the set called `name`.
    pub async fn latest_parameter_set(
        &self,
        name: &str,
    ) -> Result<Option<ParameterSetRow>, StoreError> {
        let row = sqlx::query(
            "SELECT * FROM parameter_sets WHERE name = $1 ORDER BY version DESC LIMIT 1",
        )
        .bind(name)
        .fetch_optional(&self.read)
        .await?;
        row.as_ref().map(set_from_row).transpose()
    }

    pub async fn list_parameter_sets(
        &self,
        name: Option<&str>,
    ) -> Result<Vec<ParameterSetRow>, StoreError> {
        let rows = sqlx::query(
            "SELECT * FROM parameter_sets WHERE ($1 IS NULL OR name = $2) ORDER BY name, version",
        )
        .bind(name)
        .bind(name)
        .fetch_all(&self.read)
        .await?;
        rows.iter().map(set_from_row).collect()
    }

    /// The chain of ancestors of a set, the set itself first.
    pub async fn lineage(&self, id: i64) -> Result<Vec<ParameterSetRow>, StoreError> {
        let rows = sqlx::query(
            "WITH RECURSIVE chain(id, depth) AS (SELECT $1, 0 UNION ALL \
             SELECT p.parent_id, chain.depth + 1 FROM parameter_sets p JOIN chain ON p.id = chain.id \
             WHERE p.parent_id IS NOT NULL AND chain.depth < 1000) \
             SELECT s.* FROM chain JOIN parameter_sets s ON s.id = chain.id ORDER BY chain.depth",
        )
        .bind(id)
        .fetch_all(&self.read)
        .await?;
        rows.iter().map(set_from_row).collect()
    }

    pub async fn insert_measurements(&self, ms: &[NewMeasurement]) -> Result<Vec<i64>, StoreError> {
        let mut tx = self.begin_write().await?;
        let now = now_ms();
        let mut ids = Vec::with_capacity(ms.len());
        for m in ms {
            let id: i64 = sqlx::query_scalar(
                "INSERT INTO measurements (experiment, quantity, value, unit, sd, n, condition, source, created_at) \
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9) RETURNING id",
            )
            .bind(&m.experiment)
            .bind(&m.quantity)
            .bind(m.value)
            .bind(&m.unit)
            .bind(m.sd)
            .bind(m.n)
            .bind(m.condition.to_string())
            .bind(&m.source)
            .bind(now)
            .fetch_one(&mut *tx)
            .await?;
            ids.push(id);
        }
        tx.commit().await?;
        Ok(ids)
    }

    pub async fn list_measurements(
        &self,
        experiment: Option<&str>,
        quantity: Option<&str>,
    ) -> Result<Vec<MeasurementRow>, StoreError> {
        let rows = sqlx::query(
            "SELECT * FROM measurements WHERE ($1 IS NULL OR experiment = $2) AND ($3 IS NULL OR quantity = $4) ORDER BY id",
        )
        .bind(experiment)
        .bind(experiment)
        .bind(quantity)
        .bind(quantity)
        .fetch_all(&self.read)
        .await?;
        rows.iter()
            .map(|row| {
                let condition: String = row.try_get("condition")?;
                Ok(MeasurementRow {
                    id: row.try_get("id")?,
                    experiment: row.try_get("experiment")?,
                    quantity: row.try_get("quantity")?,
                    value: row.try_get("value")?,
                    unit: row.try_get("unit")?,
                    sd: row.try_get("sd")?,
                    n: row.try_get("n")?,
                    condition: parse_json("measurements.condition", &condition)?,
                    source: row.try_get("source")?,
                    created_at: row.try_get("created_at")?,
                })
            })
            .collect()
    }
}
