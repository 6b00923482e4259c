//! [`ReadStore`] on SQLite: the queries of the sibling modules, each on a
//! connection of the reader pool, so that no read waits for the writer.

use std::collections::HashMap;

use futures_util::future::BoxFuture;

use super::{
    SqliteStore, StoreError, begin_read, counts_for_object, export_page, get_selection,
    last_outcome_id, list_outcomes, list_selections, objects_with_experience, outcome_histogram,
    pair_counts_for_group, robot_activity, states_for_group,
};
use crate::store::{
    BucketCounts, ByLineage, ExportFilter, ExportRow, GroupKey, GroupSnapshot, HistogramQuery,
    ObjectKey, OutcomeFilter, OutcomeRecord, PairCounts, PairFilter, ReadStore, RobotActivity,
    RobotPage, SelectionFilter, SelectionRecord,
};

impl ReadStore for SqliteStore {
    fn list_selections(
        &self,
        filter: SelectionFilter,
    ) -> BoxFuture<'_, Result<Vec<SelectionRecord>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            list_selections(&mut conn, &filter).await
        })
    }

    fn get_selection(&self, id: i64) -> BoxFuture<'_, Result<Option<SelectionRecord>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            get_selection(&mut conn, id).await
        })
    }

    fn list_outcomes(
        &self,
        filter: OutcomeFilter,
    ) -> BoxFuture<'_, Result<Vec<OutcomeRecord>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            list_outcomes(&mut conn, &filter).await
        })
    }

    fn outcome_histogram(
        &self,
        query: HistogramQuery,
    ) -> BoxFuture<'_, Result<Vec<BucketCounts>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            outcome_histogram(&mut conn, &query).await
        })
    }

    fn selections_per_action(&self) -> BoxFuture<'_, Result<Vec<(String, i64)>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            super::reports::selections_per_action(&mut conn).await
        })
    }

    fn robot_activity(
        &self,
        page: RobotPage,
    ) -> BoxFuture<'_, Result<Vec<RobotActivity>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            robot_activity(&mut conn, &page).await
        })
    }

    fn group_snapshots(
        &self,
        groups: Vec<GroupKey>,
    ) -> BoxFuture<'_, Result<Vec<GroupSnapshot>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            // A WAL read transaction: every query below sees one snapshot.
            let mut tx = begin_read(&mut conn).await?;
            let mut out = Vec::with_capacity(groups.len());
            for g in &groups {
                let counts = pair_counts_for_group(&mut tx, &g.action, &g.mode).await?;
                let states = states_for_group(&mut tx, &g.action, &g.mode).await?;
                out.push(GroupSnapshot { counts, states });
            }
            tx.commit().await?;
            Ok(out)
        })
    }

    fn counts_for_object(
        &self,
        key: ObjectKey,
    ) -> BoxFuture<'_, Result<HashMap<String, ByLineage>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            counts_for_object(&mut conn, &key.action, &key.mode, &key.object_class).await
        })
    }

    fn objects_with_experience(
        &self,
        group: GroupKey,
    ) -> BoxFuture<'_, Result<Vec<String>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            objects_with_experience(&mut conn, &group.action, &group.mode).await
        })
    }

    fn export_page(
        &self,
        filter: ExportFilter,
        after_id: i64,
        limit: i64,
    ) -> BoxFuture<'_, Result<Vec<ExportRow>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            export_page(&mut conn, &filter, after_id, limit).await
        })
    }

    fn pair_counts_page(
        &self,
        filter: PairFilter,
    ) -> BoxFuture<'_, Result<Vec<PairCounts>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            super::reports::pair_counts_page(&mut conn, &filter).await
        })
    }

    fn states_per_object(&self) -> BoxFuture<'_, Result<Vec<(String, i64)>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            Ok(sqlx::query_as(
                "SELECT object_class, COUNT(*) FROM suitability_state \
                 GROUP BY object_class ORDER BY object_class",
            )
            .fetch_all(&mut *conn)
            .await?)
        })
    }

    fn last_outcome_id(&self) -> BoxFuture<'_, Result<i64, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read().await?;
            last_outcome_id(&mut conn).await
        })
    }
}
