//! The PostgreSQL server `.ci/postgres.sh` starts: three roles' connection strings in
//! `CUTMAP_TEST_PG_OWNER`, `_WRITER`, `_READER`. A test that needs it is `#[ignore]`d
//! and fails (never skips) when run without them.
#![allow(dead_code)]

pub struct Roles {
    pub owner: String,
    pub writer: String,
    pub reader: String,
}

fn var(name: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| {
        panic!("{name} is not set: this test needs the PostgreSQL server of .ci/postgres.sh (run it, or .ci/run)")
    })
}

/// The roles, on an empty database (every table of an earlier run dropped).
pub fn fresh() -> Roles {
    let roles = Roles {
        owner: var("CUTMAP_TEST_PG_OWNER"),
        writer: var("CUTMAP_TEST_PG_WRITER"),
        reader: var("CUTMAP_TEST_PG_READER"),
    };
    let mut c = postgres::Client::connect(&roles.owner, postgres::NoTls).unwrap();
    c.batch_execute(
        "DROP TABLE IF EXISTS messages, scans, sections, plans, lost, surface, cells, cutmap_schema",
    )
    .unwrap();
    roles
}

/// The role of a connection string.
pub fn user(url: &str) -> String {
    url.split("://")
        .nth(1)
        .unwrap()
        .split(':')
        .next()
        .unwrap()
        .to_string()
}

/// docs/scale.md's grants: the office's role writes, the reader reads.
pub fn grant(roles: &Roles) {
    let mut c = postgres::Client::connect(&roles.owner, postgres::NoTls).unwrap();
    c.batch_execute(&format!(
        "GRANT SELECT, INSERT ON messages, scans, sections, plans, lost, surface, cells TO {w};
         GRANT SELECT ON cutmap_schema TO {w};
         GRANT SELECT ON messages, scans, sections, plans, lost, surface, cells, cutmap_schema TO {r};",
        w = user(&roles.writer),
        r = user(&roles.reader)
    ))
    .unwrap();
}
