//! Throwaway databases on the PostgreSQL test server, shared by the test
//! binaries that include it (`#[path]`).
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use sqlx::Connection;

/// A database created for one test and dropped when it ends.
pub struct TestDb {
    pub url: String,
    server: String,
    name: String,
}

/// The test server's URL, or `None` with a message when it is not set.
pub fn server() -> Option<String> {
    match std::env::var("SUITGRAPH_TEST_POSTGRES") {
        Ok(url) if !url.is_empty() => Some(url),
        _ => {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "CI=true but SUITGRAPH_TEST_POSTGRES is not set: the PostgreSQL suite must run"
            );
            eprintln!(
                "skipped: set SUITGRAPH_TEST_POSTGRES=postgres://... to run the PostgreSQL cases"
            );
            None
        }
    }
}

/// Replaces the database name (the path) of a server URL.
fn with_database(server: &str, name: &str) -> String {
    let (base, query) = match server.split_once('?') {
        Some((b, q)) => (b, Some(q)),
        None => (server, None),
    };
    let authority_end = base
        .find("://")
        .map(|i| i + 3)
        .and_then(|start| base[start..].find('/').map(|j| start + j))
        .unwrap_or(base.len());
    let mut url = format!("{}/{name}", &base[..authority_end]);
    if let Some(q) = query {
        url.push('?');
        url.push_str(q);
    }
    url
}

impl TestDb {
    pub fn name(&self) -> &str {
        &self.name
    }

    pub async fn create() -> Option<TestDb> {
        let server = server()?;
        let name = format!("suitgraph_test_{:016x}", rand::random::<u64>());
        let mut conn = sqlx::PgConnection::connect(&server)
            .await
            .unwrap_or_else(|e| panic!("the PostgreSQL test server does not answer: {e}"));
        sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
            .execute(&mut conn)
            .await
            .unwrap();
        Some(TestDb {
            url: with_database(&server, &name),
            server,
            name,
        })
    }
}

impl Drop for TestDb {
    fn drop(&mut self) {
        // Drop runs inside the test's runtime, which cannot be blocked
        // on: the DROP gets a thread and a runtime of its own.
        let server = self.server.clone();
        let name = self.name.clone();
        let dropped = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .ok()?;
            rt.block_on(async {
                let mut conn = sqlx::PgConnection::connect(&server).await.ok()?;
                sqlx::query(sqlx::AssertSqlSafe(format!(
                    "DROP DATABASE IF EXISTS {name} WITH (FORCE)"
                )))
                .execute(&mut conn)
                .await
                .ok()
            })
        })
        .join();
        if !matches!(dropped, Ok(Some(_))) {
            eprintln!("could not drop the test database {}", self.name);
        }
    }
}
